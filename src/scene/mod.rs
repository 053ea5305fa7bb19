//! Scene files: the warehouse, the coalition, rewards, sensors and episode limits, read
//! from RON. Every tunable number of the environment lives here, with its unit in the
//! field name; `load` refuses malformed or inconsistent scenes with file, line and reason.
//!
//! Coordinates are Bevy's: X and Z span the floor (origin at its centre), Y is up. The
//! paper's action `(a_x, a_y, a_z)` maps to Bevy's `(X, Z, Y)`.

pub mod action;
pub mod geometry;
pub mod spawn;
mod validate;

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};

pub use validate::validate;

/// Version of the scene schema; bump when a field changes meaning.
pub const SCENE_FORMAT_VERSION: u32 = 1;

/// A whole environment description, as written in `scenes/*.ron`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Schema version, must equal [`SCENE_FORMAT_VERSION`].
    pub format_version: u32,
    /// Short name, written into demo files and checkpoints.
    pub name: String,
    /// AGV–UAV pairs sharing the floor, each an agent of its own (1 when absent; a scene
    /// with one coalition serialises without the field, so its content hash is unchanged).
    #[serde(default = "one_coalition", skip_serializing_if = "is_one_coalition")]
    pub coalitions: u32,
    pub room: Room,
    pub physics: Physics,
    pub episode: Episode,
    pub agv: Agv,
    pub uav: Uav,
    pub rewards: Rewards,
    pub sensors: Sensors,
    pub spawn: Spawn,
    /// Racks and boxes: axis-aligned obstacles standing on the floor.
    pub racks: Vec<Rack>,
    /// Cargo to collect, each at its own height.
    pub targets: Vec<Target>,
}

/// The warehouse hall: a floor centred on the origin, walls on all four sides, a ceiling.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// Floor extent along X, metres.
    pub size_x_m: f32,
    /// Floor extent along Z, metres.
    pub size_z_m: f32,
    /// Height of walls and ceiling, metres.
    pub height_m: f32,
    /// Thickness of each wall, metres (outside the floor extent).
    pub wall_thickness_m: f32,
}

/// Physics rate and contact settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    /// Environment steps (= physics steps, one action each) per simulated second.
    pub step_hz: f32,
    /// Rapier sub-steps per environment step.
    pub substeps: u32,
    /// Two shapes closer than this count as touching (a collision), metres.
    pub contact_tolerance_m: f32,
}

/// Episode limits.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Episode {
    /// Steps after which the episode is truncated (not terminated: bootstrap the value).
    pub max_steps: u32,
}

/// The ground vehicle: a box driven by horizontal accelerations.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Agv {
    /// Half sizes (X, Y, Z) of its box, metres; it stands on the floor.
    pub half_extents_m: [f32; 3],
    /// Acceleration at action ±1, m/s².
    pub max_accel_mps2: f32,
    /// Limit on the horizontal speed, m/s.
    pub max_speed_mps: f32,
    /// Linear drag: the speed decays by this fraction per second with zero action, 1/s.
    pub drag_per_s: f32,
}

/// The drone: rides on the AGV, lifts off vertically and stays above it (paper §4.2.1).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Uav {
    /// Half sizes (X, Y, Z) of its box, metres; its footprint lies within the AGV's.
    pub half_extents_m: [f32; 3],
    /// Vertical acceleration at action ±1, m/s².
    pub max_accel_mps2: f32,
    /// Limit on the vertical speed, m/s.
    pub max_speed_mps: f32,
    /// Highest lift above its docked position on the AGV, metres.
    pub max_lift_m: f32,
    /// Lifted higher than this, the UAV counts as airborne (and pays its step penalty), metres.
    pub airborne_threshold_m: f32,
    /// How the UAV may move: `Tethered` (the paper's, and the default: straight up and down
    /// above the AGV) or `Free(range_m: …)`: it also flies horizontally, within `range_m`
    /// of its AGV, and lands back on it before the AGV drives on. A tethered scene
    /// serialises without the field, so its content hash is unchanged.
    #[serde(default, skip_serializing_if = "UavMode::is_tethered")]
    pub mode: UavMode,
}

/// The UAV's freedom of movement ([`Uav::mode`]).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub enum UavMode {
    /// Vertical lift only, its horizontal place the AGV's (paper §4.2.1).
    #[default]
    Tethered,
    /// Horizontal flight too, at most `range_m` metres (horizontally) from its AGV; the
    /// action grows to five entries. Horizontal acceleration and speed limits are the
    /// vertical ones (`max_accel_mps2`, `max_speed_mps`).
    Free { range_m: f32 },
}

impl UavMode {
    pub fn is_tethered(&self) -> bool {
        matches!(self, UavMode::Tethered)
    }

    /// The flight range in `Free` mode.
    pub fn range_m(&self) -> Option<f32> {
        match self {
            UavMode::Tethered => None,
            UavMode::Free { range_m } => Some(*range_m),
        }
    }
}

/// Reward terms (paper §4.2.1).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Rewards {
    /// Paid by the coalition every step (the AGV's running cost).
    pub agv_step: f32,
    /// Paid in addition for every step the UAV is airborne (paper: 6 × the AGV's).
    pub uav_airborne_step: f32,
    /// Paid for each new contact of the AGV or the UAV with a rack or a wall.
    pub collision: f32,
    /// Paid for each target collected.
    pub target: f32,
    /// Paid once more when the last target is collected; the episode then terminates.
    pub all_targets: f32,
}

/// Ray-cast sensors, encoded as ML-Agents' RayPerceptionSensor.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// Length of every ray, metres.
    pub ray_length_m: f32,
    /// Rays of the AGV, evenly spread over 360° in the horizontal plane.
    pub agv_rays: u32,
    /// Azimuths of the UAV's rays, evenly spread over 360°.
    pub uav_azimuths: u32,
    /// Elevations of the UAV's rays at each azimuth, degrees (paper: sweeping ±45°).
    pub uav_elevations_deg: Vec<f32>,
}

/// Where things appear at the start of each episode.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Spawn {
    /// Where the coalition starts (with several coalitions: coalition 0; the others start
    /// at random places clear of it).
    pub agv: Placement,
    /// Free space kept between a spawned body and any rack or wall, metres.
    pub clearance_m: f32,
    /// Least horizontal distance between the AGV's start and any target, metres.
    pub min_target_distance_m: f32,
    /// Draws tried before a random placement gives up.
    pub max_tries: u32,
}

/// A fixed floor position or a fresh random one each episode.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub enum Placement {
    /// Uniform over the free floor, from the episode's seeded RNG.
    Random,
    /// Fixed floor position (X, Z), metres.
    Fixed(f32, f32),
    /// Uniform over the free floor within an area (`InArea(x_m: (lo, hi), z_m: (lo, hi))`).
    InArea { x_m: (f32, f32), z_m: (f32, f32) },
}

/// The floor area of an `InArea` placement: `(lo, hi)` along X and along Z, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Area {
    pub x_m: (f32, f32),
    pub z_m: (f32, f32),
}

impl Area {
    /// The part of the area within `±half_x`, `±half_z` (the floor a body's centre may
    /// take), or `None` where nothing of it is.
    pub fn within(&self, half_x: f32, half_z: f32) -> Option<Area> {
        let clip = |(lo, hi): (f32, f32), half: f32| {
            let (lo, hi) = (lo.max(-half), hi.min(half));
            (lo < hi).then_some((lo, hi))
        };
        Some(Area {
            x_m: clip(self.x_m, half_x)?,
            z_m: clip(self.z_m, half_z)?,
        })
    }
}

impl Placement {
    /// The area of an `InArea` placement.
    pub fn area(&self) -> Option<Area> {
        match *self {
            Placement::InArea { x_m, z_m } => Some(Area { x_m, z_m }),
            _ => None,
        }
    }
}

/// An axis-aligned rack standing on the floor.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Rack {
    pub name: String,
    /// Centre of its footprint (X, Z), metres.
    pub center_m: (f32, f32),
    /// Size (X, Y = height, Z), metres.
    pub size_m: [f32; 3],
}

/// A cargo sphere to collect.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub name: String,
    /// Display colour, sRGB in [0, 1].
    pub color_rgb: [f32; 3],
    /// Height of the sphere's centre above the floor, metres.
    pub height_m: f32,
    /// Sphere radius, metres.
    pub radius_m: f32,
    /// Where it stands: below it on the floor (`Random`, `Fixed(x, z)`, `InArea(…)`), or
    /// on top of a rack (`OnRack("B2")`).
    pub placement: TargetPlacement,
}

/// Where a target appears each episode ([`Target::placement`]).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub enum TargetPlacement {
    /// Uniform over the free floor (the AGV can stand below it), from the episode's seeded RNG.
    Random,
    /// Fixed floor position (X, Z) below it, metres.
    Fixed(f32, f32),
    /// Uniform over the top of the named rack (its footprint inset by the target's
    /// radius), at the target's `height_m`, which must clear the rack's top. No AGV can
    /// stand below it: only a UAV that flies (`uav.mode: Free`) reaches it.
    OnRack(String),
    /// As `Random`, within an area (`InArea(x_m: (lo, hi), z_m: (lo, hi))`): a floor where
    /// the cargo stands on one side of a wall, say.
    InArea { x_m: (f32, f32), z_m: (f32, f32) },
}

impl TargetPlacement {
    /// The area of an `InArea` placement.
    pub fn area(&self) -> Option<Area> {
        match *self {
            TargetPlacement::InArea { x_m, z_m } => Some(Area { x_m, z_m }),
            _ => None,
        }
    }

    /// The rack it stands on, for `OnRack`.
    pub fn rack(&self) -> Option<&str> {
        match self {
            TargetPlacement::OnRack(name) => Some(name),
            _ => None,
        }
    }
}

fn one_coalition() -> u32 {
    1
}

fn is_one_coalition(n: &u32) -> bool {
    *n == 1
}

impl Scene {
    /// The number of coalitions, as a count.
    pub fn coalition_count(&self) -> usize {
        self.coalitions as usize
    }

    /// Height of the AGV's top face, metres.
    pub fn agv_top_m(&self) -> f32 {
        2.0 * self.agv.half_extents_m[1]
    }

    /// Height of the UAV's centre when docked on the AGV, metres.
    pub fn uav_docked_center_m(&self) -> f32 {
        self.agv_top_m() + self.uav.half_extents_m[1]
    }

    /// Highest point the coalition reaches (UAV top at full lift), metres.
    pub fn reach_top_m(&self) -> f32 {
        self.uav_docked_center_m() + self.uav.max_lift_m + self.uav.half_extents_m[1]
    }

    /// Entries of the action: 3 when the UAV is tethered (AGV X, AGV Z, UAV up), 5 when it
    /// flies free (then UAV X, UAV Z), see [`action::ACTION_NAMES`].
    pub fn action_len(&self) -> usize {
        if self.uav.mode.is_tethered() {
            3
        } else {
            action::ACTION_MAX
        }
    }

    /// The names of this scene's action entries, in order.
    pub fn action_names(&self) -> &'static [&'static str] {
        &action::ACTION_NAMES[..self.action_len()]
    }

    /// The rack a target stands on (`OnRack`), when it names one of the scene's.
    pub fn rack_below(&self, target: &Target) -> Option<&Rack> {
        let name = target.placement.rack()?;
        self.racks.iter().find(|r| r.name == name)
    }

    /// Seconds per environment step.
    pub fn dt_s(&self) -> f32 {
        1.0 / self.physics.step_hz
    }

    /// A 64-bit FNV-1a hash of the scene's canonical RON form, written into demos and
    /// checkpoints so a file made on another scene is recognised.
    pub fn content_hash(&self) -> u64 {
        let text = ron::to_string(self).unwrap_or_default();
        crate::rng::fnv1a(text.as_bytes())
    }

    /// Parses and validates a scene given as text; `origin` names it in errors.
    pub fn from_ron_str(text: &str, origin: &Path) -> Result<Scene, SceneError> {
        let scene: Scene = ron::Options::default()
            .from_str(text)
            .map_err(|e| SceneError {
                file: origin.to_path_buf(),
                line: e.span.start.line,
                column: Some(e.span.start.col),
                message: e.code.to_string(),
            })?;
        validate(&scene, text).map_err(|(line, message)| SceneError {
            file: origin.to_path_buf(),
            line,
            column: None,
            message,
        })?;
        Ok(scene)
    }

    /// Reads, parses and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: path.to_path_buf(),
            line: 0,
            column: None,
            message: format!("cannot read the scene file: {e}"),
        })?;
        Scene::from_ron_str(&text, path)
    }
}

/// A scene that cannot be used, with where and why.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    pub file: PathBuf,
    /// 1-based line, 0 when the problem is not tied to a line.
    pub line: usize,
    pub column: Option<usize>,
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (0, _) => write!(f, "{}: {}", self.file.display(), self.message),
            (line, Some(col)) => {
                write!(f, "{}:{line}:{col}: {}", self.file.display(), self.message)
            }
            (line, None) => write!(f, "{}:{line}: {}", self.file.display(), self.message),
        }
    }
}

impl std::error::Error for SceneError {}
