//! The window for real: a screenshot under Xvfb with Mesa's software Vulkan must show the
//! AGV, the UAV and every target in their colours; synthetic keyboard and gamepad input
//! through Bevy's input resources and messages must give the documented actions.
#![cfg(feature = "window")]

use agvuav::scene::Scene;
use agvuav::window::input::{InputSource, PilotInput};
use agvuav::window::render::{AGV_RGB, UAV_RGB};
use bevy::input::gamepad::{
    GamepadConnection, GamepadConnectionEvent, RawGamepadAxisChangedEvent, RawGamepadEvent,
};
use bevy::input::keyboard::{Key, KeyboardInput};
use bevy::input::{ButtonState, InputPlugin};
use bevy::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Runs `agvuav ARGS` under `xvfb-run` with software Vulkan; returns its stdout.
fn under_xvfb(args: &[&str]) -> String {
    let found = Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .map(|o| o.status.success());
    assert!(
        found.unwrap_or(false),
        "xvfb-run is missing: run scripts/deps.sh (installs xvfb mesa-vulkan-drivers libvulkan1)"
    );
    let out = Command::new("xvfb-run")
        .args([
            "-a",
            "-s",
            "-screen 0 1280x720x24",
            env!("CARGO_BIN_EXE_agvuav"),
        ])
        .args(args)
        .env(
            "VK_ICD_FILENAMES",
            "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json",
        )
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "agvuav {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// RGB pixels of a PNG.
fn read_png(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let pixels = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, pixels)
}

/// Hue in degrees, saturation and value of an sRGB colour.
fn hsv(rgb: [f32; 3]) -> (f32, f32, f32) {
    let max = rgb.iter().cloned().fold(0.0, f32::max);
    let min = rgb.iter().cloned().fold(1.0, f32::min);
    let d = max - min;
    let hue = if d == 0.0 {
        0.0
    } else if max == rgb[0] {
        60.0 * ((rgb[1] - rgb[2]) / d).rem_euclid(6.0)
    } else if max == rgb[1] {
        60.0 * ((rgb[2] - rgb[0]) / d + 2.0)
    } else {
        60.0 * ((rgb[0] - rgb[1]) / d + 4.0)
    };
    (hue, if max == 0.0 { 0.0 } else { d / max }, max)
}

/// Pixels whose hue is within 12° of `color`'s and that are clearly coloured.
fn pixels_like(pixels: &[[u8; 3]], color: [f32; 3]) -> usize {
    let (want, _, _) = hsv(color);
    pixels
        .iter()
        .filter(|p| {
            let (h, s, v) = hsv(p.map(|c| f32::from(c) / 255.0));
            let dh = (h - want).abs().min(360.0 - (h - want).abs());
            dh < 12.0 && s > 0.35 && v > 0.25
        })
        .count()
}

/// Asserts the 1280×720 PNG shows the AGV, the UAV and each of the scene's targets in
/// their colours; returns its pixels.
fn assert_shows_coalition_and_targets(png: &Path, scene_file: &str) -> Vec<[u8; 3]> {
    assert_shows(png, scene_file, true)
}

/// The AGV, every target and, with `uav`, the UAV, each in its colour.
fn assert_shows(png: &Path, scene_file: &str, uav: bool) -> Vec<[u8; 3]> {
    let (w, h, pixels) = read_png(png);
    assert_eq!((w, h), (1280, 720));
    let scene = Scene::load(&repo(scene_file)).unwrap();
    let mut wanted = vec![("AGV", AGV_RGB)];
    if uav {
        wanted.push(("UAV", UAV_RGB));
    }
    wanted.extend(scene.targets.iter().map(|t| (t.name.as_str(), t.color_rgb)));
    for (name, color) in wanted {
        let n = pixels_like(&pixels, color);
        assert!(
            n >= 15,
            "{name}: only {n} pixels of its colour in {}",
            png.display()
        );
    }
    pixels
}

#[test]
fn play_screenshot_shows_the_coalition_and_every_target() {
    let out = std::env::temp_dir().join(format!("agvuav-play-{}.png", std::process::id()));
    under_xvfb(&[
        "play",
        "--scene",
        "scenes/warehouse.ron",
        "--camera",
        "top-down",
        "--screenshot",
        out.to_str().unwrap(),
    ]);
    let pixels = assert_shows_coalition_and_targets(&out, "scenes/warehouse.ron");
    // The floor and racks are grey: most of the picture is not any of those colours.
    assert!(pixels_like(&pixels, AGV_RGB) < pixels.len() / 20);
}

/// A bare app with Bevy's input and ours.
fn input_app() -> App {
    let mut app = App::new();
    app.add_plugins((InputPlugin, agvuav::window::input::plugin));
    app.update();
    app
}

fn press(app: &mut App, key: KeyCode, state: ButtonState) {
    let window = Entity::PLACEHOLDER;
    app.world_mut().write_message(KeyboardInput {
        key_code: key,
        logical_key: Key::Unidentified(bevy::input::keyboard::NativeKey::Unidentified),
        state,
        text: None,
        repeat: false,
        window,
    });
}

#[test]
fn keys_map_to_the_documented_actions() {
    let mut app = input_app();
    assert_eq!(
        app.world().resource::<PilotInput>().source,
        InputSource::None
    );
    press(&mut app, KeyCode::KeyW, ButtonState::Pressed);
    press(&mut app, KeyCode::KeyD, ButtonState::Pressed);
    press(&mut app, KeyCode::Space, ButtonState::Pressed);
    app.update();
    let pilot = *app.world().resource::<PilotInput>();
    assert_eq!(pilot.action, [1.0, -1.0, 1.0, 0.0, 0.0]);
    assert_eq!(pilot.source, InputSource::Keyboard);
    press(&mut app, KeyCode::KeyW, ButtonState::Released);
    press(&mut app, KeyCode::Space, ButtonState::Released);
    press(&mut app, KeyCode::KeyF, ButtonState::Pressed);
    press(&mut app, KeyCode::ArrowDown, ButtonState::Pressed);
    app.update();
    assert_eq!(
        app.world().resource::<PilotInput>().action,
        [1.0, 1.0, -1.0, 0.0, 0.0]
    );
    // The free UAV's keys fill the last two entries.
    press(&mut app, KeyCode::KeyL, ButtonState::Pressed);
    press(&mut app, KeyCode::KeyI, ButtonState::Pressed);
    app.update();
    assert_eq!(
        app.world().resource::<PilotInput>().action,
        [1.0, 1.0, -1.0, 1.0, -1.0]
    );
}

/// Plugs or unplugs a pad, writing the messages bevy_gilrs writes.
fn plug(app: &mut App, pad: Entity, connection: GamepadConnection) {
    let event = GamepadConnectionEvent::new(pad, connection);
    app.world_mut()
        .write_message(RawGamepadEvent::Connection(event.clone()));
    app.world_mut().write_message(event);
    app.update();
}

/// Spawns a gamepad entity and connects it, as bevy_gilrs does.
fn connect_pad(app: &mut App) -> Entity {
    let pad = app.world_mut().spawn_empty().id();
    let connected = GamepadConnection::Connected {
        name: "test pad".into(),
        vendor_id: None,
        product_id: None,
    };
    plug(app, pad, connected);
    pad
}

fn axis(app: &mut App, pad: Entity, axis: GamepadAxis, value: f32) {
    let event = RawGamepadAxisChangedEvent::new(pad, axis, value);
    app.world_mut().write_message(RawGamepadEvent::Axis(event));
    app.world_mut().write_message(event);
}

#[test]
fn gamepad_sticks_pass_analog_values_through_and_unplugging_is_seen() {
    let mut app = input_app();
    let pad = connect_pad(&mut app);
    app.update();
    axis(&mut app, pad, GamepadAxis::LeftStickX, 0.5);
    axis(&mut app, pad, GamepadAxis::LeftStickY, 0.25);
    axis(&mut app, pad, GamepadAxis::RightStickY, -0.75);
    app.update();
    let pilot = *app.world().resource::<PilotInput>();
    assert_eq!(pilot.source, InputSource::Gamepad);
    assert_eq!(pilot.pads, 1);
    let want = [0.5, -0.25, -0.75, 0.0, 0.0];
    for (got, want) in pilot.action.iter().zip(want) {
        assert!((got - want).abs() < 1e-3, "{:?} vs {want:?}", pilot.action);
    }
    // The keyboard wins while a key is held.
    press(&mut app, KeyCode::KeyA, ButtonState::Pressed);
    app.update();
    assert_eq!(
        app.world().resource::<PilotInput>().action,
        [-1.0, 0.0, 0.0, 0.0, 0.0]
    );
    press(&mut app, KeyCode::KeyA, ButtonState::Released);
    plug(&mut app, pad, GamepadConnection::Disconnected);
    app.update();
    let pilot = *app.world().resource::<PilotInput>();
    assert_eq!(pilot.unplugs, 1);
    assert_eq!(pilot.pads, 0);
    assert_eq!(pilot.source, InputSource::None);
}

#[test]
fn replay_screenshot_shows_the_coalition_and_every_target() {
    let out = std::env::temp_dir().join(format!("agvuav-replay-{}.png", std::process::id()));
    under_xvfb(&[
        "replay",
        "demos/planner-small.ron",
        "--camera",
        "top-down",
        "--screenshot",
        out.to_str().unwrap(),
    ]);
    assert_shows_coalition_and_targets(&out, "scenes/small.ron");
}

#[test]
fn in_a_free_flight_scene_the_right_stick_flies_the_uav_and_does_not_lift_it() {
    let mut app = input_app();
    app.insert_resource(agvuav::window::input::PilotMapping { free_flight: true });
    let pad = connect_pad(&mut app);
    app.update();
    axis(&mut app, pad, GamepadAxis::RightStickX, 0.5);
    axis(&mut app, pad, GamepadAxis::RightStickY, 0.75);
    app.update();
    let pilot = *app.world().resource::<PilotInput>();
    // Stick up is forward, −Z, as for the AGV; the lift stays with the triggers (0 here).
    let want = [0.0, 0.0, 0.0, 0.5, -0.75];
    for (got, want) in pilot.action.iter().zip(want) {
        assert!((got - want).abs() < 1e-3, "{:?} vs {want:?}", pilot.action);
    }
}

#[test]
fn a_free_uav_is_drawn_where_it_flies_away_from_its_agv() {
    // The planner flies the UAV over the wall (from step 155); at step 235 it is 1.6 m out.
    let id = std::process::id();
    let demo = std::env::temp_dir().join(format!("agvuav-flight-{id}.ron"));
    let out = std::env::temp_dir().join(format!("agvuav-flight-{id}.png"));
    let scene = "tests/fixtures/wall-free.ron";
    let planned = Command::new(env!("CARGO_BIN_EXE_agvuav"))
        .args([
            "expert",
            "--scene",
            scene,
            "--episodes",
            "1",
            "--flights",
            "steps",
        ])
        .args(["--decision-period", "1", "--out", demo.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(planned.status.success(), "{planned:?}");
    under_xvfb(&[
        "replay",
        demo.to_str().unwrap(),
        "--scene",
        scene,
        "--from-step",
        "235",
        "--camera",
        "top-down",
        "--screenshot",
        out.to_str().unwrap(),
    ]);
    let (w, _, pixels) = read_png(&out);
    let centroid = |color: [f32; 3]| {
        let want = hsv(color).0;
        let (mut sum, mut n) = ((0.0, 0.0), 0.0);
        for (i, p) in pixels.iter().enumerate() {
            let (h, s, v) = hsv(p.map(|c| f32::from(c) / 255.0));
            let dh = (h - want).abs().min(360.0 - (h - want).abs());
            // Right of the HUD only.
            if dh < 12.0 && s > 0.35 && v > 0.25 && (i as u32 % w) > 360 {
                sum.0 += (i as u32 % w) as f32;
                sum.1 += (i as u32 / w) as f32;
                n += 1.0;
            }
        }
        assert!(n >= 15.0, "{color:?}: {n} pixels");
        (sum.0 / n, sum.1 / n)
    };
    let (agv, uav) = (centroid(AGV_RGB), centroid(UAV_RGB));
    let apart = ((agv.0 - uav.0).powi(2) + (agv.1 - uav.1).powi(2)).sqrt();
    assert!(apart > 40.0, "the UAV is drawn {apart:.0} px from its AGV");
    let _ = (std::fs::remove_file(&demo), std::fs::remove_file(&out));
}

/// The window's record session on `scene_file` without the renderer (one fixed step per
/// update), recording to a temporary file named after `name`; returns the app, updated
/// once, and the file.
fn recording_app(scene_file: &str, name: &str) -> (App, PathBuf) {
    use agvuav::demo::{DemoHeader, DemoWriter};
    use agvuav::sim::SimPlugin;
    use agvuav::window::recorder::Recorder;
    use agvuav::window::session::{Mode, Session};
    use bevy::time::TimeUpdateStrategy;
    use std::sync::Arc;
    use std::time::Duration;

    let scene = Arc::new(Scene::load(&repo(scene_file)).unwrap());
    let out = std::env::temp_dir().join(format!("agvuav-{name}-{}.ron", std::process::id()));
    let writer = DemoWriter::create(&out, &DemoHeader::new(&scene, 0, "test"), false).unwrap();
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        InputPlugin,
        TransformPlugin,
        SimPlugin { scene },
    ));
    app.insert_resource(Time::<Fixed>::from_hz(50.0));
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(
        20,
    )));
    app.insert_resource(Session::new(Mode::Record, 0));
    app.insert_resource(Recorder::new(writer, 10_000));
    app.add_plugins((
        agvuav::window::input::plugin,
        agvuav::window::driver::plugin,
        agvuav::window::recorder::plugin,
    ));
    app.update();
    (app, out)
}

#[test]
fn recording_a_free_flight_keeps_the_uavs_keys_and_its_flight() {
    use agvuav::demo::Demo;

    let (mut app, out) = recording_app("tests/fixtures/small-free.ron", "free-rec");
    // Lift off (Space), then fly along +X (L).
    press(&mut app, KeyCode::Space, ButtonState::Pressed);
    for _ in 0..20 {
        app.update();
    }
    press(&mut app, KeyCode::Space, ButtonState::Released);
    press(&mut app, KeyCode::KeyL, ButtonState::Pressed);
    for _ in 0..40 {
        app.update();
    }
    press(&mut app, KeyCode::KeyL, ButtonState::Released);
    app.update();
    drop(app);
    let demo = Demo::load(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    assert_eq!(demo.header.action_names.len(), 5);
    let carried = demo
        .header
        .layout
        .names()
        .iter()
        .position(|n| n == "uav/carried");
    let carried = carried.expect("a free scene's layout has uav/carried");
    let flying = demo
        .steps
        .iter()
        .filter(|s| s.action[3] == 1.0 && s.obs[carried] == 0.0)
        .count();
    assert!(flying >= 20, "{flying} recorded steps flew the UAV with L");
}

#[test]
fn unplugging_a_pad_mid_recording_pauses_and_keeps_every_recorded_step() {
    use agvuav::demo::Demo;
    use agvuav::window::recorder::Recorder;
    use agvuav::window::session::Session;

    let (mut app, out) = recording_app("scenes/small.ron", "unplug");
    let pad = connect_pad(&mut app);
    axis(&mut app, pad, GamepadAxis::LeftStickX, 0.8);
    for _ in 0..60 {
        app.update();
    }
    let recorded = app.world().resource::<Recorder>().recorded();
    assert!(recorded >= 50, "recording runs: {recorded} steps");
    assert!(app.world().resource::<agvuav::sim::episode::Episodes>()[0].step > 0);

    plug(&mut app, pad, GamepadConnection::Disconnected);
    let at_unplug = app.world().resource::<Recorder>().recorded();
    for _ in 0..30 {
        app.update();
    }
    let session = app.world().resource::<Session>();
    assert!(session.paused, "unplugging pauses the recording");
    assert!(
        session
            .notice
            .as_deref()
            .unwrap_or("")
            .contains("unplugged")
    );
    let kept = app.world().resource::<Recorder>().recorded();
    assert!(
        kept <= at_unplug + 1,
        "nothing is recorded while paused ({at_unplug} → {kept})"
    );
    // Every recorded step is on disk already, complete, in the partial file; the demo's
    // name appears when the recording ends.
    assert!(!out.exists());
    let demo = Demo::load(&agvuav::guard::partial_path(&out)).unwrap();
    assert_eq!(demo.steps.len() as u64, kept);
    assert!(!demo.truncated);
    assert!(
        demo.steps[5..45]
            .iter()
            .all(|s| (s.action[0] - 0.8).abs() < 1e-3),
        "the stick was recorded"
    );

    // P resumes with the keyboard.
    press(&mut app, KeyCode::KeyP, ButtonState::Pressed);
    app.update();
    press(&mut app, KeyCode::KeyP, ButtonState::Released);
    for _ in 0..20 {
        app.update();
    }
    assert!(!app.world().resource::<Session>().paused);
    assert!(app.world().resource::<Recorder>().recorded() > kept + 10);
    drop(app);
    assert!(Demo::load(&out).unwrap().steps.len() as u64 > kept + 10);
    let _ = std::fs::remove_file(&out);
}

#[test]
fn watch_screenshot_renders_with_a_checkpoint_loaded_and_the_policy_driving() {
    let run = std::env::temp_dir().join(format!("agvuav-watch-{}", std::process::id()));
    let trained = Command::new(env!("CARGO_BIN_EXE_agvuav"))
        .args(["train", "--algo", "bc", "--scene", "scenes/small.ron"])
        .args([
            "--config",
            "configs/ci/bc.ron",
            "--steps",
            "1024",
            "--no-render",
            "--json",
        ])
        .arg("--out")
        .arg(&run)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        trained.status.success(),
        "{}",
        String::from_utf8_lossy(&trained.stderr)
    );
    // The mean action, then sampled actions (`--stochastic`): the policy drives with each.
    for (png, flags) in [
        ("watch.png", &[][..]),
        ("watch-sampled.png", &["--stochastic"][..]),
    ] {
        let out = run.join(png);
        let mut args = vec!["watch", "--checkpoint", run.to_str().unwrap()];
        args.extend_from_slice(flags);
        args.extend([
            "--camera",
            "top-down",
            "--screenshot",
            out.to_str().unwrap(),
        ]);
        let stdout = under_xvfb(&args);
        assert_shows_coalition_and_targets(&out, "scenes/small.ron");
        assert!(stdout.contains("watched bc"), "{stdout}");
        let steps: u64 = stdout
            .split("the policy drove ")
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(0);
        assert!(steps > 0, "the policy never drove ({flags:?}): {stdout}");
    }
}

#[test]
fn training_with_the_window_open_shows_env_0_and_writes_a_checkpoint() {
    let run = std::env::temp_dir().join(format!("agvuav-train-window-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run);
    let out = std::env::temp_dir().join(format!("agvuav-train-window-{}.png", std::process::id()));
    let stdout = under_xvfb(&[
        "train",
        "--algo",
        "ppo",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/ppo.ron",
        "--steps",
        "100000",
        "--out",
        run.to_str().unwrap(),
        "--camera",
        "top-down",
        "--no-hud",
        "--screenshot",
        out.to_str().unwrap(),
    ]);
    // Env 0 is wherever training took it: a lifted UAV near a wall can be out of the
    // top-down frame (perspective pushes it outwards), so only the AGV and targets are
    // required. Without `--no-hud` the panel covers the room's north-west strip, where an
    // AGV against the west wall hides (CI saw that once).
    assert_shows(&out, "scenes/small.ron", false);
    // The screenshot closed the window, which stopped the run early, with a checkpoint.
    assert!(stdout.contains("(interrupted)"), "{stdout}");
    assert!(run.join("checkpoint").join("meta.ron").exists());
}

#[test]
fn a_recorder_killed_at_random_moments_leaves_a_file_that_loads_to_its_last_flushed_step() {
    use agvuav::demo::Demo;
    use std::os::unix::process::CommandExt;
    use std::time::{Duration, Instant};

    let mut rng = agvuav::rng::Rng::new(31);
    for round in 0..3 {
        let out = std::env::temp_dir().join(format!(
            "agvuav-killed-record-{}-{round}.ron",
            std::process::id()
        ));
        let _ = std::fs::remove_file(&out);
        // The recording is written under its partial name until it ends.
        let partial = agvuav::guard::partial_path(&out);
        let _ = std::fs::remove_file(&partial);
        // Its own process group, so one SIGKILL takes xvfb-run, Xvfb and agvuav at once.
        let mut child = Command::new("xvfb-run")
            .args([
                "-a",
                "-s",
                "-screen 0 1280x720x24",
                env!("CARGO_BIN_EXE_agvuav"),
            ])
            .args([
                "record",
                "--scene",
                "scenes/small.ron",
                "--steps",
                "1000000",
                "--out",
            ])
            .arg(&out)
            .env(
                "VK_ICD_FILENAMES",
                "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json",
            )
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .process_group(0)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Wait until the first flush is on disk, then kill at a seeded moment 0–2 s later,
        // wherever the recorder is (between flushes, inside one, mid-line).
        let started = Instant::now();
        while Demo::load(&partial).map_or(true, |d| d.steps.is_empty()) {
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "the recorder wrote no step in 2 minutes"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let before = Demo::load(&partial).unwrap().steps.len();
        std::thread::sleep(Duration::from_millis((rng.unit_f32() * 2000.0) as u64));
        Command::new("kill")
            .args(["-s", "KILL", "--", &format!("-{}", child.id())])
            .status()
            .unwrap();
        child.wait().unwrap();

        assert!(
            !out.exists(),
            "round {round}: a cut recording never takes the final name"
        );
        let demo = Demo::load(&partial).unwrap_or_else(|e| panic!("round {round}: {e}"));
        let n = demo.steps.len();
        assert!(
            n >= before,
            "round {round}: {n} steps after the kill, {before} before"
        );
        // The steps that loaded are whole and in order: one episode, counted from 0.
        for (i, s) in demo.steps.iter().enumerate() {
            assert_eq!(
                s.step as usize, i,
                "round {round}: step {i} is out of order"
            );
            assert_eq!(s.obs.len(), demo.header.layout.len());
        }
        let _ = std::fs::remove_file(&partial);
    }
}
