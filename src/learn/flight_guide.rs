//! The flight guide (`flight_guide`, on a scene whose UAV flies): six input features
//! that show the next target and the UAV's own AGV as seen from the UAV, since the
//! observation gives targets only as offsets from the AGV over the floor's size and the
//! UAV's offset over its range ([`FlightEntries`]). [`super::target_features`] appends
//! them after the path guide's, and its `flight_directions` gives their two directions to
//! the UAV's goal frame ([`super::uav_commands`]).

use super::target_features::direction_and_log_distance;
use crate::floor_grid::FloorPlan;
use serde::{Deserialize, Serialize};

/// Where the free UAV's offset from its AGV sits in the observation, and what turns it
/// into the targets' floor units, for `flight_guide`: after the other features come the
/// unit direction and `ln(r + 10⁻³)` of the next target seen from the UAV, then the same
/// of the UAV's AGV (home). The pick-up and docking windows (0.4 m, 0.25 m) are 0.008 and
/// 0.005 of the paper floor's 50 m; on the log scale they read −4.8 and −5.3 beside −1 a
/// few metres off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightEntries {
    pub uav_dx: usize,
    pub uav_dz: usize,
    /// `range_m / size_x_m`, `range_m / size_z_m`; `None` in a trainer built to load a
    /// checkpoint, which brings its own.
    pub scale: Option<[f32; 2]>,
    /// `uav_goal_frame_in_range`: [`super::target_features::TargetFeatures::flight_directions`] gives a target
    /// direction only for a next target within range of the AGV (the features do not
    /// change). Absent in checkpoints from before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub goal_in_range: bool,
}

impl FlightEntries {
    /// Features it adds.
    pub const LEN: usize = 6;

    /// The UAV's `uav/dx`, `uav/dz` among `names`, scaled by `floor`'s range and size
    /// (`None`: a trainer built to load a checkpoint).
    pub fn for_names(names: &[String], floor: Option<&FloorPlan>) -> Result<Self, String> {
        let find = |name: &str| {
            names.iter().position(|n| n == name).ok_or_else(|| {
                format!("flight_guide needs a scene whose UAV flies (uav.mode: Free): the observation has no entry {name:?}")
            })
        };
        let scale = match floor {
            Some(plan) => {
                let range = plan.uav_range_m.ok_or(
                    "flight_guide needs a scene whose UAV flies (uav.mode: Free); this one's is tethered",
                )?;
                Some([range / plan.size_x_m, range / plan.size_z_m])
            }
            None => None,
        };
        Ok(FlightEntries {
            uav_dx: find("uav/dx")?,
            uav_dz: find("uav/dz")?,
            scale,
            goal_in_range: false,
        })
    }

    /// Whether a floor offset from the AGV (the targets' units) lies within the UAV's
    /// range of it.
    pub(super) fn within_range(&self, offset: [f32; 2]) -> bool {
        let [sx, sz] = self.scale.unwrap_or([0.0, 0.0]);
        let (x, z) = (offset[0] / sx, offset[1] / sz);
        x * x + z * z <= 1.0
    }

    /// The next target's features (`next`: its floor offset from the AGV, `None` when
    /// none is left), then the AGV's, both from the UAV.
    pub(super) fn append(&self, raw: &[f32], next: Option<[f32; 2]>, out: &mut Vec<f32>) {
        let [sx, sz] = self.scale.unwrap_or([0.0, 0.0]);
        let uav = [raw[self.uav_dx] * sx, raw[self.uav_dz] * sz];
        let seen = |d: [f32; 2]| direction_and_log_distance(d[0], d[1]);
        let target = next.map_or([0.0; 3], |t| seen([t[0] - uav[0], t[1] - uav[1]]));
        out.extend_from_slice(&target);
        out.extend_from_slice(&seen([-uav[0], -uav[1]]));
    }
}
