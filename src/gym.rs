//! Pendulum-v1 and MountainCarContinuous-v0, ported from gymnasium 1.x so the learners can be
//! checked on the paper's gym tasks (§4.1). They match gymnasium's trajectories to 1e-5
//! (`scripts/gym_fixtures.py` records them; `tests/fixtures/gym-*.json`), including its
//! arithmetic: the pendulum in f64, the car in f32 as NumPy 2 computes it.

use crate::rng::Rng;

/// A continuous-control task with a gymnasium-style API and its time limit.
pub trait GymEnv: Send {
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// gymnasium's `max_episode_steps` (truncation).
    fn max_steps(&self) -> u32;
    /// Draws an initial state as gymnasium does (same distribution, our RNG).
    fn reset(&mut self, rng: &mut Rng) -> Vec<f32>;
    /// One step: observation, reward, terminated (the time limit is the caller's).
    fn step(&mut self, action: &[f32]) -> (Vec<f32>, f32, bool);
    /// The action bound: a policy's action in [−1, 1] is multiplied by it.
    fn action_scale(&self) -> f32 {
        1.0
    }
}

/// Pendulum-v1: swing up and balance; θ = 0 is upright.
#[derive(Clone, Debug, Default)]
pub struct Pendulum {
    /// (θ, θ̇), in f64 as gymnasium keeps it.
    pub state: [f64; 2],
}

impl Pendulum {
    const MAX_SPEED: f64 = 8.0;
    const MAX_TORQUE: f64 = 2.0;
    const DT: f64 = 0.05;
    const G: f64 = 10.0;
    const M: f64 = 1.0;
    const L: f64 = 1.0;

    pub fn from_state(theta: f64, theta_dot: f64) -> Self {
        Pendulum {
            state: [theta, theta_dot],
        }
    }

    pub fn obs(&self) -> Vec<f32> {
        let [th, thdot] = self.state;
        vec![th.cos() as f32, th.sin() as f32, thdot as f32]
    }
}

fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl GymEnv for Pendulum {
    fn obs_dim(&self) -> usize {
        3
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn max_steps(&self) -> u32 {
        200
    }
    fn action_scale(&self) -> f32 {
        Self::MAX_TORQUE as f32
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        let th = f64::from(rng.range_f32(-1.0, 1.0)) * std::f64::consts::PI;
        let thdot = f64::from(rng.range_f32(-1.0, 1.0));
        self.state = [th, thdot];
        self.obs()
    }

    fn step(&mut self, action: &[f32]) -> (Vec<f32>, f32, bool) {
        let [th, thdot] = self.state;
        // gymnasium keeps the action in f32: NumPy 2 computes `3/(m l²)·u` and `0.001·u²`
        // in f32 and adds them to the f64 state terms.
        let u = action[0].clamp(-Self::MAX_TORQUE as f32, Self::MAX_TORQUE as f32);
        let torque = f64::from((3.0 / (Self::M * Self::L * Self::L)) as f32 * u);
        let effort = f64::from(0.001f32 * (u * u));
        let costs = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + effort;
        let new_thdot = (thdot + (3.0 * Self::G / (2.0 * Self::L) * th.sin() + torque) * Self::DT)
            .clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
        let new_th = th + new_thdot * Self::DT;
        self.state = [new_th, new_thdot];
        (self.obs(), -costs as f32, false)
    }
}

/// MountainCarContinuous-v0: reach the flag on the right hill (+100), paying 0.1·a² a step.
#[derive(Clone, Debug, Default)]
pub struct MountainCarContinuous {
    /// (position, velocity), in f32 as gymnasium keeps it.
    pub state: [f32; 2],
}

impl MountainCarContinuous {
    const MIN_POSITION: f32 = -1.2;
    const MAX_POSITION: f32 = 0.6;
    const MAX_SPEED: f32 = 0.07;
    const GOAL_POSITION: f32 = 0.45;
    const POWER: f32 = 0.0015;

    pub fn from_state(position: f32, velocity: f32) -> Self {
        MountainCarContinuous {
            state: [position, velocity],
        }
    }
}

impl GymEnv for MountainCarContinuous {
    fn obs_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn max_steps(&self) -> u32 {
        999
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.state = [rng.range_f32(-0.6, -0.4), 0.0];
        self.state.to_vec()
    }

    fn step(&mut self, action: &[f32]) -> (Vec<f32>, f32, bool) {
        let [mut position, mut velocity] = self.state;
        let force = action[0].clamp(-1.0, 1.0);
        // NumPy 2: f32 scalars with Python floats stay f32; math.cos runs in f64.
        let gravity = (0.0025 * f64::from(3.0 * position).cos()) as f32;
        velocity += force * Self::POWER - gravity;
        velocity = velocity.clamp(-Self::MAX_SPEED, Self::MAX_SPEED);
        position += velocity;
        position = position.clamp(Self::MIN_POSITION, Self::MAX_POSITION);
        if position == Self::MIN_POSITION && velocity < 0.0 {
            velocity = 0.0;
        }
        let terminated = position >= Self::GOAL_POSITION && velocity >= 0.0;
        let mut reward = if terminated { 100.0 } else { 0.0 };
        reward -= f64::from(action[0]).powi(2) * 0.1;
        self.state = [position, velocity];
        (self.state.to_vec(), reward as f32, terminated)
    }
}
