//! `--screenshot PATH`: render a few frames, save the window as a PNG and exit, for tests,
//! docs and bug reports.

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use std::path::PathBuf;

/// Frames rendered before the capture, so meshes, shadows and the HUD have settled.
const FRAMES_BEFORE_CAPTURE: u32 = 20;
/// Least wall time before the capture: software Vulkan compiles its pipelines in the
/// background, and frames drawn before they are ready come out black.
const SECONDS_BEFORE_CAPTURE: f32 = 6.0;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Update, capture.run_if(resource_exists::<ScreenshotRequest>));
}

/// A pending screenshot.
#[derive(Resource, Clone, Debug)]
pub struct ScreenshotRequest {
    path: PathBuf,
    frames: u32,
    taken: bool,
}

impl ScreenshotRequest {
    pub fn new(path: PathBuf) -> Self {
        ScreenshotRequest {
            path,
            frames: 0,
            taken: false,
        }
    }
}

/// Set once the PNG is written.
#[derive(Resource)]
struct ScreenshotSaved;

fn capture(
    mut commands: Commands,
    mut request: ResMut<ScreenshotRequest>,
    saved: Option<Res<ScreenshotSaved>>,
    mut exit: MessageWriter<AppExit>,
    time: Res<Time<Real>>,
) {
    request.frames += 1;
    if saved.is_some() {
        exit.write(AppExit::Success);
    } else if !request.taken
        && request.frames >= FRAMES_BEFORE_CAPTURE
        && time.elapsed_secs() >= SECONDS_BEFORE_CAPTURE
    {
        request.taken = true;
        commands
            .spawn(Screenshot::primary_window())
            .observe(save_to_disk(request.path.clone()))
            .observe(|_: On<ScreenshotCaptured>, mut commands: Commands| {
                commands.insert_resource(ScreenshotSaved)
            });
    }
}
