//! Demonstration files (`demos/*.ron`): a header, then one RON value per line — an
//! `Episode` marker when an episode starts, a `Step` per step, a `Discard` when the user
//! throws the current episode away. Written as it goes and flushed at least every
//! [`FLUSH_EVERY_STEPS`] steps, so a killed recorder loses at most the last second, and the
//! reader loads every complete line of a cut file and says it was cut. The writer is in
//! [`writer`].

mod writer;
pub use writer::{DemoWriter, utc_now_iso8601};

use crate::scene::Scene;
use crate::sim::episode::StepInfo;
use crate::sim::obs::{OBS_LAYOUT_VERSION, OBS_LAYOUT_VERSION_FREE, ObsLayout};
use crate::sim::{ACTION_MAX, Action};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

/// Version of the demo file format.
pub const DEMO_FORMAT_VERSION: u32 = 1;
/// The first line of every demo file.
pub const DEMO_MAGIC: &str = "// agvuav demonstration";
/// Steps between flushes: one second at the paper's 50 Hz.
pub const FLUSH_EVERY_STEPS: u64 = 50;

/// What a demo was recorded on and with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemoHeader {
    pub format_version: u32,
    /// Scene name and the hash of its content ([`Scene::content_hash`]).
    pub scene: String,
    pub scene_hash: u64,
    /// The observation layout every step's `obs` follows.
    pub layout: ObsLayout,
    /// Names and bounds of the action entries.
    pub action_names: Vec<String>,
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    /// Seed of the recording run.
    pub seed: u64,
    /// When recording started, UTC, ISO 8601.
    pub date: String,
    /// Who drove: "keyboard", "gamepad", "planner", …
    pub source: String,
    /// Env steps each recorded action was held for (the driver decided at steps
    /// `0, P, 2P, …` of each episode); learners take their pairs at those steps. 1 for
    /// files written before this field existed and for manual driving.
    #[serde(default = "one")]
    pub decision_period: u32,
    /// Only the decision steps (and each episode's last step) are stored: a fifth of the
    /// file at period 5, enough for learning, not for `replay`, which repeats every step.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub decisions_only: bool,
    /// Coalitions in the scene. With several, each demo episode is one coalition's steps:
    /// episode `e·N + c` is coalition `c` in the run's episode `e` (learners take the
    /// pairs; `replay`, which drives one coalition, refuses such a scene). Not written
    /// when 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub coalitions: u32,
}

fn one() -> u32 {
    1
}

fn is_one(n: &u32) -> bool {
    *n == 1
}

impl DemoHeader {
    pub fn new(scene: &Scene, seed: u64, source: &str) -> Self {
        DemoHeader {
            format_version: DEMO_FORMAT_VERSION,
            scene: scene.name.clone(),
            scene_hash: scene.content_hash(),
            layout: ObsLayout::for_scene(scene),
            action_names: scene.action_names().iter().map(|s| s.to_string()).collect(),
            action_low: vec![-1.0; scene.action_len()],
            action_high: vec![1.0; scene.action_len()],
            seed,
            date: utc_now_iso8601(),
            source: source.to_string(),
            decision_period: 1,
            decisions_only: false,
            coalitions: scene.coalitions,
        }
    }
}

/// One line after the header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum DemoLine {
    /// An episode starts, from this seed (replay resets with it).
    Episode {
        index: u64,
        seed: u64,
    },
    Step(DemoStep),
    /// The user threw this episode away; its steps do not count.
    Discard {
        index: u64,
    },
}

/// One recorded step: what was seen, what was done, what it paid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemoStep {
    pub episode: u64,
    /// Step number within the episode, from 0.
    pub step: u32,
    /// The observation the action was chosen on.
    pub obs: Vec<f32>,
    /// The action executed (what replay repeats). Written as a tuple of 3 entries when its
    /// last two (a `Free` scene's horizontal UAV entries) are zero, else of 5.
    #[serde(with = "action_tuple")]
    pub action: Action,
    pub reward: f32,
    pub terms: StepInfo,
    pub terminated: bool,
    pub truncated: bool,
    /// The driver's own choice when the executed action was perturbed (the planner's
    /// noise injection, DART): learners imitate this label. `None`: the action itself.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "action_tuple::option"
    )]
    pub label: Option<Action>,
}

impl DemoStep {
    /// The action to imitate: the label when there is one, else the executed action.
    pub fn imitated_action(&self) -> Action {
        self.label.unwrap_or(self.action)
    }
}

/// Actions in demo files: a tuple of the first 3 entries when the last two are (positive)
/// zeros, which every tethered scene's are, so those files read and write as before; else
/// all 5. Reading takes 3 to 5 entries, the missing ones 0.
mod action_tuple {
    use super::{ACTION_MAX, Action};
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserializer, Serializer};

    /// How many entries of `action` a demo file holds.
    pub(super) fn written_len(action: &Action) -> usize {
        if action[3..].iter().all(|v| v.to_bits() == 0) {
            3
        } else {
            ACTION_MAX
        }
    }

    pub fn serialize<S: Serializer>(action: &Action, serializer: S) -> Result<S::Ok, S::Error> {
        let len = written_len(action);
        let mut tuple = serializer.serialize_tuple(len)?;
        for v in &action[..len] {
            tuple.serialize_element(v)?;
        }
        tuple.end()
    }

    struct ActionVisitor;

    impl<'de> Visitor<'de> for ActionVisitor {
        type Value = Action;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "an action of 3 to {ACTION_MAX} numbers")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Action, A::Error> {
            let mut action = [0.0; ACTION_MAX];
            let mut len = 0;
            while let Some(v) = seq.next_element::<f32>()? {
                if len == ACTION_MAX {
                    return Err(A::Error::invalid_length(len + 1, &self));
                }
                action[len] = v;
                len += 1;
            }
            if len < 3 {
                return Err(A::Error::invalid_length(len, &self));
            }
            Ok(action)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Action, D::Error> {
        deserializer.deserialize_tuple(ACTION_MAX, ActionVisitor)
    }

    /// The same for an optional action, written `Some((…))`.
    pub mod option {
        use super::Action;
        use serde::de::Visitor;
        use serde::{Deserializer, Serialize, Serializer};

        struct Written<'a>(&'a Action);

        impl Serialize for Written<'_> {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                super::serialize(self.0, serializer)
            }
        }

        pub fn serialize<S: Serializer>(
            action: &Option<Action>,
            serializer: S,
        ) -> Result<S::Ok, S::Error> {
            match action {
                Some(a) => serializer.serialize_some(&Written(a)),
                None => serializer.serialize_none(),
            }
        }

        struct OptionVisitor;

        impl<'de> Visitor<'de> for OptionVisitor {
            type Value = Option<Action>;

            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "an optional action")
            }

            fn visit_none<E>(self) -> Result<Self::Value, E> {
                Ok(None)
            }

            fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
                super::deserialize(d).map(Some)
            }
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(
            deserializer: D,
        ) -> Result<Option<Action>, D::Error> {
            deserializer.deserialize_option(OptionVisitor)
        }
    }
}

/// A demo file as loaded: discarded episodes are already removed.
#[derive(Clone, Debug, PartialEq)]
pub struct Demo {
    pub header: DemoHeader,
    /// Episode seeds, by episode index.
    pub episodes: Vec<(u64, u64)>,
    pub steps: Vec<DemoStep>,
    /// The file ended inside a line (the recorder was stopped mid-write).
    pub truncated: bool,
}

/// A demo file that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoError {
    pub file: PathBuf,
    pub line: usize,
    pub message: String,
}

impl fmt::Display for DemoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.file.display(), self.message)
        } else {
            write!(f, "{}:{}: {}", self.file.display(), self.line, self.message)
        }
    }
}

impl std::error::Error for DemoError {}

/// Summary for `demo info`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DemoInfo {
    pub file: String,
    pub scene: String,
    pub scene_hash: String,
    pub layout_version: u32,
    pub obs_len: usize,
    pub seed: u64,
    pub date: String,
    pub source: String,
    pub steps: usize,
    /// Episodes with at least one kept step.
    pub episodes: usize,
    /// Episodes that ended (terminated or truncated) within the file.
    pub finished_episodes: usize,
    pub completed_episodes: usize,
    /// Mean return of the finished episodes, or of all episodes when none finished.
    pub mean_return: f64,
    pub mean_steps_per_finished_episode: f64,
    pub truncated: bool,
    /// Set when the steps come from the demo's partial file: it is being recorded now,
    /// or its recording was cut ([`locate`]).
    pub partial: Option<String>,
}

impl Demo {
    /// Loads a demo file. The header must be complete and of this build's formats; every
    /// complete line after it is kept; an incomplete last line sets `truncated`.
    pub fn load(path: &Path) -> Result<Demo, DemoError> {
        let err = |line: usize, message: String| DemoError {
            file: path.to_path_buf(),
            line,
            message,
        };
        let file = File::open(path).map_err(|e| {
            let partial = crate::guard::partial_path(path);
            let hint = if partial.exists() {
                format!(
                    " ({} holds its steps: it is being recorded or its recording was cut; \
                     `agvuav demo info {}` says which)",
                    partial.display(),
                    path.display()
                )
            } else {
                String::new()
            };
            err(0, format!("cannot open the demo file: {e}{hint}"))
        })?;
        // Lines are parsed as they are read (a demo of millions of steps is gigabytes of
        // text); only a last line without its newline can be incomplete.
        let mut reader = BufReader::new(file);
        let mut raw = Vec::new();
        let mut line_no = 0;
        let mut next_line = |raw: &mut Vec<u8>| -> Result<Option<(String, bool)>, DemoError> {
            raw.clear();
            line_no += 1;
            let n = reader
                .read_until(b'\n', raw)
                .map_err(|e| err(line_no, e.to_string()))?;
            if n == 0 {
                return Ok(None);
            }
            let complete = raw.last() == Some(&b'\n');
            Ok(Some((
                String::from_utf8_lossy(raw).trim_end().to_string(),
                complete,
            )))
        };
        if next_line(&mut raw)?.map(|l| l.0).as_deref() != Some(DEMO_MAGIC) {
            return Err(err(
                1,
                format!("not an agvuav demo file (the first line is not {DEMO_MAGIC:?})"),
            ));
        }
        let header_line = next_line(&mut raw)?
            .filter(|l| l.1)
            .ok_or_else(|| err(2, "the header is missing or cut".into()))?;
        let header: DemoHeader = ron::from_str(&header_line.0)
            .map_err(|e| err(2, format!("unreadable header: {}", e.code)))?;
        if header.format_version != DEMO_FORMAT_VERSION {
            return Err(err(
                2,
                format!(
                    "demo format version {} where this build reads {DEMO_FORMAT_VERSION}",
                    header.format_version
                ),
            ));
        }
        if ![OBS_LAYOUT_VERSION, OBS_LAYOUT_VERSION_FREE].contains(&header.layout.version) {
            return Err(err(
                2,
                format!(
                    "the demo was recorded with observation layout version {} but this build uses \
                     version {OBS_LAYOUT_VERSION} (version {OBS_LAYOUT_VERSION_FREE} with free \
                     flight); record it again",
                    header.layout.version
                ),
            ));
        }
        let mut demo = Demo {
            header,
            episodes: Vec::new(),
            steps: Vec::new(),
            truncated: false,
        };
        let mut i = 1;
        while let Some((text, complete)) = next_line(&mut raw)? {
            i += 1;
            if !complete {
                // The recorder was stopped inside this line.
                demo.truncated = true;
                break;
            }
            if text.is_empty() {
                continue;
            }
            match ron::from_str::<DemoLine>(&text) {
                Ok(DemoLine::Episode { index, seed }) => demo.episodes.push((index, seed)),
                Ok(DemoLine::Step(step)) => {
                    if step.obs.len() != demo.header.layout.len() {
                        return Err(err(
                            i + 1,
                            format!(
                                "a step has {} observation entries, the header's layout {}",
                                step.obs.len(),
                                demo.header.layout.len()
                            ),
                        ));
                    }
                    let finite = step
                        .obs
                        .iter()
                        .chain(&step.action)
                        .chain(step.label.iter().flatten())
                        .chain(std::iter::once(&step.reward))
                        .all(|v| v.is_finite());
                    if !finite {
                        return Err(err(
                            i + 1,
                            "a step holds a number that is not finite (NaN or infinity)".into(),
                        ));
                    }
                    demo.steps.push(step);
                }
                Ok(DemoLine::Discard { index }) => {
                    demo.steps.retain(|s| s.episode != index);
                    demo.episodes.retain(|e| e.0 != index);
                }
                Err(e) => return Err(err(i + 1, format!("unreadable line: {}", e.code))),
            }
        }
        Ok(demo)
    }

    /// Ok when the demo's layout is `layout` (the scene it will be used on).
    pub fn check_layout(&self, layout: &ObsLayout) -> Result<(), String> {
        layout.check_same(&self.header.layout)
    }

    pub fn info(&self, file: &Path) -> DemoInfo {
        let mut returns: Vec<(u64, f64, u32, bool, bool)> = Vec::new(); // episode, return, steps, finished, completed
        for s in &self.steps {
            if returns.last().map(|r| r.0) != Some(s.episode) {
                returns.push((s.episode, 0.0, 0, false, false));
            }
            let r = returns.last_mut().expect("pushed above");
            r.1 += f64::from(s.reward);
            r.2 += 1;
            r.3 |= s.terminated || s.truncated;
            r.4 |= s.terminated;
        }
        let finished: Vec<_> = returns.iter().filter(|r| r.3).collect();
        let pool: Vec<_> = if finished.is_empty() {
            returns.iter().collect()
        } else {
            finished.clone()
        };
        let mean = |v: Vec<f64>| {
            if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        DemoInfo {
            file: file.display().to_string(),
            scene: self.header.scene.clone(),
            scene_hash: format!("{:016x}", self.header.scene_hash),
            layout_version: self.header.layout.version,
            obs_len: self.header.layout.len(),
            seed: self.header.seed,
            date: self.header.date.clone(),
            source: self.header.source.clone(),
            steps: self.steps.len(),
            episodes: returns.len(),
            finished_episodes: finished.len(),
            completed_episodes: returns.iter().filter(|r| r.4).count(),
            mean_return: mean(pool.iter().map(|r| r.1).collect()),
            mean_steps_per_finished_episode: mean(
                finished.iter().map(|r| f64::from(r.2)).collect(),
            ),
            truncated: self.truncated,
            partial: None,
        }
    }
}

/// Where a demo's steps are now, and what state they are in: `path` itself when it is a
/// complete demo; else its partial file ([`crate::guard::partial_path`]), with a note saying
/// whether a process writes it now or the write was cut.
pub fn locate(path: &Path) -> (PathBuf, Option<String>) {
    let is_partial = path.extension().is_some_and(|e| e == "partial");
    let partial = if is_partial {
        path.to_path_buf()
    } else {
        crate::guard::partial_path(path)
    };
    if !is_partial && (path.exists() || !partial.exists()) {
        return (path.to_path_buf(), None);
    }
    let note = if crate::guard::is_locked(&partial) {
        "in progress: another process is writing it; these are the steps flushed so far"
    } else {
        "cut: its write stopped before it ended; these are the steps it flushed"
    };
    (partial, Some(note.into()))
}
