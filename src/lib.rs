//! agvuav: an AGV–UAV transport coalition in a smart warehouse (Guo & Li 2023), simulated
//! with Bevy + rapier, driven headless through a gym-style API or in a window.

#![allow(clippy::too_many_arguments, clippy::type_complexity)] // Bevy systems take many params.

pub mod bench;
pub mod cli;
pub mod demo;
pub mod experiment;
pub mod floor_grid;
pub mod guard;
pub mod gym;
pub mod keyboard_hands;
pub mod learn;
pub mod loaded_policy;
pub mod planner;
pub mod rng;
pub mod rollout;
pub mod scene;
pub mod shaping;
pub mod sim;
pub mod soak;
pub mod telemetry;
pub mod train;
#[cfg(feature = "window")]
pub mod window;
