//! The window (feature `window`): the warehouse in 3D, driven with keyboard or gamepad,
//! with a HUD. It adds plugins on top of the same [`SimPlugin`] the headless env runs,
//! stepping [`SimStep`](crate::sim::SimStep) from `FixedUpdate` at the scene's rate.

pub mod autopilot;
pub mod camera;
pub mod driver;
mod frame_rate;
mod hud;
pub mod input;
pub mod live;
mod rays;
pub mod recorder;
pub mod render;
pub mod replay;
mod screenshot;
pub mod session;

use crate::demo::{Demo, DemoHeader, DemoWriter};
use crate::scene::Scene;
use crate::sim::SimPlugin;
use bevy::prelude::*;
use bevy::window::WindowResolution;
use std::path::PathBuf;
use std::sync::Arc;

pub use session::{Mode, Session};

/// What the window is opened for.
#[derive(Debug)]
pub struct WindowOptions {
    pub scene: Arc<Scene>,
    /// Path the scene came from, shown in the title.
    pub scene_path: PathBuf,
    /// Seed of the first episode; later episodes derive theirs from it.
    pub seed: u64,
    /// Render a few frames, save a PNG here and exit.
    pub screenshot: Option<PathBuf>,
    /// Count the frames drawn in this many seconds (without vsync), print the rate, exit.
    pub frame_rate: Option<f32>,
    /// The camera to start with.
    pub camera: camera::CameraChoice,
    pub mode: ModeOptions,
    /// Start with the ray gizmos on.
    pub show_rays: bool,
    /// Start with the HUD drawn.
    pub show_hud: bool,
}

/// Drive, record to a file, or replay a file.
#[derive(Debug)]
pub enum ModeOptions {
    Drive,
    Record {
        out: PathBuf,
        steps: u64,
        /// Replace `out` if it exists (`record --force`).
        replace: bool,
    },
    Replay {
        demo: Box<Demo>,
        speed: usize,
        /// Steps run at once before the replay shows.
        from_step: usize,
    },
    Watch {
        policy: Box<crate::loaded_policy::LoadedPolicy>,
        /// Actions drawn from the policy's Gaussian, not its mean.
        sampled: bool,
    },
    /// Show a run training on another thread (its env 0 and progress).
    Train {
        view: crate::train::SharedLiveView,
        stop: &'static std::sync::atomic::AtomicBool,
    },
}

/// A demo replays only on a scene with its observation layout.
fn check_replay_scene(scene: &Scene, demo: &Demo) -> Result<(), String> {
    {
        demo.check_layout(&crate::sim::obs::ObsLayout::for_scene(scene))?;
        if demo.header.scene_hash != scene.content_hash() {
            warn!(
                "the demo was recorded on another version of scene {:?}: the replay may drift",
                demo.header.scene
            );
        }
        Ok(())
    }
}

/// Opens the window and runs until it is closed.
pub fn run(options: WindowOptions) -> Result<(), String> {
    let mut app = App::new();
    let title = format!("agvuav — {}", options.scene_path.display());
    app.add_plugins(
        DefaultPlugins
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title,
                    resolution: WindowResolution::new(1280, 720),
                    present_mode: if options.frame_rate.is_some() {
                        bevy::window::PresentMode::AutoNoVsync
                    } else {
                        bevy::window::PresentMode::default()
                    },
                    ..default()
                }),
                ..default()
            })
            .set(bevy::log::LogPlugin {
                filter: "wgpu=error,naga=warn,bevy_render=warn".into(),
                ..default()
            }),
    );
    app.add_plugins(bevy_egui::EguiPlugin::default());
    app.add_plugins(SimPlugin {
        scene: options.scene.clone(),
    });
    app.insert_resource(Time::<Fixed>::from_hz(f64::from(
        options.scene.physics.step_hz,
    )));
    let summary = recorder::RecordSummary::default();
    let mut recording = None;
    match options.mode {
        ModeOptions::Drive => {
            app.insert_resource(Session::new(Mode::Drive, options.seed));
        }
        ModeOptions::Record {
            out,
            steps,
            replace,
        } => {
            let header = DemoHeader::new(&options.scene, options.seed, "human");
            let writer = DemoWriter::create(&out, &header, replace)
                .map_err(|e| format!("cannot record to {}: {e}", out.display()))?;
            app.insert_resource(Session::new(Mode::Record, options.seed));
            app.insert_resource(
                recorder::Recorder::new(writer, steps).reporting_to(summary.clone()),
            );
            app.insert_resource(summary.clone());
            recording = Some(out);
        }
        ModeOptions::Replay {
            demo,
            speed,
            from_step,
        } => {
            check_replay_scene(&options.scene, &demo)?;
            let mut session = Session::new(Mode::Replay, demo.header.seed);
            // A screenshot of a replay shows its start: replayed in wall time, the planner
            // had collected a target by the time the software renderer gave a lit frame.
            session.paused = options.screenshot.is_some();
            app.insert_resource(session);
            let mut replayer = replay::Replayer::new(*demo, speed);
            replayer.skip = from_step;
            app.insert_resource(replayer);
        }
        ModeOptions::Train { view, stop } => {
            app.insert_resource(Session::new(Mode::Train, options.seed));
            app.insert_resource(live::LiveTraining {
                view,
                stop,
                progress: String::new(),
                finished: None,
            });
        }
        ModeOptions::Watch { policy, sampled } => {
            app.insert_resource(Session::new(Mode::Watch, options.seed));
            let draws = sampled.then(|| crate::rng::Rng::new(options.seed));
            app.insert_resource(autopilot::Autopilot::new(*policy, draws));
        }
    }
    let size = options.scene.room.size_x_m.max(options.scene.room.size_z_m);
    app.insert_resource(options.camera.mode(size));
    if let Some(path) = options.screenshot.clone() {
        app.insert_resource(screenshot::ScreenshotRequest::new(path));
    }
    if let Some(seconds) = options.frame_rate {
        app.insert_resource(frame_rate::FrameRateRequest::new(seconds));
    }
    app.insert_resource(rays::ShowRays(options.show_rays));
    app.insert_resource(hud::ShowHud(options.show_hud));
    app.insert_resource(input::PilotMapping {
        free_flight: !options.scene.uav.mode.is_tethered(),
    });
    app.add_plugins((
        render::plugin,
        camera::plugin,
        input::plugin,
        driver::plugin,
        recorder::plugin,
        replay::plugin,
        rays::plugin,
        autopilot::plugin,
        live::plugin,
        hud::plugin,
        screenshot::plugin,
        frame_rate::plugin,
    ));
    let exit = app.run();
    if let Some(out) = recording {
        let (recorded, error) = summary.0.lock().map(|s| s.clone()).unwrap_or_default();
        println!("recorded {recorded} steps to {}", out.display());
        if let Some(e) = error {
            return Err(format!(
                "recording stopped: cannot write {}: {e}",
                out.display()
            ));
        }
    }
    match exit {
        AppExit::Success => Ok(()),
        AppExit::Error(code) => Err(format!("the window exited with code {code}")),
    }
}
