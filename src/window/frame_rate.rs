//! `--frame-rate SECONDS`: after a warm-up (software Vulkan compiles its pipelines in the
//! background), count the frames drawn in SECONDS of wall time, print the rate and exit:
//! the window's own speed, to compare builds (`bench/window-frames.sh`). The window then
//! presents without vsync, so the rate is not capped at the display's.

use super::screenshot::SECONDS_BEFORE_CAPTURE as WARM_UP_SECONDS;
use bevy::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Update, count.run_if(resource_exists::<FrameRateRequest>));
}

/// A pending frame count.
#[derive(Resource, Clone, Debug)]
pub struct FrameRateRequest {
    seconds: f32,
    frames: u32,
    /// Wall time and frame count when counting started.
    started: Option<(f32, u32)>,
}

impl FrameRateRequest {
    pub fn new(seconds: f32) -> Self {
        FrameRateRequest {
            seconds,
            frames: 0,
            started: None,
        }
    }
}

fn count(
    mut request: ResMut<FrameRateRequest>,
    mut exit: MessageWriter<AppExit>,
    time: Res<Time<Real>>,
) {
    request.frames += 1;
    let now = time.elapsed_secs();
    match request.started {
        None if now >= WARM_UP_SECONDS => request.started = Some((now, request.frames)),
        Some((start, first)) if now - start >= request.seconds => {
            let frames = request.frames - first;
            let rate = f64::from(frames) / f64::from(now - start);
            println!(
                "{frames} frames in {:.1} s: {rate:.1} frames/s, {:.2} ms a frame",
                now - start,
                1000.0 / rate
            );
            exit.write(AppExit::Success);
        }
        _ => {}
    }
}
