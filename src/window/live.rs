//! Train mode (`agvuav train` without `--no-render`): the trainer runs on its own thread
//! and this window shows its env 0 as it goes, mirroring every coalition's transforms, the
//! targets and the episode into the window's world (whose own simulation does not step),
//! with the progress line in the HUD. Closing the window stops the run with a checkpoint.

use crate::sim::coalition::{Agv, CoalitionId, Uav};
use crate::sim::episode::{Episodes, StepInfos};
use crate::sim::targets::Cargo;
use crate::train::SharedLiveView;
use bevy::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The run being shown, and the flag that stops it.
#[derive(Resource)]
pub struct LiveTraining {
    pub view: SharedLiveView,
    pub stop: &'static AtomicBool,
    /// The progress line and the end message, copied each frame for the HUD.
    pub progress: String,
    pub finished: Option<String>,
}

pub fn plugin(app: &mut App) {
    app.add_systems(Update, mirror.run_if(resource_exists::<LiveTraining>));
    app.add_systems(Last, stop_on_exit.run_if(resource_exists::<LiveTraining>));
}

fn mirror(
    mut live: ResMut<LiveTraining>,
    mut agv: Query<(&mut Transform, &CoalitionId), (With<Agv>, Without<Uav>, Without<Cargo>)>,
    mut uav: Query<(&mut Transform, &mut Uav, &CoalitionId), (Without<Agv>, Without<Cargo>)>,
    mut cargo: Query<(&mut Transform, &mut Cargo), (Without<Agv>, Without<Uav>)>,
    mut episodes: ResMut<Episodes>,
    mut infos: ResMut<StepInfos>,
) {
    let Ok(shared) = live.view.lock() else {
        return;
    };
    let (view, progress, finished) = (
        shared.env.clone(),
        shared.progress.clone(),
        shared.finished.clone(),
    );
    drop(shared);
    live.progress = progress;
    live.finished = finished;
    let Some(view) = view else {
        return;
    };
    for (mut t, id) in &mut agv {
        if let Some(c) = view.coalitions.get(id.0) {
            *t = c.agv;
        }
    }
    for (mut t, mut u, id) in &mut uav {
        if let Some(c) = view.coalitions.get(id.0) {
            *t = c.uav;
            *u = c.uav_state;
        }
    }
    for (mut t, mut c) in &mut cargo {
        if let Some((center, collected)) = view.targets.get(c.index) {
            t.translation = *center;
            if c.collected != *collected {
                c.collected = *collected;
            }
        }
    }
    for (i, c) in view.coalitions.iter().enumerate() {
        if let (Some(e), Some(s)) = (episodes.0.get_mut(i), infos.0.get_mut(i)) {
            *e = c.episode;
            *s = c.info;
        }
    }
}

fn stop_on_exit(mut exits: MessageReader<AppExit>, live: Res<LiveTraining>) {
    if exits.read().last().is_some() {
        live.stop.store(true, Ordering::SeqCst);
    }
}
