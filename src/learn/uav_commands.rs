//! How the policy commands a UAV that flies (`uav.mode: Free`), where the config asks for
//! more than the env's own entries: two options, each off by default.
//!
//! **`release_choice`**: the policy decides the release with a sixth action entry instead
//! of by the norm of its two horizontal entries. The env's rule is unchanged (a carried,
//! airborne UAV flies off when commanded horizontally with a norm of at least
//! [`RELEASE_ACTION`]); while the UAV is carried, a release entry above 0 sends the
//! horizontal entries' direction at norm 1 (the env flies it off if it is airborne), and
//! one at or below 0 sends no horizontal command (which a carried UAV ignores anyway);
//! while it flies free, the release entry is ignored. So the exploration noise on the
//! flight's direction no longer decides whether the UAV leaves: a Gaussian policy at
//! σ = 0.2 crosses a 0.9 norm on two entries with a probability of about e⁻¹⁰ a decision,
//! and at σ = 0.5 flies off whenever it is lifted.
//!
//! **`uav_velocity_gain: g`**: the UAV's lift entry, and its horizontal entries while it
//! flies free, command a velocity (in units of its top speed, as the observation's
//! `uav/vy`, `uav/vx`, `uav/vz` read) instead of an acceleration. The env's entry is the
//! proportional command `clamp(g · (v_wanted − v), ±1)`, held over the decision; at the
//! deadbeat gain `v_max / (a_max · period · dt)` the held acceleration reaches the wanted
//! velocity at the decision's end. The UAV has no drag, so an acceleration policy must
//! learn to brake before every pick-up and docking; a velocity policy stops by
//! commanding 0 (velocity setpoints, as autopilots such as PX4 take them offboard).
//!
//! **`uav_goal_frame`** (with `uav_velocity_gain` and `flight_guide`): while the UAV flies
//! free, its two horizontal entries are the velocity towards the next target and towards
//! its own AGV, along the flight guide's two directions (`v = a₃ · to_target + a₄ · to_home`,
//! its length at most the top speed), instead of along the floor's X and Z. Flying to the
//! target is then one constant command and flying home another; what the policy still
//! decides is when to lift, release, go, slow down, come home and land. With
//! **`uav_goal_frame_in_range`** the target direction counts only a next target within
//! the UAV's range of its AGV (`TargetFeatures::flight_directions`); beyond it the home
//! entry alone moves the UAV, so the two cannot cancel at the range's edge.
//!
//! **`final_flight_release`** (with `path_guide`): the carried UAV flies off only where
//! one flight from where its AGV stands takes every target left: all stand over racks,
//! each within the UAV's range less 0.5 m of the AGV
//! ([`super::target_features::TargetFeatures::one_flight_takes_all`]), the condition the
//! planner's final flight chain stages for. Elsewhere the horizontal entries of a carried
//! UAV are not sent (it lifts and lands on its AGV as a tethered one does). A mask on
//! an action that, anywhere else, leaves the coalition waiting on a UAV that must fly
//! home and dock before the AGV may drive on, which no demo shows.
//!
//! **`final_flight_lift`** (with `final_flight_release`): where the release is masked,
//! the carried UAV is also held down on its AGV (its lift entry commands the top speed
//! down), so it is airborne, at six times the AGV's step cost, only for the final
//! flight, as the planner's is, not carried aloft across the floor.
//!
//! A demo's action is read the other way ([`UavCommands::policy_action`]), so the
//! discriminator and behaviour cloning see the policy's own entries.

use super::config::TrainConfig;
use crate::sim::coalition::RELEASE_ACTION;

/// The env's action entries of a scene whose UAV flies.
const ENV_ENTRIES: usize = 5;

/// Where the UAV's entries sit in the raw observation, and the options in force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UavCommands {
    carried: usize,
    airborne: usize,
    vy: usize,
    vx: usize,
    vz: usize,
    release_choice: bool,
    velocity_gain: f32,
    goal_frame: bool,
    final_flight_release: bool,
    final_flight_lift: bool,
}

/// The flight guide's unit directions from the UAV: to the next target, to its AGV.
pub type FlightDirections = [[f32; 2]; 2];

impl UavCommands {
    /// The mapping `config` asks for, its entries among an observation's `names`; `None`
    /// when it asks for none, an error where the UAV does not fly.
    pub fn for_config(config: &TrainConfig, names: &[String]) -> Result<Option<Self>, String> {
        if config.uav_goal_frame_in_range && !config.uav_goal_frame {
            return Err("uav_goal_frame_in_range narrows uav_goal_frame: set both".into());
        }
        if config.uav_goal_frame && !(config.uav_velocity_gain > 0.0 && config.flight_guide) {
            return Err(
                "uav_goal_frame commands velocities along the flight guide's directions: set \
                 uav_velocity_gain and flight_guide too"
                    .into(),
            );
        }
        if !config.release_choice && config.uav_velocity_gain == 0.0 && !config.final_flight_release
        {
            return Ok(None);
        }
        let option = if config.release_choice {
            "release_choice"
        } else if config.uav_velocity_gain > 0.0 {
            "uav_velocity_gain"
        } else {
            "final_flight_release"
        };
        let find = |name: &str| {
            names.iter().position(|n| n == name).ok_or_else(|| {
                format!(
                    "{option} needs a scene whose UAV flies (uav.mode: Free): the observation has no entry {name:?}"
                )
            })
        };
        Ok(Some(UavCommands {
            carried: find("uav/carried")?,
            airborne: find("uav/airborne")?,
            vy: find("uav/vy")?,
            vx: find("uav/vx")?,
            vz: find("uav/vz")?,
            release_choice: config.release_choice,
            velocity_gain: config.uav_velocity_gain,
            goal_frame: config.uav_goal_frame,
            final_flight_release: config.final_flight_release,
            final_flight_lift: config.final_flight_lift,
        }))
    }

    /// Entries the policy has beyond the env's.
    pub fn extra_entries(&self) -> usize {
        usize::from(self.release_choice)
    }

    /// The velocity command's entry: `wanted` against the observed `v`.
    fn towards(&self, wanted: f32, v: f32) -> f32 {
        (self.velocity_gain * (wanted - v)).clamp(-1.0, 1.0)
    }

    /// The velocity whose command the env's entry `a` is (the inverse of
    /// [`UavCommands::towards`] where it does not clip).
    fn wanted(&self, a: f32, v: f32) -> f32 {
        (v + a / self.velocity_gain).clamp(-1.0, 1.0)
    }

    /// Whether the horizontal entries of a free UAV are along the flight guide's
    /// directions, which [`UavCommands::env_action`] then needs.
    pub fn uses_goal_frame(&self) -> bool {
        self.goal_frame
    }

    /// The wanted horizontal velocity (units of the top speed) of a free UAV's entries
    /// `a`: along X and Z, or with the goal frame along `dirs`, at most 1 long.
    fn horizontal_wanted(&self, a: [f32; 2], dirs: Option<FlightDirections>) -> [f32; 2] {
        match dirs.filter(|_| self.goal_frame) {
            Some([t, h]) => {
                let v = [a[0] * t[0] + a[1] * h[0], a[0] * t[1] + a[1] * h[1]];
                let norm = (v[0] * v[0] + v[1] * v[1]).sqrt();
                if norm > 1.0 {
                    [v[0] / norm, v[1] / norm]
                } else {
                    v
                }
            }
            None => a,
        }
    }

    /// The goal frame's entries of a wanted world velocity `v` (the inverse of
    /// [`UavCommands::horizontal_wanted`] where the two directions differ; along the
    /// target's direction alone where they do not), clipped to ±1.
    fn in_goal_frame(&self, v: [f32; 2], dirs: Option<FlightDirections>) -> [f32; 2] {
        let Some([t, h]) = dirs.filter(|_| self.goal_frame) else {
            return v;
        };
        let det = t[0] * h[1] - t[1] * h[0];
        let (a, b) = if det.abs() > 0.05 {
            (
                (v[0] * h[1] - v[1] * h[0]) / det,
                (t[0] * v[1] - t[1] * v[0]) / det,
            )
        } else {
            (v[0] * t[0] + v[1] * t[1], 0.0)
        };
        [a.clamp(-1.0, 1.0), b.clamp(-1.0, 1.0)]
    }

    /// The env's five entries for one policy action (clipped to ±1) taken on the raw
    /// observation `obs`; `dirs`, the flight guide's directions there (for the goal frame).
    pub fn env_action(
        &self,
        obs: &[f32],
        policy: &[f32],
        dirs: Option<FlightDirections>,
    ) -> [f32; ENV_ENTRIES] {
        let mut env = [policy[0], policy[1], policy[2], policy[3], policy[4]];
        let velocity = self.velocity_gain > 0.0;
        if velocity {
            env[2] = self.towards(policy[2], obs[self.vy]);
        }
        if obs[self.carried] > 0.5 {
            if self.release_choice {
                let (x, z) = (policy[3], policy[4]);
                let norm = (x * x + z * z).sqrt();
                let release = policy[5] > 0.0 && norm > 0.0;
                let (hx, hz) = if release {
                    (x / norm, z / norm)
                } else {
                    (0.0, 0.0)
                };
                env[3] = hx;
                env[4] = hz;
            }
        } else if velocity {
            let [wx, wz] = self.horizontal_wanted([policy[3], policy[4]], dirs);
            env[3] = self.towards(wx, obs[self.vx]);
            env[4] = self.towards(wz, obs[self.vz]);
        }
        env
    }

    /// A demo's five entries (`env`, taken on `obs`) as the policy's: the velocities the
    /// commands reach where `uav_velocity_gain` is set, and with `release_choice` the
    /// release entry, +1 where the step flew the UAV off (carried, airborne, the
    /// horizontal norm at least [`RELEASE_ACTION`]), else −1.
    pub fn policy_action(
        &self,
        obs: &[f32],
        env: &[f32],
        dirs: Option<FlightDirections>,
    ) -> Vec<f32> {
        let mut policy = env[..ENV_ENTRIES].to_vec();
        let carried = obs[self.carried] > 0.5;
        if self.velocity_gain > 0.0 {
            policy[2] = self.wanted(env[2], obs[self.vy]);
            if !carried {
                let v = [
                    self.wanted(env[3], obs[self.vx]),
                    self.wanted(env[4], obs[self.vz]),
                ];
                [policy[3], policy[4]] = self.in_goal_frame(v, dirs);
            }
        }
        if self.release_choice {
            let flies_off = carried
                && obs[self.airborne] > 0.5
                && (env[3] * env[3] + env[4] * env[4]).sqrt() >= RELEASE_ACTION;
            policy.push(if flies_off { 1.0 } else { -1.0 });
        }
        policy
    }

    /// Switches the release mask on or off (`eval --final-flight-release`).
    pub fn set_final_flight_release(&mut self, on: bool) {
        self.final_flight_release = on;
    }

    /// Switches the lift mask on or off (`eval --final-flight-lift`).
    pub fn set_final_flight_lift(&mut self, on: bool) {
        self.final_flight_lift = on;
    }

    /// [`UavCommands::env_action`] over rows: `obs` of `obs_dim` entries a row; `dirs`
    /// gives a row's flight guide directions (called only with the goal frame);
    /// `one_flight_takes_all`, whether a row's carried UAV may fly off (called only with
    /// `final_flight_release`, for a carried UAV): where not, its horizontal entries are 0,
    /// and with `final_flight_lift` its lift entry takes it down.
    pub fn env_actions(
        &self,
        obs: &[f32],
        obs_dim: usize,
        policy: &[f32],
        dirs: impl Fn(&[f32]) -> Option<FlightDirections>,
        one_flight_takes_all: impl Fn(&[f32]) -> bool,
    ) -> Vec<f32> {
        let k = ENV_ENTRIES + self.extra_entries();
        obs.chunks(obs_dim)
            .zip(policy.chunks(k))
            .flat_map(|(o, a)| {
                let mut env = self.env_action(o, a, self.goal_frame.then(|| dirs(o)).flatten());
                let carried = o[self.carried] > 0.5;
                if self.final_flight_release && carried && !one_flight_takes_all(o) {
                    env[3] = 0.0;
                    env[4] = 0.0;
                    if self.final_flight_lift {
                        env[2] = match self.velocity_gain > 0.0 {
                            true => self.towards(-1.0, o[self.vy]),
                            false => -1.0,
                        };
                    }
                }
                env
            })
            .collect()
    }

    /// [`UavCommands::policy_action`] over rows.
    pub fn policy_actions(
        &self,
        obs: &[f32],
        obs_dim: usize,
        env: &[f32],
        dirs: impl Fn(&[f32]) -> Option<FlightDirections>,
    ) -> Vec<f32> {
        obs.chunks(obs_dim)
            .zip(env.chunks(ENV_ENTRIES))
            .flat_map(|(o, a)| self.policy_action(o, a, self.goal_frame.then(|| dirs(o)).flatten()))
            .collect()
    }
}

/// The highest `uav_velocity_gain` whose held command does not overshoot: the gain that
/// reaches the wanted velocity at the decision's end, `v_max / (a_max · period · dt)`.
pub fn deadbeat_gain(scene: &crate::scene::Scene, decision_period: u32) -> f32 {
    let hold_s = decision_period as f32 * scene.dt_s();
    scene.uav.max_speed_mps / (scene.uav.max_accel_mps2 * hold_s)
}

#[cfg(test)]
mod tests {
    use super::super::config::Model;
    use super::*;

    /// Observation entries: agv/x, uav/vy, uav/airborne, uav/vx, uav/vz, uav/carried.
    fn commands(release_choice: bool, velocity_gain: f32, goal_frame: bool) -> UavCommands {
        let names: Vec<String> = [
            "agv/x",
            "uav/vy",
            "uav/airborne",
            "uav/vx",
            "uav/vz",
            "uav/carried",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let config = TrainConfig {
            release_choice,
            uav_velocity_gain: velocity_gain,
            uav_goal_frame: goal_frame,
            flight_guide: goal_frame,
            ..TrainConfig::for_model(Model::PpoCmaGail)
        };
        UavCommands::for_config(&config, &names).unwrap().unwrap()
    }

    const LIFTED: [f32; 6] = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    const FREE: [f32; 6] = [0.0, 0.5, 1.0, 0.25, -0.5, 0.0];

    #[test]
    fn a_carried_uav_leaves_at_norm_one_only_when_the_release_entry_asks() {
        let c = commands(true, 0.0, false);
        assert_eq!(c.extra_entries(), 1);
        let asked = c.env_action(&LIFTED, &[0.1, -0.2, 0.5, 0.3, -0.4, 0.01], None);
        assert_eq!(asked, [0.1, -0.2, 0.5, 0.6, -0.8]);
        assert!(asked[3].hypot(asked[4]) >= RELEASE_ACTION);
        let held = c.env_action(&LIFTED, &[0.1, -0.2, 0.5, 1.0, 1.0, 0.0], None);
        assert_eq!(held, [0.1, -0.2, 0.5, 0.0, 0.0]);
        let no_direction = c.env_action(&LIFTED, &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], None);
        assert_eq!(no_direction, [0.0; 5]);
    }

    #[test]
    fn the_final_flight_mask_keeps_a_carried_uav_docked_where_one_flight_does_not_finish() {
        let mut c = commands(true, 0.0, false);
        c.set_final_flight_release(true);
        let asked = [0.1, -0.2, 0.5, 0.3, -0.4, 1.0];
        // Row 1 stands elsewhere (its agv/x): one flight does not take all from there.
        let elsewhere = [0.5, 0.0, 1.0, 0.0, 0.0, 1.0];
        let rows: Vec<f32> = [LIFTED, elsewhere, FREE].concat();
        let policy: Vec<f32> = [asked, asked, asked].concat();
        let takes_all = |o: &[f32]| o[0] == 0.0;
        let env = c.env_actions(&rows, 6, &policy, |_| None, takes_all);
        assert_eq!(&env[..5], &[0.1, -0.2, 0.5, 0.6, -0.8]);
        assert_eq!(&env[5..10], &[0.1, -0.2, 0.5, 0.0, 0.0]);
        // A free UAV flies whatever the mask says.
        assert_eq!(&env[10..], &[0.1, -0.2, 0.5, 0.3, -0.4]);
        // With the lift mask the masked row's UAV is taken down too (no velocity gain:
        // the full command down); the others keep their lift.
        c.set_final_flight_lift(true);
        let env = c.env_actions(&rows, 6, &policy, |_| None, takes_all);
        assert_eq!(&env[5..10], &[0.1, -0.2, -1.0, 0.0, 0.0]);
        assert_eq!(env[2], 0.5);
        assert_eq!(env[12], 0.5);
        c.set_final_flight_lift(false);
        // Off, the same rows all fly off.
        c.set_final_flight_release(false);
        let env = c.env_actions(&rows, 6, &policy, |_| None, takes_all);
        assert_eq!(&env[5..10], &[0.1, -0.2, 0.5, 0.6, -0.8]);
    }

    #[test]
    fn a_free_uav_flies_by_its_horizontal_entries_whatever_the_release_entry() {
        let c = commands(true, 0.0, false);
        let a = c.env_action(&FREE, &[0.1, -0.2, 0.5, 0.3, -0.4, -1.0], None);
        assert_eq!(a, [0.1, -0.2, 0.5, 0.3, -0.4]);
        assert_eq!(
            c.env_action(&FREE, &[0.1, -0.2, 0.5, 0.3, -0.4, 1.0], None),
            a
        );
    }

    #[test]
    fn velocity_commands_are_the_gain_times_the_velocity_error_clipped() {
        let c = commands(false, 2.0, false);
        assert_eq!(c.extra_entries(), 0);
        // Free: lift (0.5, wanted 0.75: +0.5), x (0.25, wanted 0: −0.5), z (−0.5,
        // wanted 1: clipped).
        let a = c.env_action(&FREE, &[0.1, -0.2, 0.75, 0.0, 1.0], None);
        assert_eq!(a, [0.1, -0.2, 0.5, -0.5, 1.0]);
        // Carried: the lift is a velocity, the horizontal entries go as they are.
        let a = c.env_action(&LIFTED, &[0.1, -0.2, -0.25, 0.3, -0.4], None);
        assert_eq!(a, [0.1, -0.2, -0.5, 0.3, -0.4]);
        // A demo's accelerations read as the velocities they reach (where not clipped).
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        let demo = c.policy_action(&FREE, &[0.1, -0.2, 0.5, -0.5, 0.4], None);
        assert!(close(&demo, &[0.1, -0.2, 0.75, 0.0, -0.3]), "{demo:?}");
        let back = c.env_action(&FREE, &demo, None);
        assert!(close(&back, &[0.1, -0.2, 0.5, -0.5, 0.4]), "{back:?}");
    }

    #[test]
    fn in_the_goal_frame_a_free_uav_flies_along_the_flight_guides_directions() {
        let c = commands(false, 1.0, true);
        assert!(c.uses_goal_frame());
        // To the target along +X, home along +Z; at rest.
        let dirs = Some([[1.0, 0.0], [0.0, 1.0]]);
        let rest = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        assert_eq!(
            c.env_action(&rest, &[0.0, 0.0, 0.0, 0.5, 0.0], dirs),
            [0.0, 0.0, 0.0, 0.5, 0.0]
        );
        assert_eq!(
            c.env_action(&rest, &[0.0, 0.0, 0.0, 0.0, -0.25], dirs),
            [0.0, 0.0, 0.0, 0.0, -0.25]
        );
        // Both at full: the wanted velocity is cut to the top speed.
        let both = c.env_action(&rest, &[0.0, 0.0, 0.0, 1.0, 1.0], dirs);
        assert!((both[3] - 0.5f32.sqrt()).abs() < 1e-6 && (both[4] - both[3]).abs() < 1e-6);
        // A demo's free flight reads back in the frame; carried, the frame does not apply.
        let demo = c.policy_action(&rest, &[0.0, 0.0, 0.0, 0.3, -0.2], dirs);
        assert!(
            (demo[3] - 0.3).abs() < 1e-6 && (demo[4] + 0.2).abs() < 1e-6,
            "{demo:?}"
        );
        let carried = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
        assert_eq!(
            c.env_action(&carried, &[0.0, 0.0, 0.0, 0.3, -0.2], dirs),
            [0.0, 0.0, 0.0, 0.3, -0.2]
        );
        // The goal frame needs the velocities and the flight guide.
        let config = TrainConfig {
            uav_goal_frame: true,
            uav_velocity_gain: 1.0,
            ..TrainConfig::for_model(Model::PpoCmaGail)
        };
        let err = UavCommands::for_config(&config, &[]).unwrap_err();
        assert!(err.contains("flight_guide"), "{err}");
    }

    #[test]
    fn the_deadbeat_gain_reaches_the_wanted_velocity_in_one_decision() {
        let scene = crate::scene::Scene::load(std::path::Path::new("scenes/warehouse-shelves.ron"))
            .unwrap();
        let g = deadbeat_gain(&scene, 20);
        // 2 m/s over (3 m/s² · 20 · 0.02 s).
        assert!((g - 2.0 / 1.2).abs() < 1e-5, "{g}");
        // Rising at 0.5 of the top speed, wanted 0.9: the command g · 0.4, held 0.4 s.
        let c = commands(false, g, false);
        let rising = [0.0, 0.5, 1.0, 0.0, 0.0, 1.0];
        let a = c.env_action(&rising, &[0.0, 0.0, 0.9, 0.0, 0.0], None)[2];
        let top = scene.uav.max_speed_mps;
        let reached = 0.5 * top + a * scene.uav.max_accel_mps2 * 0.4;
        assert!((reached - 0.9 * top).abs() < 1e-4, "{reached}");
    }

    #[test]
    fn a_demo_step_that_flew_the_uav_off_reads_as_a_release() {
        let c = commands(true, 0.0, false);
        assert_eq!(
            c.policy_action(&LIFTED, &[0.0, 0.0, 0.2, 1.0, 0.0], None),
            vec![0.0, 0.0, 0.2, 1.0, 0.0, 1.0]
        );
        // Below the norm, on the floor, or already free: no release.
        assert_eq!(
            c.policy_action(&LIFTED, &[0.0, 0.0, 0.2, 0.6, 0.6], None)[5],
            -1.0
        );
        let floor = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(
            c.policy_action(&floor, &[0.0, 0.0, 0.2, 1.0, 0.0], None)[5],
            -1.0
        );
        assert_eq!(
            c.policy_action(&FREE, &[0.0, 0.0, 0.2, 1.0, 0.0], None)[5],
            -1.0
        );
        // Over rows, and back: the demo's release is the env's again.
        let obs = [LIFTED, LIFTED].concat();
        let env = [0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let rows = c.policy_actions(&obs, 6, &env, |_| None);
        assert_eq!(rows.len(), 12);
        assert_eq!(
            c.env_actions(&obs, 6, &rows, |_| None, |_| true),
            env.to_vec()
        );
    }

    #[test]
    fn a_tethered_observation_is_refused_with_the_reason() {
        let names = vec!["uav/airborne".to_string()];
        let config = TrainConfig {
            release_choice: true,
            ..TrainConfig::for_model(Model::PpoCmaGail)
        };
        let err = UavCommands::for_config(&config, &names).unwrap_err();
        assert!(
            err.contains("release_choice") && err.contains("uav.mode: Free"),
            "{err}"
        );
        let off = TrainConfig::for_model(Model::PpoCmaGail);
        assert_eq!(UavCommands::for_config(&off, &names).unwrap(), None);
    }
}
