//! The window's commands: `play`, `record`, `replay`, `watch`, and training with the
//! window showing env 0; the flags every window command shares ([`View`]).

use super::{DEFAULT_SCENE, load_policy};
use std::path::{Path, PathBuf};

/// Opens the window on a scene and drives the coalition with keyboard or gamepad.
#[derive(clap::Args, Debug)]
pub struct PlayArgs {
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub view: View,
}

impl PlayArgs {
    pub fn run(self) -> Result<(), String> {
        let PlayArgs { scene, seed, view } = self;
        open_window(WindowArgs::drive(&scene, seed, view))
    }
}

/// Opens the window in record mode: every step you drive goes to a demo file.
#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: PathBuf,
    /// The demo file (default: demos/human-<scene>-<time>.ron). When it exists, the
    /// recording goes to the next free name (<stem>-2.ron, …), saying so.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file (when the recording ends) instead.
    #[arg(long, requires = "out")]
    pub force: bool,
    /// Stop after this many recorded steps (paper §4.2.1: 10,000).
    #[arg(long, default_value_t = 10_000)]
    pub steps: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub view: View,
}

impl RecordArgs {
    pub fn run(self) -> Result<(), String> {
        let RecordArgs {
            scene,
            out,
            force,
            steps,
            seed,
            view,
        } = self;
        let name = scene
            .file_stem()
            .map_or("scene".into(), |s| s.to_string_lossy().to_string());
        let stamp = crate::demo::utc_now_iso8601().replace([':', '-'], "");
        let asked = out.unwrap_or_else(|| PathBuf::from(format!("demos/human-{name}-{stamp}.ron")));
        let out = if force {
            asked.clone()
        } else {
            crate::guard::next_free_name(&asked)
        };
        if out != asked {
            eprintln!(
                "{} exists: recording to {} instead (--force replaces it)",
                asked.display(),
                out.display()
            );
        }
        let mut args = WindowArgs::drive(&scene, seed, view);
        args.record = Some(RecordTo {
            out,
            steps,
            replace: force,
        });
        open_window(args)
    }
}

/// Plays a demo file back in the window.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    pub file: PathBuf,
    /// The scene (default: scenes/<the demo's scene name>.ron).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Steps per tick (1 = real time; + and - change it in the window).
    #[arg(long, default_value_t = 1)]
    pub speed: usize,
    /// Run the first N steps at once, then show (with --screenshot: the picture at
    /// step N).
    #[arg(long, default_value_t = 0)]
    pub from_step: usize,
    #[command(flatten)]
    pub view: View,
}

impl ReplayArgs {
    pub fn run(self) -> Result<(), String> {
        let ReplayArgs {
            file,
            scene,
            speed,
            from_step,
            view,
        } = self;
        crate::demo::Demo::load(&file).map_err(|e| format!("error: {e}")).and_then(|demo| {
                if demo.header.decisions_only {
                    return Err(format!(
                        "error: {} holds only the decision steps (expert --decisions-only): it trains, \
                         but replay needs every step; record it without --decisions-only to watch it",
                        file.display()
                    ));
                }
                let scene = scene.unwrap_or_else(|| PathBuf::from(format!("scenes/{}.ron", demo.header.scene)));
                let mut args = WindowArgs::drive(&scene, demo.header.seed, view);
                args.replay = Some((demo, speed, from_step));
                open_window(args)
            })
    }
}

/// Opens the window with a trained policy driving; a key or a stick takes over.
#[derive(clap::Args, Debug)]
pub struct WatchArgs {
    /// A checkpoint folder, or a run folder holding checkpoint/.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Default: the scene the checkpoint was trained on (scenes/<name>.ron).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Draw each action from the policy's Gaussian (from `--seed`), as `eval --stochastic`
    /// and as ML-Agents runs a policy unless told `deterministic_inference`; default: its
    /// mean action.
    #[arg(long)]
    pub stochastic: bool,
    #[command(flatten)]
    pub view: View,
}

impl WatchArgs {
    pub fn run(self) -> Result<(), String> {
        let WatchArgs {
            checkpoint,
            scene,
            seed,
            stochastic,
            view,
        } = self;
        let (scene, _, policy) = load_policy(&checkpoint, scene)?;
        let mut args = WindowArgs::drive(&scene, seed, view);
        args.watch = Some((policy, stochastic));
        open_window(args)
    }
}

/// How the window starts, for every window command.
#[derive(clap::Args, Debug, Clone)]
pub struct View {
    /// Render a few frames, save a PNG here and exit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Count the frames drawn in this many seconds after a 6 s warm-up, without vsync,
    /// print the rate and exit (the window's speed, for comparing builds).
    #[arg(long, value_name = "SECONDS")]
    pub frame_rate: Option<f32>,
    /// The camera to start with (`C` cycles in the window).
    #[arg(long, value_enum, default_value = "follow")]
    pub camera: Camera,
    /// Start with the ray casts shown (`G` toggles them).
    #[arg(long)]
    pub rays: bool,
    /// Start without the HUD panel (`H` toggles it): a clean view for figures, and a
    /// screenshot with nothing over the floor.
    #[arg(long)]
    pub no_hud: bool,
}

impl Default for View {
    fn default() -> Self {
        View {
            screenshot: None,
            frame_rate: None,
            camera: Camera::Follow,
            rays: false,
            no_hud: false,
        }
    }
}

/// The window's starting camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Camera {
    Follow,
    Orbit,
    TopDown,
}

/// Where `record` writes, and whether it may replace an existing file.
pub struct RecordTo {
    pub out: PathBuf,
    pub steps: u64,
    pub replace: bool,
}

/// What the window is opened with, from the command line.
pub struct WindowArgs {
    pub scene: PathBuf,
    pub seed: u64,
    pub view: View,
    pub record: Option<RecordTo>,
    pub replay: Option<(crate::demo::Demo, usize, usize)>,
    /// The policy to watch, and whether its actions are drawn (not its mean).
    pub watch: Option<(crate::loaded_policy::LoadedPolicy, bool)>,
    pub live: Option<(
        crate::train::SharedLiveView,
        &'static std::sync::atomic::AtomicBool,
    )>,
}

impl WindowArgs {
    pub(super) fn drive(scene: &Path, seed: u64, view: View) -> Self {
        WindowArgs {
            scene: scene.to_path_buf(),
            seed,
            view,
            record: None,
            replay: None,
            watch: None,
            live: None,
        }
    }
}

/// Trains on a thread of its own while the window shows env 0; returns when both are done
/// (closing the window stops the run after its iteration, with a checkpoint).
pub(super) fn train_in_window(
    mut options: crate::train::TrainOptions,
    scene_path: &Path,
    seed: u64,
    view: View,
    stop: &'static std::sync::atomic::AtomicBool,
) -> Result<Result<crate::train::TrainSummary, String>, String> {
    if !cfg!(feature = "window") {
        return Err("error: this agvuav was built without the window (`--no-default-features`): pass --no-render".into());
    }
    let live = crate::train::SharedLiveView::default();
    options.live = Some(live.clone());
    let shared = live.clone();
    let trainer = std::thread::spawn(move || {
        let result = rayon::scope(|_| crate::train::train(&options, stop));
        if let Ok(mut l) = shared.lock() {
            l.finished = Some(match &result {
                Ok(s) => format!("training finished: checkpoint {}", s.checkpoint),
                Err(e) => format!("training stopped: {e}"),
            });
        }
        result
    });
    let mut args = WindowArgs::drive(scene_path, seed, view);
    args.live = Some((live, stop));
    let shown = open_window(args);
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let result = trainer
        .join()
        .map_err(|_| "error: the training thread panicked".to_string())?;
    shown?;
    Ok(result)
}

#[cfg(feature = "window")]
pub(super) fn open_window(args: WindowArgs) -> Result<(), String> {
    use crate::window::camera::CameraChoice;
    use crate::window::{ModeOptions, WindowOptions};
    let scene = super::load_scene(&args.scene)?;
    if scene.coalitions > 1 && (args.record.is_some() || args.replay.is_some()) {
        return Err(format!(
            "error: scene {:?} has {} coalitions: record and replay drive one (the pilot, \
             a demo's actions); record the planner on it with `agvuav expert`, or play and \
             watch it",
            scene.name, scene.coalitions
        ));
    }
    let mode = match (args.record, args.replay, args.watch, args.live) {
        (
            Some(RecordTo {
                out,
                steps,
                replace,
            }),
            ..,
        ) => ModeOptions::Record {
            out,
            steps,
            replace,
        },
        (None, Some((demo, speed, from_step)), ..) => ModeOptions::Replay {
            demo: Box::new(demo),
            speed,
            from_step,
        },
        (None, None, Some((policy, sampled)), _) => ModeOptions::Watch {
            policy: Box::new(policy),
            sampled,
        },
        (None, None, None, Some((view, stop))) => ModeOptions::Train { view, stop },
        (None, None, None, None) => ModeOptions::Drive,
    };
    crate::window::run(WindowOptions {
        scene,
        scene_path: args.scene,
        seed: args.seed,
        screenshot: args.view.screenshot,
        frame_rate: args.view.frame_rate,
        camera: match args.view.camera {
            Camera::Follow => CameraChoice::Follow,
            Camera::Orbit => CameraChoice::Orbit,
            Camera::TopDown => CameraChoice::TopDown,
        },
        mode,
        show_rays: args.view.rays,
        show_hud: !args.view.no_hud,
    })
    .map_err(|e| format!("error: {e}"))
}

#[cfg(not(feature = "window"))]
pub(super) fn open_window(_args: WindowArgs) -> Result<(), String> {
    Err(
        "this agvuav was built without the window (`--no-default-features`): rebuild with the \
         default features to open it, or use `agvuav rollout` / `agvuav bench env`"
            .into(),
    )
}
