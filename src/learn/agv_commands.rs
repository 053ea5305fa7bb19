//! How the policy commands the AGV where the config asks for the path's frame
//! (`agv_path_velocity_gain`, with `path_guide`; off by default).
//!
//! The policy's two AGV entries are the AGV's wanted velocity, in units of its top
//! speed, along the path guide's direction `d` and across it (`n`, `d` turned a quarter
//! to the left): `v = a₀ · d + a₁ · n`, at most 1 long. The env's entries stay
//! accelerations along X and Z: each is the proportional command
//! `clamp(gain · (v_wanted − v), ±1)` on the observed `agv/vx`, `agv/vz`, held over the
//! decision (at the deadbeat gain `v_max / (a_max · period · dt)` the held acceleration
//! reaches the wanted velocity at the decision's end, less the drag). Where the guide
//! gives no direction (at the path's end, or nothing to lead to) the frame is the
//! floor's X and Z.
//!
//! Driving the cheapest path is then one constant command (`a₀ > 0`, `a₁ = 0`) and
//! stopping another (both 0), as a warehouse AGV's local planner follows its global
//! path and takes a speed; what the policy still decides is how fast, when to stop for
//! the UAV, and how to pass the racks' corners. Why: from fresh shelves layouts the
//! trained policies drove straight at the next target and stopped pressed against the
//! rack between, the guide saying sideways (docs/training.md, "The AGV along its path").
//!
//! A demo's entries are read the other way ([`AgvCommands::policy_entries`]), so
//! behaviour cloning sees the policy's own entries.

use super::config::TrainConfig;

/// Where the AGV's velocity sits in the raw observation, and the gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgvCommands {
    vx: usize,
    vz: usize,
    gain: f32,
    /// The safety field's margin (`agv_safety_margin_m`; 0: none).
    pub safety_margin_m: f32,
}

impl AgvCommands {
    /// The mapping `config` asks for, its entries among an observation's `names`; `None`
    /// when it asks for none.
    pub fn for_config(config: &TrainConfig, names: &[String]) -> Result<Option<Self>, String> {
        if config.agv_path_velocity_gain == 0.0 {
            return Ok(None);
        }
        if !config.path_guide {
            return Err(
                "agv_path_velocity_gain commands the AGV along the path guide: set path_guide too"
                    .into(),
            );
        }
        let find = |name: &str| {
            names.iter().position(|n| n == name).ok_or_else(|| {
                format!("agv_path_velocity_gain: the observation has no entry {name:?}")
            })
        };
        Ok(Some(AgvCommands {
            vx: find("agv/vx")?,
            vz: find("agv/vz")?,
            gain: config.agv_path_velocity_gain,
            safety_margin_m: config.agv_safety_margin_m,
        }))
    }

    /// The wanted velocity over the floor of the policy's entries `a` along `dir` (the
    /// guide's unit direction; zeros: the floor's X and Z), at most 1 long.
    fn wanted(a: [f32; 2], dir: [f32; 2]) -> [f32; 2] {
        let v = if dir == [0.0, 0.0] {
            a
        } else {
            let left = [-dir[1], dir[0]];
            [
                a[0] * dir[0] + a[1] * left[0],
                a[0] * dir[1] + a[1] * left[1],
            ]
        };
        let norm = (v[0] * v[0] + v[1] * v[1]).sqrt();
        if norm > 1.0 {
            [v[0] / norm, v[1] / norm]
        } else {
            v
        }
    }

    /// The env's two AGV entries for the policy's `a` (clipped to ±1) taken on the raw
    /// observation `obs`, where the guide's direction is `dir`; `limit` takes the wanted
    /// velocity to what the safety field lets through (or keeps it).
    pub fn env_entries(
        &self,
        obs: &[f32],
        a: [f32; 2],
        dir: [f32; 2],
        limit: impl Fn([f32; 2]) -> [f32; 2],
    ) -> [f32; 2] {
        let w = limit(Self::wanted(a, dir));
        [
            (self.gain * (w[0] - obs[self.vx])).clamp(-1.0, 1.0),
            (self.gain * (w[1] - obs[self.vz])).clamp(-1.0, 1.0),
        ]
    }

    /// A demo's two AGV entries `env` (taken on `obs`, where the guide's direction is
    /// `dir`) as the policy's: the velocity the command reaches (the inverse of
    /// [`AgvCommands::env_entries`] where it does not clip), along the guide's frame,
    /// clipped to ±1.
    pub fn policy_entries(&self, obs: &[f32], env: [f32; 2], dir: [f32; 2]) -> [f32; 2] {
        let v = [
            (obs[self.vx] + env[0] / self.gain).clamp(-1.0, 1.0),
            (obs[self.vz] + env[1] / self.gain).clamp(-1.0, 1.0),
        ];
        let a = if dir == [0.0, 0.0] {
            v
        } else {
            [
                v[0] * dir[0] + v[1] * dir[1],
                -v[0] * dir[1] + v[1] * dir[0],
            ]
        };
        [a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)]
    }

    /// [`AgvCommands::env_entries`] over rows, in place: `obs` of `obs_dim` entries a
    /// row, `actions` of `act_dim` a row (the AGV's first); `dir` gives a row's guide
    /// direction, `limit` its safety field's cut of a wanted velocity.
    pub fn map_env_rows(
        &self,
        obs: &[f32],
        obs_dim: usize,
        actions: &mut [f32],
        act_dim: usize,
        dir: impl Fn(&[f32]) -> [f32; 2],
        limit: impl Fn(&[f32], [f32; 2]) -> [f32; 2],
    ) {
        map_rows(obs, obs_dim, actions, act_dim, |o, a| {
            self.env_entries(o, a, dir(o), |w| limit(o, w))
        });
    }

    /// [`AgvCommands::policy_entries`] over rows, in place (a demo's actions).
    pub fn map_policy_rows(
        &self,
        obs: &[f32],
        obs_dim: usize,
        actions: &mut [f32],
        act_dim: usize,
        dir: impl Fn(&[f32]) -> [f32; 2],
    ) {
        map_rows(obs, obs_dim, actions, act_dim, |o, a| {
            self.policy_entries(o, a, dir(o))
        });
    }
}

/// Replaces each row's first two action entries by `map(its observation, them)`.
fn map_rows(
    obs: &[f32],
    obs_dim: usize,
    actions: &mut [f32],
    act_dim: usize,
    map: impl Fn(&[f32], [f32; 2]) -> [f32; 2],
) {
    for (o, a) in obs.chunks(obs_dim).zip(actions.chunks_mut(act_dim)) {
        [a[0], a[1]] = map(o, [a[0], a[1]]);
    }
}

/// The highest `agv_path_velocity_gain` whose held command does not overshoot: the gain
/// that reaches the wanted velocity at the decision's end, `v_max / (a_max · period · dt)`.
pub fn deadbeat_gain(scene: &crate::scene::Scene, decision_period: u32) -> f32 {
    let hold_s = decision_period as f32 * scene.dt_s();
    scene.agv.max_speed_mps / (scene.agv.max_accel_mps2 * hold_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn commands(gain: f32) -> AgvCommands {
        AgvCommands {
            vx: 0,
            vz: 1,
            gain,
            safety_margin_m: 0.0,
        }
    }

    #[test]
    fn the_entries_are_the_velocity_along_the_path_and_across_it() {
        let c = commands(2.0);
        let still = [0.0, 0.0];
        // The guide leads along +Z: forward at half speed asks for v = (0, 0.5), so the
        // env's entries are 2 · (0 − 0) and 2 · (0.5 − 0), clipped.
        assert_eq!(
            c.env_entries(&still, [0.5, 0.0], [0.0, 1.0], |w| w),
            [0.0, 1.0]
        );
        // Left of +Z is −X: a quarter of the top speed across, at rest, is −0.5 on X.
        assert_eq!(
            c.env_entries(&still, [0.0, 0.25], [0.0, 1.0], |w| w),
            [-0.5, 0.0]
        );
        // At the wanted velocity the command is 0; moving faster than asked, it brakes.
        assert_eq!(
            c.env_entries(&[0.0, 0.5], [0.5, 0.0], [0.0, 1.0], |w| w),
            [0.0, 0.0]
        );
        assert_eq!(
            c.env_entries(&[0.0, 0.8], [0.5, 0.0], [0.0, 1.0], |w| w),
            [0.0, -0.6]
        );
        // Both entries at 1 ask for the top speed (length 1), not √2 of it.
        let [x, z] = AgvCommands::wanted([1.0, 1.0], [1.0, 0.0]);
        assert!((x - 0.5f32.sqrt()).abs() < 1e-6 && (z - 0.5f32.sqrt()).abs() < 1e-6);
        // No direction (the path's end): the floor's X and Z.
        assert_eq!(
            c.env_entries(&still, [0.1, -0.2], [0.0, 0.0], |w| w),
            [0.2, -0.4]
        );
        // The safety field's cut comes before the command: a field that lets through
        // only a tenth of the wanted velocity asks 2 · (0.05 − 0) along +Z.
        let tenth = |w: [f32; 2]| [w[0] * 0.1, w[1] * 0.1];
        let [x, z] = c.env_entries(&still, [0.5, 0.0], [0.0, 1.0], tenth);
        assert!(x.abs() < 1e-6 && (z - 0.1).abs() < 1e-6, "{x} {z}");
    }

    #[test]
    fn a_demo_command_reads_back_as_the_entries_that_give_it() {
        let c = commands(2.0);
        let dir = [0.6, 0.8];
        for (obs, a) in [
            ([0.1, 0.2], [0.3, 0.2]),
            ([0.0, 0.0], [-0.4, 0.1]),
            ([0.3, 0.3], [0.5, -0.5]),
        ] {
            let env = c.env_entries(&obs, a, dir, |w| w);
            let back = c.policy_entries(&obs, env, dir);
            assert!(
                (back[0] - a[0]).abs() < 1e-5 && (back[1] - a[1]).abs() < 1e-5,
                "{a:?} → {env:?} → {back:?}"
            );
        }
        // A full-throttle key press at rest reads as the top speed along its axis: the
        // guide along +X, the key along +Z, so all of it is across (left of +X is +Z).
        assert_eq!(
            c.policy_entries(&[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]),
            [0.0, 0.5]
        );
    }

    #[test]
    fn the_config_needs_the_path_guide_and_the_agv_velocity() {
        let names: Vec<String> = ["agv/x", "agv/z", "agv/vx", "agv/vz"]
            .map(String::from)
            .to_vec();
        let mut config = TrainConfig {
            agv_path_velocity_gain: 3.0,
            ..TrainConfig::default()
        };
        let err = AgvCommands::for_config(&config, &names).unwrap_err();
        assert!(err.contains("path_guide"), "{err}");
        config.path_guide = true;
        let made = AgvCommands::for_config(&config, &names).unwrap().unwrap();
        assert_eq!(
            made,
            AgvCommands {
                vx: 2,
                vz: 3,
                gain: 3.0,
                safety_margin_m: 0.0,
            }
        );
        config.agv_path_velocity_gain = 0.0;
        assert_eq!(AgvCommands::for_config(&config, &names).unwrap(), None);
    }
}
