//! `--screenshot PATH`: render a few frames, save the window as a PNG and exit, for tests,
//! docs and bug reports.

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use std::path::PathBuf;

/// Frames rendered before the capture, so meshes, shadows and the HUD have settled.
const FRAMES_BEFORE_CAPTURE: u32 = 20;
/// Least wall time before the capture: software Vulkan compiles its pipelines in the
/// background, and frames drawn before they are ready come out black.
pub(super) const SECONDS_BEFORE_CAPTURE: f32 = 6.0;
/// A capture with fewer lit pixels than this share is taken again a second later (on a
/// busy machine the pipelines can take longer than the wait above).
const MIN_LIT_SHARE: f32 = 0.2;
/// Give up waiting for a lit frame after this long and save what there is.
const SECONDS_GIVE_UP: f32 = 90.0;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Update, capture.run_if(resource_exists::<ScreenshotRequest>));
}

/// A pending screenshot.
#[derive(Resource, Clone, Debug)]
pub struct ScreenshotRequest {
    path: PathBuf,
    frames: u32,
    taken: bool,
    /// Wall time before which no capture is started.
    not_before: f32,
}

impl ScreenshotRequest {
    pub fn new(path: PathBuf) -> Self {
        ScreenshotRequest {
            path,
            frames: 0,
            taken: false,
            not_before: SECONDS_BEFORE_CAPTURE,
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
        && time.elapsed_secs() >= request.not_before
    {
        request.taken = true;
        let path = request.path.clone();
        commands.spawn(Screenshot::primary_window()).observe(
            move |captured: On<ScreenshotCaptured>,
                  mut commands: Commands,
                  mut request: ResMut<ScreenshotRequest>,
                  time: Res<Time<Real>>| {
                let lit = lit_share(&captured.image);
                if lit < MIN_LIT_SHARE && time.elapsed_secs() < SECONDS_GIVE_UP {
                    info!(
                        "screenshot: only {:.1} % of the frame is lit yet; again in 1 s",
                        100.0 * lit
                    );
                    request.taken = false;
                    request.not_before = time.elapsed_secs() + 1.0;
                    return;
                }
                save_to_disk(path.clone())(captured);
                commands.insert_resource(ScreenshotSaved);
            },
        );
    }
}

/// Share of pixels in the right half of the frame (away from the HUD) brighter than the
/// clear colour (any channel above 64 of 255): near 0 while only the clear pass or nothing
/// has been drawn, large once the floor and racks are. 8-bit RGBA or BGRA frames.
fn lit_share(image: &Image) -> f32 {
    let Some(data) = image.data.as_ref() else {
        return 0.0;
    };
    let width = image.width() as usize;
    let (mut lit, mut total) = (0usize, 0usize);
    for (i, p) in data.chunks_exact(4).enumerate() {
        if i % width.max(1) >= width / 2 {
            total += 1;
            if p[0] > 64 || p[1] > 64 || p[2] > 64 {
                lit += 1;
            }
        }
    }
    lit as f32 / total.max(1) as f32
}
