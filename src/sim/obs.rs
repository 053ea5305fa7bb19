//! The observation layout: the name and range of every entry, versioned. It is derived
//! from the scene (ray counts, targets), written into every demo file and checkpoint, and
//! compared on load so data from another layout is refused with a clear message.

use super::arena::RayTag;
use crate::scene::Scene;
use serde::{Deserialize, Serialize};

/// Version of the encoding below; bump when an entry changes meaning or order.
pub const OBS_LAYOUT_VERSION: u32 = 1;
/// The version a `Free`-flight scene's layout carries (version 1 plus the UAV's own
/// horizontal state, see [`ObsLayout::for_scene`]).
pub const OBS_LAYOUT_VERSION_FREE: u32 = 2;

/// One observation entry: its name and the closed range its value stays in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsEntry {
    pub name: String,
    pub low: f32,
    pub high: f32,
}

/// The full layout, in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsLayout {
    pub version: u32,
    /// The scene it was derived from (its name).
    pub scene: String,
    pub entries: Vec<ObsEntry>,
}

/// Per-ray values, as ML-Agents' RayPerceptionSensor writes them: a one-hot over the
/// detectable tags of `scene` ([`RayTag::for_scene`]), a "missed" flag, and the hit
/// distance over the ray length (1 on a miss).
pub fn ray_fields(scene: &Scene) -> usize {
    RayTag::for_scene(scene).len() + 2
}

impl ObsLayout {
    /// The entries' names, in order (what `hidden_observations` and `target_directions`
    /// resolve against).
    pub fn names(&self) -> Vec<String> {
        self.entries.iter().map(|e| e.name.clone()).collect()
    }

    /// The layout the simulation writes for `scene`:
    /// 1. the AGV's rays (`agv/ray/<i>/<field>`), in azimuth order from +X towards +Z;
    /// 2. the UAV's rays (`uav/ray/e<elevation>/<i>/<field>`), elevation by elevation;
    /// 3. the coalition's state: AGV position and velocity, UAV lift, vertical speed and
    ///    airborne flag; in a `Free` scene (layout version 2) then the UAV's horizontal
    ///    offset from the AGV (over `range_m`), its horizontal velocity (over its top
    ///    speed) and whether the AGV carries it (`uav/dx`, `dz`, `vx`, `vz`, `carried`);
    /// 4. per target: offset from the AGV (X, Z) and from the UAV (Y), collected flag;
    /// 5. the episode's progress towards its step limit.
    ///
    /// With several coalitions every coalition observes this layout from its own place,
    /// the rays' one-hot has a fourth tag, `coalition` (another coalition's AGV or UAV), and
    /// before the progress come the other coalitions' AGV offsets (`coalition/+k/dx`, `dz`:
    /// coalition `(i + k) mod N` minus one's own, over the floor size).
    pub fn for_scene(scene: &Scene) -> Self {
        let mut entries = Vec::new();
        let mut push =
            |name: String, low: f32, high: f32| entries.push(ObsEntry { name, low, high });
        let rays = |prefix: String, push: &mut dyn FnMut(String, f32, f32)| {
            for tag in RayTag::for_scene(scene) {
                push(format!("{prefix}/{}", tag.name()), 0.0, 1.0);
            }
            push(format!("{prefix}/miss"), 0.0, 1.0);
            push(format!("{prefix}/distance"), 0.0, 1.0);
        };
        for i in 0..scene.sensors.agv_rays {
            rays(format!("agv/ray/{i:02}"), &mut push);
        }
        for elevation in &scene.sensors.uav_elevations_deg {
            for i in 0..scene.sensors.uav_azimuths {
                rays(format!("uav/ray/e{elevation:+.0}/{i:02}"), &mut push);
            }
        }
        for name in ["agv/x", "agv/z", "agv/vx", "agv/vz"] {
            push(name.into(), -1.0, 1.0);
        }
        push("uav/lift".into(), 0.0, 1.0);
        push("uav/vy".into(), -1.0, 1.0);
        push("uav/airborne".into(), 0.0, 1.0);
        if scene.uav.mode.range_m().is_some() {
            for name in ["uav/dx", "uav/dz", "uav/vx", "uav/vz"] {
                push(name.into(), -1.0, 1.0);
            }
            push("uav/carried".into(), 0.0, 1.0);
        }
        for target in &scene.targets {
            for axis in ["dx", "dz", "dy"] {
                push(format!("target/{}/{axis}", target.name), -1.0, 1.0);
            }
            push(format!("target/{}/collected", target.name), 0.0, 1.0);
        }
        // The other coalitions, nearest index first after one's own (k = 1 is the next).
        for k in 1..scene.coalition_count() {
            for axis in ["dx", "dz"] {
                push(format!("coalition/+{k}/{axis}"), -1.0, 1.0);
            }
        }
        push("episode/progress".into(), 0.0, 1.0);
        ObsLayout {
            version: if scene.uav.mode.is_tethered() {
                OBS_LAYOUT_VERSION
            } else {
                OBS_LAYOUT_VERSION_FREE
            },
            scene: scene.name.clone(),
            entries,
        }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Ok when `other` (from a file) is this layout; otherwise a sentence saying how they differ.
    pub fn check_same(&self, other: &ObsLayout) -> Result<(), String> {
        if self == other {
            return Ok(());
        }
        let what = if self.version != other.version {
            format!(
                "layout version {} where this build writes version {}",
                other.version, self.version
            )
        } else if self.len() != other.len() {
            format!(
                "{} entries where scene {:?} has {}",
                other.len(),
                self.scene,
                self.len()
            )
        } else {
            let i = (0..self.len())
                .find(|&i| self.entries[i] != other.entries[i])
                .unwrap_or(0);
            let (mine, theirs) = (&self.entries[i], &other.entries[i]);
            if mine.name != theirs.name {
                format!(
                    "entry {i} is {:?} where scene {:?} has {:?}",
                    theirs.name, self.scene, mine.name
                )
            } else {
                format!(
                    "entry {i} ({:?}) in [{}, {}] where scene {:?} has [{}, {}]",
                    theirs.name, theirs.low, theirs.high, self.scene, mine.low, mine.high
                )
            }
        };
        Err(format!(
            "observation layout mismatch: the file was made for scene {:?} with {what}; \
             record or train again on this scene",
            other.scene
        ))
    }
}
