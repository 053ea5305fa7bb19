//! The simulation core on problems with known answers: rewards, contacts, the UAV rule,
//! spawns, determinism, the observation layout, scene validation and the CLI contract.

use agvuav::rng::Rng;
use agvuav::rollout::{Policy, rollout};
use agvuav::scene::geometry::{box_distance_sq, rack_box};
use agvuav::scene::{Placement, Scene, UavMode};
use agvuav::sim::env::Env;
use agvuav::sim::obs::{OBS_LAYOUT_VERSION, OBS_LAYOUT_VERSION_FREE, ObsLayout};
use agvuav::sim::vec_env::VecEnv;
use agvuav::sim::{Action, NO_ACTION, tethered};
use bevy::math::{Vec2, Vec3};
use std::path::Path;
use std::sync::Arc;

fn scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name);
    Scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The small room with the AGV and the targets at fixed places.
fn fixed_small(agv: (f32, f32), targets: &[(f32, f32)]) -> Scene {
    let mut s = scene("small.ron");
    place(&mut s, agv, targets);
    agvuav::scene::validate(&s, "").unwrap_or_else(|(_, e)| panic!("{e}"));
    s
}

/// Fixes the AGV's start and the targets' places in `s`.
fn place(s: &mut Scene, agv: (f32, f32), targets: &[(f32, f32)]) {
    s.spawn.agv = Placement::Fixed(agv.0, agv.1);
    for (t, xz) in s.targets.iter_mut().zip(targets) {
        t.placement = Placement::Fixed(xz.0, xz.1);
    }
}

/// Drives the AGV towards `goal` (X, Z) with a PD law and the UAV towards `lift` metres.
fn steer(env: &Env, goal: (f32, f32), lift: f32) -> Action {
    let s = env.state();
    let ax = 2.0 * (goal.0 - s.agv_position.x) - 2.0 * s.agv_velocity.x;
    let az = 2.0 * (goal.1 - s.agv_position.z) - 2.0 * s.agv_velocity.z;
    let ay = 2.0 * (lift - s.uav_lift_m) - 2.0 * s.uav_vertical_speed_mps;
    tethered([
        ax.clamp(-1.0, 1.0),
        az.clamp(-1.0, 1.0),
        ay.clamp(-1.0, 1.0),
    ])
}

#[test]
fn driving_into_a_wall_costs_30_once_per_contact() {
    // Small room: walls at x = ±8. The AGV starts 2 m from the +X wall, targets far away.
    let mut env = Env::new(fixed_small((5.4, -6.0), &[(-6.0, -6.0), (-6.0, 6.0)]));
    env.reset(0);
    let mut collision_steps = Vec::new();
    let run = |env: &mut Env, collision_steps: &mut Vec<u32>, action: Action, steps: usize| {
        for _ in 0..steps {
            let t = env.step(action);
            assert_eq!(
                t.reward,
                t.info.agv_step + t.info.collision,
                "only step and collision terms"
            );
            if t.info.new_collisions > 0 {
                assert_eq!(t.info.collision, -30.0);
                collision_steps.push(t.episode.step);
            }
        }
    };
    // Push into the wall for 4 s: one contact, however long it lasts.
    run(
        &mut env,
        &mut collision_steps,
        tethered([1.0, 0.0, 0.0]),
        200,
    );
    assert_eq!(
        collision_steps.len(),
        1,
        "pressing on a wall is one collision"
    );
    let x = env.state().agv_position.x;
    assert!(
        x > 7.3 && x <= 7.4 + 0.01,
        "the AGV rests against the wall, x = {x}"
    );
    // Sliding along it keeps the same contact.
    run(
        &mut env,
        &mut collision_steps,
        tethered([1.0, 0.5, 0.0]),
        100,
    );
    assert_eq!(
        collision_steps.len(),
        1,
        "sliding along the wall is the same contact"
    );
    // Back off, then hit it again: a second contact.
    run(
        &mut env,
        &mut collision_steps,
        tethered([-1.0, 0.0, 0.0]),
        60,
    );
    run(
        &mut env,
        &mut collision_steps,
        tethered([1.0, 0.0, 0.0]),
        150,
    );
    assert_eq!(collision_steps.len(), 2);
    assert_eq!(env.episode().collisions, 2);
    let expected = -30.0 * 2.0 - 0.01 * 510.0;
    assert!(
        (env.episode().episode_return - expected).abs() < 1e-3,
        "return {}",
        env.episode().episode_return
    );
}

#[test]
fn collecting_targets_pays_120_and_the_last_120_more_and_terminates() {
    // Green (low) 3 m ahead of the AGV, red (high, 3 m up) 6 m ahead.
    let mut env = Env::new(fixed_small((0.0, -5.0), &[(3.0, -5.0), (6.0, -5.0)]));
    env.reset(0);
    let mut rewards = Vec::new();
    for _ in 0..2000 {
        let s = env.state();
        let green_done = env.episode().targets_collected >= 1;
        let action = if !green_done {
            steer(&env, (3.0, -5.0), 0.0)
        } else if (s.agv_position.x - 6.0).abs() > 0.1 || s.agv_velocity.length() > 0.1 {
            steer(&env, (6.0, -5.0), 0.0)
        } else {
            steer(&env, (6.0, -5.0), 3.0)
        };
        let t = env.step(action);
        if t.info.new_targets > 0 {
            rewards.push((t.info.target, t.info.all_targets, t.terminated));
        }
        if t.terminated || t.truncated {
            break;
        }
    }
    assert_eq!(rewards, vec![(120.0, 0.0, false), (120.0, 120.0, true)]);
    let e = env.episode();
    assert!(e.terminated && !e.truncated);
    assert_eq!(e.targets_collected, 2);
    assert_eq!(e.collisions, 0);
}

#[test]
fn an_airborne_uav_step_costs_0_06_more_than_a_docked_one() {
    let mut env = Env::new(fixed_small((0.0, -5.0), &[(-6.0, 6.0), (6.0, 6.0)]));
    env.reset(0);
    let docked = env.step(tethered([0.0, 0.0, 0.0]));
    assert!(!docked.info.airborne);
    let mut airborne = docked.clone();
    for _ in 0..50 {
        airborne = env.step(tethered([0.0, 0.0, 1.0]));
    }
    assert!(airborne.info.airborne);
    assert!((docked.reward - -0.01).abs() < 1e-7);
    assert!(
        (airborne.reward - docked.reward - -0.06).abs() < 1e-6,
        "{} vs {}",
        airborne.reward,
        docked.reward
    );
    // Back down: docked again, and the extra cost stops.
    let mut last = airborne;
    for _ in 0..300 {
        last = env.step(tethered([0.0, 0.0, -1.0]));
    }
    assert_eq!(env.state().uav_lift_m, 0.0);
    assert!(!last.info.airborne && (last.reward - -0.01).abs() < 1e-7);
}

#[test]
fn the_uav_stays_exactly_above_the_agv_under_random_actions() {
    let s = scene("small.ron");
    let docked_y = s.uav_docked_center_m();
    let mut env = Env::new(s);
    for seed in 0..4 {
        env.reset(seed);
        let mut rng = Rng::new(seed);
        for _ in 0..1500 {
            let a = [
                rng.range_f32(-1.0, 1.0),
                rng.range_f32(-1.0, 1.0),
                rng.range_f32(-1.0, 1.0),
            ];
            env.step(tethered(a));
            let st = env.state();
            assert_eq!(st.uav_position.x, st.agv_position.x);
            assert_eq!(st.uav_position.z, st.agv_position.z);
            assert!(st.uav_position.y >= docked_y - 1e-5);
        }
    }
}

/// How deep an axis-aligned box sinks into another (0 when apart).
fn penetration(
    center: [f32; 3],
    half: [f32; 3],
    other_center: [f32; 3],
    other_half: [f32; 3],
) -> f32 {
    (0..3)
        .map(|i| half[i] + other_half[i] - (center[i] - other_center[i]).abs())
        .fold(f32::INFINITY, f32::min)
        .max(0.0)
}

#[test]
fn full_throttle_random_driving_never_ends_inside_a_rack_or_outside_the_walls() {
    let s = scene("warehouse.ron");
    let (hx, hz) = (s.room.size_x_m / 2.0, s.room.size_z_m / 2.0);
    let agv_half = s.agv.half_extents_m;
    let uav_half = s.uav.half_extents_m;
    let racks: Vec<_> = s.racks.iter().map(rack_box).collect();
    let tolerance = 0.005;
    let mut env = Env::new(s.clone());
    let mut worst = 0.0f32;
    let mut collisions = 0;
    for seed in 0..12 {
        env.reset(seed);
        let mut rng = Rng::new(100 + seed);
        // Full-scale accelerations, held for a random number of steps: enough to cross
        // aisles and hit racks and walls at full speed.
        let mut action = NO_ACTION;
        for step in 0..1000 {
            if step % 40 == 0 {
                action = std::array::from_fn(|_| if rng.unit_f32() < 0.5 { -1.0 } else { 1.0 });
            }
            env.step(action);
            let st = env.state();
            for (c, h) in [
                (st.agv_position.to_array(), agv_half),
                (st.uav_position.to_array(), uav_half),
            ] {
                for (rc, rh) in &racks {
                    worst = worst.max(penetration(c, h, *rc, *rh));
                }
                assert!(
                    c[0].abs() <= hx - h[0] + tolerance && c[2].abs() <= hz - h[2] + tolerance,
                    "outside the walls at {c:?}"
                );
            }
        }
        collisions += env.episode().collisions;
    }
    assert!(collisions > 0, "the drive should hit racks or walls");
    assert!(worst <= tolerance, "a body sank {worst} m into a rack");
}

#[test]
fn spawns_are_seeded_and_clear_of_racks() {
    let s = scene("warehouse.ron");
    let mut env = Env::new(s.clone());
    let a = (env.reset(5), env.state());
    let b = (env.reset(5), env.state());
    let c = (env.reset(6), env.state());
    assert_eq!(a, b, "same seed, same start");
    assert_ne!(
        a.1.agv_position, c.1.agv_position,
        "another seed, another start"
    );
    for seed in 0..200 {
        let layout = agvuav::scene::spawn::sample_layout(&s, &mut Rng::new(seed)).unwrap();
        let agv_half = s.agv.half_extents_m;
        let agv_center = [layout.agvs_xz[0][0], agv_half[1], layout.agvs_xz[0][1]];
        for (rc, rh) in s.racks.iter().map(rack_box) {
            assert_eq!(
                penetration(agv_center, agv_half, rc, rh),
                0.0,
                "seed {seed}: AGV in a rack"
            );
            for (t, xz) in s.targets.iter().zip(&layout.targets_xz) {
                let p = [xz[0], t.height_m, xz[1]];
                assert!(
                    box_distance_sq(p, rc, rh) >= t.radius_m.powi(2),
                    "seed {seed}: target in a rack"
                );
                let below = [xz[0], agv_half[1], xz[1]];
                assert_eq!(
                    penetration(below, agv_half, rc, rh),
                    0.0,
                    "seed {seed}: no room below target"
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_trajectory_hash() {
    let s = Arc::new(scene("small.ron"));
    let a = rollout(s.clone(), Policy::Random, 2500, 3);
    let b = rollout(s.clone(), Policy::Random, 2500, 3);
    let c = rollout(s, Policy::Random, 2500, 4);
    assert_eq!(a, b);
    assert_ne!(a.trajectory_hash, c.trajectory_hash);
    assert_eq!(a.episodes, 3, "1,000-step episodes back to back");
}

#[test]
fn the_vectorized_env_steps_each_instance_as_a_lone_env_would() {
    let s = Arc::new(scene("small.ron"));
    let n = 3;
    let mut vec_env = VecEnv::new(s.clone(), n, 9);
    vec_env.reset();
    let mut lone: Vec<Env> = (0..n).map(|_| Env::new(s.clone())).collect();
    let seeds: Vec<u64> = (0..n)
        .map(|i| agvuav::rng::derive_seed(agvuav::rng::derive_seed(9, i as u64), 0))
        .collect();
    for (env, seed) in lone.iter_mut().zip(&seeds) {
        env.reset(*seed);
    }
    let mut rng = Rng::new(1);
    for _ in 0..300 {
        let actions: Vec<Action> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range_f32(-1.0, 1.0)))
            .collect();
        let transitions = vec_env.step(&actions).to_vec();
        for i in 0..n {
            let t = lone[i].step(actions[i]);
            assert_eq!(transitions[i].reward, t.reward);
            assert_eq!(
                &vec_env.observations()[i * vec_env.obs_len()..(i + 1) * vec_env.obs_len()],
                &t.obs[..]
            );
        }
    }
}

/// `step_repeated` skips the sensors inside a decision period: the observations it gives
/// (at the period's end, and where an episode ends inside one) and the rewards must be those
/// of a lone env sensing every step. Short episodes make some end mid-period.
#[test]
fn held_actions_skip_the_sensors_yet_observe_what_a_lone_env_does() {
    let mut short = scene("small.ron");
    short.episode.max_steps = 23;
    let s = Arc::new(short);
    let (n, period) = (2, 5);
    let mut vec_env = VecEnv::new(s.clone(), n, 4);
    vec_env.reset();
    let mut lone: Vec<Env> = (0..n).map(|_| Env::new(s.clone())).collect();
    let mut episodes = vec![0u64; n];
    let seed =
        |i: usize, e: u64| agvuav::rng::derive_seed(agvuav::rng::derive_seed(4, i as u64), e);
    for (i, env) in lone.iter_mut().enumerate() {
        env.reset(seed(i, 0));
    }
    let mut rng = Rng::new(2);
    let mut ended_inside = 0;
    for _ in 0..40 {
        let actions: Vec<Action> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range_f32(-1.0, 1.0)))
            .collect();
        let out = vec_env.step_repeated(&actions, period).to_vec();
        for i in 0..n {
            let (mut reward, mut last) = (0.0, None);
            for _ in 0..out[i].1 {
                let t = lone[i].step(actions[i]);
                reward += t.reward;
                last = Some(t);
            }
            let last = last.unwrap();
            assert!((out[i].0.reward - reward).abs() < 1e-5);
            if last.terminated || last.truncated {
                ended_inside += u32::from(out[i].1 < period);
                assert_eq!(vec_env.final_observation(i), Some(&last.obs[..]));
                episodes[i] += 1;
                lone[i].reset(seed(i, episodes[i]));
            }
            let row = &vec_env.observations()[i * vec_env.obs_len()..(i + 1) * vec_env.obs_len()];
            assert_eq!(row, lone[i].observation());
        }
    }
    assert!(ended_inside > 0, "no episode ended inside a period");
}

#[test]
fn the_observation_matches_its_documented_layout() {
    for name in ["small.ron", "warehouse.ron"] {
        let s = scene(name);
        let layout = ObsLayout::for_scene(&s);
        assert_eq!(layout.version, OBS_LAYOUT_VERSION);
        let rays = s.sensors.agv_rays as usize
            + s.sensors.uav_azimuths as usize * s.sensors.uav_elevations_deg.len();
        assert_eq!(layout.len(), rays * 5 + 7 + 4 * s.targets.len() + 1);
        let mut names: Vec<_> = layout.entries.iter().map(|e| e.name.clone()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), layout.len(), "entry names are unique");

        let mut env = Env::new(s);
        let mut rng = Rng::new(2);
        let mut seen_hit = [false; 3];
        for episode in 0..2 {
            let mut obs = env.reset(episode);
            for _ in 0..800 {
                assert_eq!(obs.len(), layout.len());
                for (v, e) in obs.iter().zip(&layout.entries) {
                    assert!(
                        v.is_finite() && *v >= e.low && *v <= e.high,
                        "{} = {v} outside [{}, {}]",
                        e.name,
                        e.low,
                        e.high
                    );
                }
                for (v, e) in obs.iter().zip(&layout.entries) {
                    for (k, tag) in ["/rack", "/wall", "/target"].iter().enumerate() {
                        seen_hit[k] |= e.name.ends_with(tag) && *v == 1.0;
                    }
                }
                obs = env
                    .step(std::array::from_fn(|_| rng.range_f32(-1.0, 1.0)))
                    .obs;
            }
        }
        if name == "small.ron" {
            assert_eq!(
                seen_hit, [true; 3],
                "{name}: the rays see racks, walls and targets"
            );
        }
    }
}

#[test]
fn a_layout_from_another_scene_is_refused_with_a_reason() {
    let small = ObsLayout::for_scene(&scene("small.ron"));
    let big = ObsLayout::for_scene(&scene("warehouse.ron"));
    assert!(small.check_same(&small.clone()).is_ok());
    let err = big.check_same(&small).unwrap_err();
    assert!(
        err.contains("observation layout mismatch") && err.contains("\"small\""),
        "{err}"
    );
    let mut old = big.clone();
    old.version = 0;
    assert!(
        big.check_same(&old)
            .unwrap_err()
            .contains("layout version 0")
    );
}

fn scene_error(edit: impl Fn(String) -> String) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/small.ron");
    let text = edit(std::fs::read_to_string(&path).unwrap());
    Scene::from_ron_str(&text, Path::new("edited.ron"))
        .unwrap_err()
        .to_string()
}

fn line_of(needle: &str) -> usize {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/small.ron"))
            .unwrap();
    text.lines()
        .position(|l| l.contains(needle) && !l.trim_start().starts_with("//"))
        .unwrap()
        + 1
}

#[test]
fn malformed_or_inconsistent_scenes_are_refused_with_file_line_and_reason() {
    let unknown =
        scene_error(|t| t.replace("height_m: 6.0,", "height_m: 6.0,\n        colour: 3,"));
    assert!(
        unknown.starts_with(&format!("edited.ron:{}:", line_of("height_m: 6.0") + 1)),
        "{unknown}"
    );
    assert!(unknown.contains("colour"), "{unknown}");

    let negative = scene_error(|t| t.replace("size_x_m: 16.0", "size_x_m: -16.0"));
    assert!(
        negative.starts_with(&format!("edited.ron:{}:", line_of("size_x_m"))),
        "{negative}"
    );
    assert!(
        negative.contains("size_x_m must be a positive number"),
        "{negative}"
    );

    let in_rack = scene_error(|t| {
        t.replace(
            "height_m: 0.5, radius_m: 0.4, placement: Random",
            "height_m: 0.5, radius_m: 0.4, placement: Fixed(-3.0, 0.0)",
        )
    });
    assert!(
        in_rack.starts_with(&format!("edited.ron:{}:", line_of("name: \"green\""))),
        "{in_rack}"
    );
    assert!(in_rack.contains("inside rack \"A\""), "{in_rack}");

    let too_high = scene_error(|t| {
        t.replace(
            "height_m: 3.0, radius_m: 0.4",
            "height_m: 5.9, radius_m: 0.05",
        )
    });
    assert!(too_high.contains("out of reach"), "{too_high}");
    assert!(
        too_high.starts_with(&format!("edited.ron:{}:", line_of("name: \"red\""))),
        "{too_high}"
    );

    let none = scene_error(|t| {
        let start = t.find("    targets: [").unwrap();
        let end = start + t[start..].find("    ],").unwrap() + "    ],".len();
        format!("{}    targets: [],{}", &t[..start], &t[end..])
    });
    assert!(none.contains("no targets"), "{none}");

    let syntax = scene_error(|t| t.replace("max_steps: 1000,", "max_steps: 1000,,"));
    assert!(syntax.starts_with("edited.ron:"), "{syntax}");

    let missing = Scene::load(Path::new("no/such/scene.ron"))
        .unwrap_err()
        .to_string();
    assert!(
        missing.starts_with("no/such/scene.ron: cannot read"),
        "{missing}"
    );
}

#[test]
fn cli_rollout_and_bench_print_the_documented_json() {
    let bin = env!("CARGO_BIN_EXE_agvuav");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(bin).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let r = run(&[
        "rollout",
        "--scene",
        "scenes/small.ron",
        "--policy",
        "zero",
        "--steps",
        "1500",
        "--seed",
        "2",
        "--json",
    ]);
    for key in [
        "steps",
        "episodes",
        "return",
        "collisions",
        "targets_collected",
        "trajectory_hash",
    ] {
        assert!(r.get(key).is_some(), "rollout --json lacks {key}: {r}");
    }
    assert_eq!(r["steps"], 1500);
    assert_eq!(r["episodes"], 2);
    // Standing still for 1,500 steps: only the AGV's step penalty.
    assert!((r["return"].as_f64().unwrap() + 15.0).abs() < 1e-3, "{r}");
    let b = run(&[
        "bench",
        "env",
        "--scene",
        "scenes/small.ron",
        "--envs",
        "2",
        "--seconds",
        "0.2",
        "--json",
    ]);
    for key in [
        "single_env_steps_per_s",
        "vectorized_steps_per_s",
        "one_thread_same_envs_steps_per_s",
        "parallel_scaling",
        "independent_threads_steps_per_s",
        "envs",
    ] {
        assert!(b.get(key).is_some(), "bench env --json lacks {key}: {b}");
    }
    assert!(b["vectorized_steps_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(
        b["period"], 5,
        "the trainer's decision period by default: {b}"
    );

    let bad = std::process::Command::new(bin)
        .args(["rollout", "--scene", "no/such.ron"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no/such.ron"));
}

// ---- demonstration files and the scripted expert ----

use agvuav::demo::{Demo, DemoHeader, DemoStep, DemoWriter};
use agvuav::planner::{ExpertRun, FlightObjective, Planner, run_expert};
use agvuav::sim::episode::StepInfo;

fn temp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("agvuav-{}-{name}", std::process::id()))
}

fn demo_step(episode: u64, step: u32, obs_len: usize, k: f32) -> DemoStep {
    DemoStep {
        episode,
        step,
        obs: (0..obs_len)
            .map(|i| ((i as f32 * 0.37 + k).sin()).clamp(-1.0, 1.0))
            .collect(),
        action: tethered([k.cos(), -0.5, 1.0]),
        reward: -0.01,
        terms: StepInfo {
            reward: -0.01,
            agv_step: -0.01,
            ..Default::default()
        },
        terminated: false,
        truncated: step == 2,
        label: None,
    }
}

#[test]
fn a_demo_round_trips_and_discarded_episodes_are_dropped() {
    let s = scene("small.ron");
    let n = ObsLayout::for_scene(&s).len();
    let path = temp("roundtrip.ron");
    let mut w = DemoWriter::create(&path, &DemoHeader::new(&s, 7, "test")).unwrap();
    let mut kept = Vec::new();
    for episode in 0..3u64 {
        w.begin_episode(episode, 100 + episode).unwrap();
        for step in 0..3 {
            let st = demo_step(episode, step, n, episode as f32 + step as f32);
            w.step(&st).unwrap();
            if episode != 1 {
                kept.push(st);
            }
        }
        if episode == 1 {
            w.discard_episode().unwrap();
        }
    }
    assert_eq!(w.kept_steps(), 6);
    drop(w);
    let demo = Demo::load(&path).unwrap();
    assert!(!demo.truncated);
    assert_eq!(demo.header.seed, 7);
    assert_eq!(demo.episodes, vec![(0, 100), (2, 102)]);
    assert_eq!(demo.steps.len(), kept.len());
    for (got, want) in demo.steps.iter().zip(&kept) {
        assert_eq!(
            (got.episode, got.step, got.action, got.truncated),
            (want.episode, want.step, want.action, want.truncated)
        );
        assert_eq!(got.terms, want.terms);
        for (a, b) in got.obs.iter().zip(&want.obs) {
            assert!((a - b).abs() <= 5e-5);
        }
    }
    let info = demo.info(&path);
    assert_eq!(
        (info.steps, info.episodes, info.finished_episodes),
        (6, 2, 2)
    );
    assert!((info.mean_return - -0.03).abs() < 1e-6);
    assert!(demo.check_layout(&ObsLayout::for_scene(&s)).is_ok());
    assert!(
        demo.check_layout(&ObsLayout::for_scene(&scene("warehouse.ron")))
            .is_err()
    );
}

#[test]
fn a_demo_cut_at_any_byte_loads_every_complete_step_and_says_it_was_cut() {
    let s = Arc::new(scene("small.ron"));
    let path = temp("cut-source.ron");
    let run = ExpertRun {
        steps: 120,
        episodes: None,
        decision_period: 1,
        noise: 0.0,
        max_episode_steps: None,
        flights: Default::default(),
        keyboard: false,
        decisions_only: false,
    };
    run_expert(s, run, 3, Some(&path), None).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let header_end = bytes
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .nth(1)
        .unwrap()
        .0
        + 1;
    let mut rng = Rng::new(11);
    for _ in 0..12 {
        let cut =
            header_end + 1 + (rng.unit_f32() * (bytes.len() - header_end - 2) as f32) as usize;
        let cut_path = temp("cut.ron");
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let demo = Demo::load(&cut_path).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let complete_steps = bytes[..cut]
            .split(|b| *b == b'\n')
            .filter(|l| l.starts_with(b"Step("))
            .count()
            - usize::from(
                bytes[cut - 1] != b'\n'
                    && bytes[..cut]
                        .rsplit(|b| *b == b'\n')
                        .next()
                        .unwrap()
                        .starts_with(b"Step("),
            );
        assert_eq!(demo.steps.len(), complete_steps, "cut at byte {cut}");
        assert_eq!(demo.truncated, bytes[cut - 1] != b'\n', "cut at byte {cut}");
    }
    let whole = Demo::load(&path).unwrap();
    assert_eq!(whole.steps.len(), 120);
    assert!(!whole.truncated);
}

/// `expert --keyboard --steps N`: the planner at the keys, every step recorded.
fn keyboard_run(steps: u64) -> ExpertRun {
    ExpertRun {
        steps,
        episodes: None,
        decision_period: 1,
        noise: 0.0,
        max_episode_steps: None,
        flights: Default::default(),
        keyboard: true,
        decisions_only: false,
    }
}

#[test]
fn a_keyboard_demo_holds_key_states_a_person_could_press_and_still_finishes_layouts() {
    let s = Arc::new(scene("small.ron"));
    let path = temp("keyboard.ron");
    let run = keyboard_run(3000);
    let stats = run_expert(s.clone(), run, 5, Some(&path), None).unwrap();
    // Bang-bang keys with a 0.2 s reaction still drive the planner's routes to the end.
    assert!(stats.completed_episodes >= 2, "{stats:?}");
    assert_eq!(
        stats.completed_episodes, stats.finished_episodes,
        "{stats:?}"
    );
    let demo = Demo::load(&path).unwrap();
    assert_eq!(demo.header.source, "keyboard-planner");
    assert_eq!(demo.header.decision_period, 1);
    assert_eq!(demo.steps.len(), 3000);
    let mut last = NO_ACTION;
    let mut since = [u32::MAX; 5];
    for step in &demo.steps {
        assert!(step.label.is_none(), "a person's recording has no labels");
        if step.step == 0 {
            (last, since) = (NO_ACTION, [u32::MAX; 5]);
        }
        for k in 0..5 {
            let a = step.action[k];
            assert!(a == -1.0 || a == 0.0 || a == 1.0, "{a} is not a key state");
            if a != last[k] {
                assert!(since[k] >= 10, "entry {k} changed after {} steps", since[k]);
                since[k] = 0;
            }
            since[k] = since[k].saturating_add(1);
        }
        last = step.action;
    }
    // The same run with another decision period is refused, not silently changed.
    let refused = run_expert(
        s,
        ExpertRun {
            decision_period: 5,
            ..run
        },
        5,
        None,
        None,
    );
    assert!(refused.is_err());
}

#[test]
fn a_demo_of_another_layout_version_is_refused_saying_so() {
    let s = scene("small.ron");
    let path = temp("version.ron");
    let mut header = DemoHeader::new(&s, 0, "test");
    header.layout.version = OBS_LAYOUT_VERSION_FREE + 1;
    DemoWriter::create(&path, &header).unwrap();
    let err = Demo::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("observation layout version") && err.contains(":2:"),
        "{err}"
    );
    std::fs::write(&path, "hello\n").unwrap();
    assert!(
        Demo::load(&path)
            .unwrap_err()
            .to_string()
            .contains("not an agvuav demo file")
    );
}

#[test]
fn the_expert_decides_at_its_period_and_labels_its_noisy_decisions() {
    let s = Arc::new(scene("small.ron"));
    let path = temp("dart.ron");
    let run = ExpertRun {
        steps: 0,
        episodes: Some(2),
        decision_period: 5,
        noise: 0.3,
        max_episode_steps: None,
        flights: Default::default(),
        keyboard: false,
        decisions_only: false,
    };
    let stats = run_expert(s.clone(), run, 4, Some(&path), None).unwrap();
    assert_eq!(stats.finished_episodes, 2);
    let demo = Demo::load(&path).unwrap();
    assert_eq!(demo.header.decision_period, 5);
    // Actions change only at steps 0, 5, 10, … of an episode, and every step carries the
    // planner's clean choice as its label, which differs from the executed action.
    for w in demo.steps.windows(2) {
        if w[1].episode == w[0].episode && w[1].step % 5 != 0 {
            assert_eq!(w[1].action, w[0].action, "step {}", w[1].step);
            assert_eq!(w[1].label, w[0].label);
        }
    }
    assert!(demo.steps.iter().all(|st| st.label.is_some()));
    assert!(demo.steps.iter().any(|st| st.label != Some(st.action)));
    // Learners take one pair per decision, with the label as the action.
    let expert = agvuav::train::load_expert(&path, &ObsLayout::for_scene(&s)).unwrap();
    let decisions: Vec<&DemoStep> = demo.steps.iter().filter(|st| st.step % 5 == 0).collect();
    assert_eq!(expert.actions.len(), 3 * decisions.len());
    assert_eq!(&expert.actions[..3], &decisions[0].label.unwrap()[..3]);
    // Decisions only: the same pairs for the learners from a fifth of the file, every
    // episode's last step kept.
    let compact = temp("compact.ron");
    let compact_run = ExpertRun {
        decisions_only: true,
        ..run
    };
    run_expert(s.clone(), compact_run, 4, Some(&compact), None).unwrap();
    let small = Demo::load(&compact).unwrap();
    assert!(small.header.decisions_only);
    let layout = ObsLayout::for_scene(&s);
    assert_eq!(
        agvuav::train::load_expert(&compact, &layout).unwrap(),
        expert
    );
    assert_eq!(
        small.steps.iter().filter(|st| st.terminated).count(),
        demo.steps.iter().filter(|st| st.terminated).count()
    );
    let sizes = [&path, &compact].map(|p| std::fs::metadata(p).unwrap().len());
    assert!(sizes[1] * 4 < sizes[0], "{sizes:?}");
    // Without noise the file has no labels and reads as before.
    let clean = temp("clean.ron");
    let run = ExpertRun { noise: 0.0, ..run };
    run_expert(s, run, 4, Some(&clean), None).unwrap();
    let text = std::fs::read_to_string(&clean).unwrap();
    assert!(!text.contains("label"));
    let demo = Demo::load(&clean).unwrap();
    assert!(
        demo.steps
            .iter()
            .all(|st| st.imitated_action() == st.action)
    );
}

/// Runs the planner (weighing flights by `flights`) on `scene_file` from seeds `0..seeds`;
/// every episode must finish without a collision. Returns the lengths and flights flown.
fn planner_finishes_without_a_collision(
    scene_file: &str,
    flights: FlightObjective,
    seeds: u64,
) -> (Vec<u32>, u64) {
    let (lengths, flights, _) = planner_runs_without_a_collision(scene(scene_file), flights, seeds);
    (lengths, flights)
}

/// [`planner_finishes_without_a_collision`] on a scene given whole; also whether the UAV
/// was ever off its AGV.
fn planner_runs_without_a_collision(
    s: Scene,
    flights: FlightObjective,
    seeds: u64,
) -> (Vec<u32>, u64, bool) {
    let s = Arc::new(s);
    let mut env = Env::new(s.clone());
    let mut expert = Planner::new(s.clone());
    expert.flight_objective = flights;
    let (mut lengths, mut flew) = (Vec::new(), false);
    for seed in 0..seeds {
        env.reset(seed);
        expert.begin_episode(&mut env);
        loop {
            let action = expert.act(&mut env);
            let t = env.step(action);
            assert_eq!(
                t.info.new_collisions, 0,
                "seed {seed}: the planner collided at step {}",
                t.episode.step
            );
            flew |= !env.state().uav_carried;
            if t.terminated || t.truncated {
                assert!(
                    t.terminated,
                    "seed {seed}: the planner did not finish in {} steps",
                    t.episode.step
                );
                lengths.push(t.episode.step);
                break;
            }
        }
    }
    (lengths, expert.flights, flew)
}

#[test]
fn the_planner_completes_every_paper_episode_without_a_collision() {
    let (lengths, _) =
        planner_finishes_without_a_collision("warehouse.ron", FlightObjective::Return, 20);
    let mean = lengths.iter().sum::<u32>() as f32 / lengths.len() as f32;
    assert!(
        mean < 4000.0,
        "the planner is slow: {mean} steps per episode"
    );
}

#[test]
fn the_shipped_planner_demos_load_and_match_their_scenes() {
    for (file, scene_name, steps) in [
        ("planner-warehouse.ron", "warehouse.ron", 10_000),
        ("planner-small.ron", "small.ron", 10_000),
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("demos")
            .join(file);
        let demo = Demo::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(demo.steps.len(), steps, "{file}");
        assert!(!demo.truncated);
        assert_eq!(demo.header.decision_period, 5, "{file}: the models' period");
        let s = scene(scene_name);
        demo.check_layout(&ObsLayout::for_scene(&s)).unwrap();
        assert_eq!(
            demo.header.scene_hash,
            s.content_hash(),
            "{file} was made on another version of {scene_name}"
        );
        let info = demo.info(&path);
        assert!(
            info.completed_episodes >= 1 && info.completed_episodes == info.finished_episodes,
            "{info:?}"
        );
        assert!(demo.steps.iter().all(|st| st.terms.new_collisions == 0));
    }
}

// ---- gymnasium ports against golden trajectories ----

fn fixture(name: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn check_against<E: agvuav::gym::GymEnv>(name: &str, make: impl Fn(&[f64]) -> E) {
    let data = fixture(name);
    let mut terminated_seen = false;
    for (e, ep) in data["episodes"].as_array().unwrap().iter().enumerate() {
        let state: Vec<f64> = ep["initial_state"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let mut env = make(&state);
        let f = |v: &serde_json::Value| v.as_f64().unwrap() as f32;
        for (t, action) in ep["actions"].as_array().unwrap().iter().enumerate() {
            let a: Vec<f32> = action.as_array().unwrap().iter().map(f).collect();
            let (obs, reward, terminated) = env.step(&a);
            let want: Vec<f32> = ep["obs"][t].as_array().unwrap().iter().map(f).collect();
            for (got, want) in obs.iter().zip(&want) {
                assert!(
                    (got - want).abs() <= 1e-5,
                    "{name} episode {e} step {t}: obs {obs:?} vs {want:?}"
                );
            }
            assert!(
                (reward - f(&ep["rewards"][t])).abs() <= 1e-5,
                "{name} episode {e} step {t}: reward"
            );
            assert_eq!(
                terminated,
                ep["terminated"][t].as_bool().unwrap(),
                "{name} episode {e} step {t}"
            );
            terminated_seen |= terminated;
        }
    }
    if name.contains("mountain") {
        assert!(terminated_seen, "the car fixture reaches the goal");
    }
}

#[test]
fn pendulum_matches_gymnasium_to_1e_5() {
    check_against("gym-pendulum.json", |s| {
        agvuav::gym::Pendulum::from_state(s[0], s[1])
    });
}

#[test]
fn mountain_car_continuous_matches_gymnasium_to_1e_5() {
    check_against("gym-mountain-car-continuous.json", |s| {
        agvuav::gym::MountainCarContinuous::from_state(s[0] as f32, s[1] as f32)
    });
}

#[test]
fn toy_rrd_is_a_file_the_real_rerun_cli_accepts_with_the_three_panels() {
    let bin = env!("CARGO_BIN_EXE_agvuav");
    let rrd = temp("toy.rrd");
    let out = std::process::Command::new(bin)
        .args(["toy", "--json", "--rrd", rrd.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "ppo_cma_final_mean_norm",
        "ppo_final_mean_norm",
        "pg_final_mean_norm",
    ] {
        assert!(summary[key].as_f64().is_some(), "toy --json lacks {key}");
    }
    assert!(summary["ppo_cma_final_mean_norm"].as_f64().unwrap() < 0.05);
    let rerun = |args: &[&str]| {
        std::process::Command::new("rerun").args(args).output().unwrap_or_else(|e| {
            panic!("the Rerun CLI is missing ({e}): run scripts/deps.sh (pip install rerun-sdk==0.36.3)")
        })
    };
    let verify = rerun(&["rrd", "verify", rrd.to_str().unwrap()]);
    assert!(
        verify.status.success(),
        "rerun rrd verify: {}{}",
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );
    let print = rerun(&["rrd", "print", "--verbose", rrd.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&print.stdout).to_string()
        + &String::from_utf8_lossy(&print.stderr);
    for panel in [
        "toy/ppo_cma/actions",
        "toy/ppo/actions",
        "toy/pg/actions",
        "toy/ppo_cma/mean_norm",
    ] {
        assert!(text.contains(panel), "the .rrd lacks {panel}");
    }
}

#[test]
fn an_episode_replayed_in_a_fresh_env_from_its_seed_and_actions_ends_in_the_same_state() {
    // Resuming training rebuilds each env's unfinished episode this way.
    let s = Arc::new(scene("small.ron"));
    let mut used = Env::new(s.clone());
    let mut rng = Rng::new(5);
    let random =
        |rng: &mut Rng| -> Action { tethered(std::array::from_fn(|_| rng.range_f32(-1.0, 1.0))) };
    used.reset(1);
    for _ in 0..1500 {
        let a = random(&mut rng);
        if used.step(a).truncated {
            used.reset(2);
        }
    }
    used.reset(3);
    let actions: Vec<Action> = (0..400).map(|_| random(&mut rng)).collect();
    let mut last = None;
    for a in &actions {
        last = Some(used.step(*a));
    }
    let mut fresh = Env::new(s);
    fresh.reset(3);
    let mut again = None;
    for a in &actions {
        again = Some(fresh.step(*a));
    }
    assert_eq!(last, again);
    assert_eq!(used.state(), fresh.state());
}

/// How deep the coalition's boxes sink into any rack, and whether they left the hall or the
/// ceiling, at the env's current state.
fn worst_penetration(env: &Env, s: &Scene) -> f32 {
    let st = env.state();
    let mut worst = 0.0f32;
    for (c, h) in [
        (st.agv_position.to_array(), s.agv.half_extents_m),
        (st.uav_position.to_array(), s.uav.half_extents_m),
    ] {
        for rack in &s.racks {
            let (rc, rh) = rack_box(rack);
            worst = worst.max(penetration(c, h, rc, rh));
        }
        let (hx, hz) = (s.room.size_x_m / 2.0, s.room.size_z_m / 2.0);
        worst = worst
            .max(c[0].abs() + h[0] - hx)
            .max(c[2].abs() + h[2] - hz)
            .max(c[1] + h[1] - s.room.height_m)
            .max(h[1] - c[1]);
    }
    worst
}

#[test]
fn full_throttle_into_rack_corners_and_walls_never_tunnels_and_charges_each_contact_once() {
    // Every corner of every rack of the paper scene, approached on the diagonal at full
    // throttle from 3 m out with the UAV rising at full power, then pushed into for 4 s.
    let base = scene("warehouse.ron");
    let mut runs = 0;
    let mut worst = 0.0f32;
    for (r, rack) in base.racks.iter().enumerate() {
        let (c, h) = rack_box(rack);
        for (sx, sz) in [(1.0f32, 1.0f32), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let out = 3.0 + base.agv.half_extents_m[0].max(base.agv.half_extents_m[2]);
            let start = (c[0] + sx * (h[0] + out), c[2] + sz * (h[2] + out));
            let mut s = base.clone();
            s.spawn.agv = Placement::Fixed(start.0, start.1);
            if agvuav::scene::validate(&s, "").is_err() {
                continue; // the start is in another rack or outside the hall
            }
            let mut env = Env::new(s.clone());
            env.reset(r as u64);
            let toward = [-sx, -sz];
            let mut began = Vec::new();
            for step in 0..250u32 {
                let t = env.step(tethered([toward[0], toward[1], 1.0]));
                assert!(
                    t.obs.iter().all(|v| v.is_finite()) && t.reward.is_finite(),
                    "rack {r} corner ({sx}, {sz}) step {step}: a non-finite observation or reward"
                );
                if t.info.new_collisions > 0 {
                    assert_eq!(
                        t.info.collision,
                        s.rewards.collision * t.info.new_collisions as f32
                    );
                    began.push(step);
                }
                worst = worst.max(worst_penetration(&env, &s));
            }
            // Pushing on for the last 3 s is one lasting contact (or none when the drive
            // slid past the corner into the open): nothing is charged again.
            assert!(
                began.iter().all(|&step| step < 100),
                "rack {r} corner ({sx}, {sz}): contacts charged at steps {began:?}"
            );
            assert!(began.len() <= 3, "rack {r} corner ({sx}, {sz}): {began:?}");
            runs += 1;
        }
    }
    println!("{runs} corners, deepest {worst} m");
    assert!(runs >= 8, "only {runs} corners could be approached");
    assert!(
        worst <= 0.005,
        "a body sank {worst} m into a rack, a wall, the floor or the ceiling"
    );
}

#[test]
fn non_finite_and_huge_actions_act_as_documented() {
    // Non-finite entries count as 0; finite ones are clipped to [-1, 1].
    let s = scene("warehouse.ron");
    let mut abused = Env::new(s.clone());
    let mut plain = Env::new(s);
    abused.reset(3);
    plain.reset(3);
    let pairs = [
        (
            [f32::NAN, f32::INFINITY, f32::NEG_INFINITY],
            [0.0, 0.0, 0.0],
        ),
        ([1e30, -1e30, f32::MAX], [1.0, -1.0, 1.0]),
        (
            [f32::MIN_POSITIVE, -2.0, f32::NAN],
            [f32::MIN_POSITIVE, -1.0, 0.0],
        ),
    ];
    for (bad, good) in pairs {
        for _ in 0..200 {
            let a = abused.step(tethered(bad));
            let b = plain.step(tethered(good));
            assert_eq!(a, b, "{bad:?} acts as {good:?}");
        }
        assert!(abused.observation().iter().all(|v| v.is_finite()));
    }
    assert_eq!(abused.state(), plain.state());
}

#[test]
fn a_demo_step_holding_nan_or_infinity_is_refused_naming_its_line() {
    let path = temp("nan-demo.ron");
    let s = scene("small.ron");
    let mut w = DemoWriter::create(&path, &DemoHeader::new(&s, 0, "test")).unwrap();
    let n = ObsLayout::for_scene(&s).len();
    w.begin_episode(0, 7).unwrap();
    for k in 0..3 {
        w.step(&demo_step(0, k, n, 0.5)).unwrap();
    }
    drop(w);
    let good = std::fs::read_to_string(&path).unwrap();
    assert_eq!(Demo::load(&path).unwrap().steps.len(), 3);
    for bad in ["NaN", "inf", "-inf"] {
        // The first step's line gets a non-finite reward.
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        let at = lines.iter().position(|l| l.contains("reward:")).unwrap() + 1;
        let l = &lines[at];
        let start = l.find("reward:").unwrap() + "reward:".len();
        let end = start + l[start..].find(',').unwrap();
        lines[at] = format!("{}{bad}{}", &l[..start], &l[end..]);
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let err = Demo::load(&path).unwrap_err().to_string();
        assert!(
            err.contains(&format!("nan-demo.ron:{}:", at + 1)) && err.contains("not finite"),
            "{bad}: {err}"
        );
    }
}

/// The small room without racks, with `n` coalitions: coalition 0 at `agv`, the targets
/// fixed, the other coalitions where the seed puts them.
fn open_floor(n: u32, agv: (f32, f32), targets: &[(f32, f32)]) -> Scene {
    let mut s = scene("small.ron");
    s.racks.clear();
    s.coalitions = n;
    place(&mut s, agv, targets);
    agvuav::scene::validate(&s, "").unwrap_or_else(|(_, e)| panic!("{e}"));
    s
}

/// [`steer`] for coalition `i`.
fn steer_coalition(env: &Env, i: usize, goal: (f32, f32), lift: f32) -> Action {
    let s = env.state_of(i);
    let pd = |to: f32, at: f32, v: f32| (2.0 * (to - at) - 2.0 * v).clamp(-1.0, 1.0);
    tethered([
        pd(goal.0, s.agv_position.x, s.agv_velocity.x),
        pd(goal.1, s.agv_position.z, s.agv_velocity.z),
        pd(lift, s.uav_lift_m, s.uav_vertical_speed_mps),
    ])
}

#[test]
fn a_one_coalition_scene_is_the_paper_scene_to_the_byte() {
    // No `coalitions` field in its text (so its content hash, and every demo and
    // checkpoint that records it, is unchanged), and the paper's three ray tags.
    let small = scene("small.ron");
    assert_eq!(small.coalitions, 1);
    assert!(!ron::to_string(&small).unwrap().contains("coalitions"));
    let names = ObsLayout::for_scene(&small).names();
    assert_eq!(
        &names[..5],
        [
            "agv/ray/00/rack",
            "agv/ray/00/wall",
            "agv/ray/00/target",
            "agv/ray/00/miss",
            "agv/ray/00/distance"
        ]
    );
    // Two coalitions: each ray has a fourth tag for the other coalition.
    let two = scene("warehouse-2x.ron");
    assert_eq!(two.coalitions, 2);
    let layout = ObsLayout::for_scene(&two);
    assert_eq!(layout.names()[3], "agv/ray/00/coalition");
    let rays = two.sensors.agv_rays
        + two.sensors.uav_azimuths * two.sensors.uav_elevations_deg.len() as u32;
    // A fourth tag per ray, and the other coalition's offset before the progress.
    assert_eq!(
        layout.len(),
        ObsLayout::for_scene(&scene("warehouse.ron")).len() + rays as usize + 2
    );
    assert_eq!(
        &layout.names()[layout.len() - 3..],
        ["coalition/+1/dx", "coalition/+1/dz", "episode/progress"]
    );
    let mut env = Env::new(Arc::new(two));
    env.reset(3);
    assert_eq!(env.coalitions(), 2);
    assert_eq!(env.observations().len(), 2 * layout.len());
    assert_ne!(
        env.observation_of(0),
        env.observation_of(1),
        "each sees from its own place"
    );
}

#[test]
fn coalitions_start_apart_see_each_other_and_pay_for_touching_like_a_rack() {
    let s = Arc::new(open_floor(2, (0.0, -5.0), &[(-6.0, 6.0), (6.0, 6.0)]));
    let layout = ObsLayout::for_scene(&s);
    let names = layout.names();
    let sees_other = |obs: &[f32]| {
        names
            .iter()
            .zip(obs)
            .any(|(n, v)| n.starts_with("agv/ray/") && n.ends_with("/coalition") && *v == 1.0)
    };
    let (half_x, half_z) = (s.agv.half_extents_m[0], s.agv.half_extents_m[2]);
    let mut checked = 0;
    for seed in 0..40 {
        let mut env = Env::new(s.clone());
        env.reset(seed);
        let (a, b) = (env.state_of(0).agv_position, env.state_of(1).agv_position);
        let apart = (a.x - b.x).abs() >= 2.0 * half_x + s.spawn.clearance_m
            || (a.z - b.z).abs() >= 2.0 * half_z + s.spawn.clearance_m;
        assert!(
            apart,
            "seed {seed}: the AGVs start overlapping at {a} and {b}"
        );
        if checked >= 3 {
            continue;
        }
        checked += 1;
        // Coalition 0 drives into coalition 1, which stands still: one contact, charged to
        // both at the same step, once while coalition 0 keeps pushing. On the way (an open
        // floor) each shows in the other's AGV rays once it is near enough not to fall
        // between two of the 16.
        let goal = (b.x, b.z);
        let mut first = None;
        let (mut seen_by_0, mut seen_by_1) = (false, false);
        for _ in 0..400 {
            seen_by_0 |= sees_other(env.observation_of(0));
            seen_by_1 |= sees_other(env.observation_of(1));
            let t = env
                .step_all_in_place(&[steer_coalition(&env, 0, goal, 0.0), NO_ACTION])
                .to_vec();
            if t[0].info.new_collisions > 0 {
                assert!(
                    seen_by_0 && seen_by_1,
                    "seed {seed}: seen {seen_by_0} {seen_by_1}"
                );
                first = Some((t[0].episode.step, t[0].info.collision, t[1].info.collision));
                break;
            }
            assert_eq!(t[1].info.new_collisions, 0, "seed {seed}: 1 touched first");
        }
        let (step, paid_0, paid_1) = first.unwrap_or_else(|| panic!("seed {seed}: no contact"));
        assert_eq!((paid_0, paid_1), (-30.0, -30.0), "seed {seed}, step {step}");
        for _ in 0..25 {
            let t = env
                .step_all_in_place(&[steer_coalition(&env, 0, goal, 0.0), NO_ACTION])
                .to_vec();
            assert_eq!(
                t[0].info.new_collisions, 0,
                "seed {seed}: pushing is one contact"
            );
        }
        // Pushed, coalition 1 moved: rapier resolves the two bodies against each other.
        assert!(env.state_of(1).agv_position.distance(b) > 0.05);
    }
    assert_eq!(checked, 3, "three seeds with the coalitions 3 m apart");
}

#[test]
fn a_target_counts_for_whoever_reaches_it_and_both_finish_together() {
    // Green (low) near coalition 0; red (high, 3 m up) for coalition 1.
    let s = Arc::new(open_floor(2, (-6.0, -6.0), &[(-3.0, -6.0), (5.0, 5.0)]));
    let mut env = Env::new(s);
    // A seed that puts coalition 1 on the right half, clear of red: their paths never cross.
    let seed = (0..100)
        .find(|&seed| {
            env.reset(seed);
            let p = env.state_of(1).agv_position;
            p.x > 1.0 && Vec2::new(p.x - 5.0, p.z - 5.0).length() > 3.0
        })
        .expect("a seed with coalition 1 on the right half");
    env.reset(seed);
    let mut pickups = Vec::new();
    for _ in 0..3000 {
        let s1 = env.state_of(1);
        let green_collected = env.episodes()[0].targets_collected == 1;
        let under_red = (s1.agv_position.x - 5.0).abs() < 0.1
            && (s1.agv_position.z - 5.0).abs() < 0.1
            && s1.agv_velocity.length() < 0.1
            && green_collected;
        let actions = [
            steer_coalition(&env, 0, (-3.0, -6.0), 0.0),
            steer_coalition(&env, 1, (5.0, 5.0), if under_red { 3.0 } else { 0.0 }),
        ];
        let t = env.step_all_in_place(&actions).to_vec();
        for (i, t) in t.iter().enumerate() {
            if t.info.new_targets > 0 || t.info.all_targets != 0.0 {
                pickups.push((i, t.info.target, t.info.all_targets, t.terminated));
            }
        }
        if t[0].terminated || t[0].truncated {
            assert_eq!(
                t[0].terminated, t[1].terminated,
                "the episode ends for both"
            );
            break;
        }
    }
    // Coalition 0 collects green alone; coalition 1 collects red, the last, and both get
    // the final bonus in that step.
    assert_eq!(
        pickups,
        vec![
            (0, 120.0, 0.0, false),
            (0, 0.0, 120.0, true),
            (1, 120.0, 120.0, true)
        ]
    );
    let e = env.episodes();
    assert_eq!((e[0].targets_collected, e[1].targets_collected), (1, 1));
    assert_eq!(e[0].step, e[1].step);
}

#[test]
fn several_coalitions_step_deterministically_and_a_vectorized_env_restores_exactly() {
    let s = Arc::new(scene("warehouse-2x.ron"));
    let mut small = agvuav::scene::Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/small-2x.ron"),
    )
    .unwrap();
    small.episode.max_steps = 120;
    let small = Arc::new(small);
    // The same seed and actions, the same run: two worlds side by side.
    let mut pair = [Env::new(s.clone()), Env::new(s)];
    for env in &mut pair {
        env.reset(7);
    }
    let mut rng = Rng::new(2);
    for _ in 0..200 {
        let actions: Vec<Action> = (0..2)
            .map(|_| std::array::from_fn(|_| rng.range_f32(-1.0, 1.0)))
            .collect();
        let [a, b] = &mut pair;
        assert_eq!(a.step_all_in_place(&actions), b.step_all_in_place(&actions));
        assert_eq!(a.observations(), b.observations());
    }
    // Agents are instance × coalition; a snapshot taken mid-episode (after some episodes
    // ended, at period 3) rebuilds the same states in fresh worlds.
    let mut vec_env = VecEnv::new(small.clone(), 2, 4);
    vec_env.reset();
    assert_eq!((vec_env.len(), vec_env.agents()), (2, 4));
    let actions = |rng: &mut Rng| -> Vec<Action> {
        (0..4)
            .map(|_| std::array::from_fn(|_| rng.range_f32(-1.0, 1.0)))
            .collect()
    };
    let mut ended = 0;
    for _ in 0..50 {
        let a = actions(&mut rng);
        ended += vec_env
            .step_repeated(&a, 3)
            .iter()
            .filter(|(t, _)| t.terminated || t.truncated)
            .count();
    }
    assert!(ended >= 4, "episodes ended on the way ({ended})");
    let snapshot = vec_env.snapshot();
    let mut restored = VecEnv::restore(small, 4, &snapshot).unwrap();
    assert_eq!(restored.observations(), vec_env.observations());
    for _ in 0..20 {
        let a = actions(&mut rng);
        let (x, y) = (
            vec_env.step_repeated(&a, 3).to_vec(),
            restored.step_repeated(&a, 3).to_vec(),
        );
        assert_eq!(x, y);
        assert_eq!(restored.observations(), vec_env.observations());
    }
}

#[test]
fn a_scene_with_no_or_too_many_coalitions_is_refused_at_its_line() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/warehouse-2x.ron"),
    )
    .unwrap();
    for (n, why) in [
        ("0", "coalitions must be between 1 and 16, got 0"),
        ("17", "got 17"),
    ] {
        let bad = text.replace("coalitions: 2,", &format!("coalitions: {n},"));
        let err = Scene::from_ron_str(&bad, Path::new("bad.ron"))
            .unwrap_err()
            .to_string();
        let line = bad
            .lines()
            .position(|l| l.contains("coalitions: "))
            .unwrap()
            + 1;
        assert!(
            err.contains(why) && err.starts_with(&format!("bad.ron:{line}:")),
            "{err}"
        );
    }
}

/// The planner drives both coalitions of a scene and the demo holds each coalition's
/// episode on its own (episode `e·2 + c`), each step seen from that coalition: what a
/// learner takes are both coalitions' pairs.
#[test]
fn the_expert_records_every_coalition_as_an_episode_of_its_own() {
    let s = Arc::new(
        Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/small-2x.ron"))
            .unwrap(),
    );
    let path = temp("team.ron");
    let run = ExpertRun {
        steps: 0,
        episodes: Some(2),
        decision_period: 5,
        noise: 0.2,
        max_episode_steps: None,
        flights: Default::default(),
        keyboard: false,
        decisions_only: true,
    };
    let stats = run_expert(s.clone(), run, 6, Some(&path), None).unwrap();
    assert_eq!((stats.finished_episodes, stats.completed_episodes), (2, 2));
    let demo = Demo::load(&path).unwrap();
    assert_eq!(demo.header.coalitions, 2);
    let indices: Vec<u64> = demo.episodes.iter().map(|e| e.0).collect();
    assert_eq!(indices, [0, 1, 2, 3]);
    assert_eq!(
        demo.episodes[0].1, demo.episodes[1].1,
        "one run episode, one seed"
    );
    // Each coalition's first step is what that coalition observed at the episode's start.
    let mut env = Env::new(s.clone());
    for (index, seed) in &demo.episodes {
        env.reset(*seed);
        let first = demo.steps.iter().find(|st| st.episode == *index).unwrap();
        assert_eq!(first.step, 0);
        // The file keeps 4 decimals.
        let seen = env.observation_of((*index % 2) as usize);
        let gap = first
            .obs
            .iter()
            .zip(seen)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(gap <= 1e-4, "episode {index}: {gap}");
    }
    // Both coalitions end with the team: their last steps terminate together.
    for pair in demo.episodes.chunks(2) {
        let last = |i: u64| demo.steps.iter().rfind(|st| st.episode == i).unwrap();
        let (a, b) = (last(pair[0].0), last(pair[1].0));
        assert!(a.terminated && b.terminated && a.step == b.step);
    }
    let expert = agvuav::train::load_expert(&path, &ObsLayout::for_scene(&s)).unwrap();
    let decisions = demo.steps.iter().filter(|st| st.step % 5 == 0).count();
    assert_eq!(expert.actions.len(), 3 * decisions);
}

// ---- Free flight (`uav.mode: Free(range_m: …)`) ----

/// `s` with the UAV free to fly within `range_m` of its AGV.
fn free(mut s: Scene, range_m: f32) -> Scene {
    s.uav.mode = UavMode::Free { range_m };
    agvuav::scene::validate(&s, "").unwrap_or_else(|(_, e)| panic!("{e}"));
    s
}

/// The UAV's horizontal offset from its AGV.
fn uav_offset(env: &Env) -> Vec2 {
    let s = env.state();
    Vec2::new(
        s.uav_position.x - s.agv_position.x,
        s.uav_position.z - s.agv_position.z,
    )
}

#[test]
fn a_tethered_scene_keeps_its_text_and_layout_and_ignores_the_flight_entries() {
    let paper = scene("warehouse.ron");
    assert!(paper.uav.mode.is_tethered());
    assert!(!ron::to_string(&paper).unwrap().contains("mode"));
    assert_eq!(paper.action_len(), 3);
    let layout = ObsLayout::for_scene(&paper);
    assert_eq!(layout.version, OBS_LAYOUT_VERSION);
    let flying = scene("warehouse-free.ron");
    assert_eq!(flying.uav.mode, UavMode::Free { range_m: 12.0 });
    assert_eq!(flying.action_len(), 5);
    let flying_layout = ObsLayout::for_scene(&flying);
    assert_eq!(flying_layout.version, OBS_LAYOUT_VERSION_FREE);
    let (a, b) = (layout.names(), flying_layout.names());
    let at = a.iter().position(|n| n == "uav/airborne").unwrap() + 1;
    assert_eq!(b[..at], a[..at]);
    assert_eq!(
        b[at..at + 5],
        ["uav/dx", "uav/dz", "uav/vx", "uav/vz", "uav/carried"]
    );
    assert_eq!(b[at + 5..], a[at..]);
    // A tethered env ignores the UAV's horizontal entries.
    let s = Arc::new(scene("small.ron"));
    let (mut plain, mut noisy) = (Env::new(s.clone()), Env::new(s));
    plain.reset(3);
    noisy.reset(3);
    let mut rng = Rng::new(5);
    for _ in 0..300 {
        let a: [f32; 3] = std::array::from_fn(|_| rng.range_f32(-1.0, 1.0));
        let (x, y) = (
            plain.step(tethered(a)),
            noisy.step([a[0], a[1], a[2], 1.0, -1.0]),
        );
        assert_eq!(x.obs, y.obs);
        assert_eq!(x.reward, y.reward);
    }
}

#[test]
fn a_free_uav_leaves_only_when_lifted_and_told_to_and_docks_only_on_the_agv() {
    let s = free(open_floor(1, (0.0, -5.0), &[(-6.0, 6.0), (6.0, 6.0)]), 3.0);
    let threshold = s.uav.airborne_threshold_m;
    let mut env = Env::new(s);
    env.reset(0);
    // On the AGV, a horizontal command does nothing.
    for _ in 0..20 {
        env.step([0.0, 0.0, 0.0, 1.0, 0.0]);
    }
    assert!(env.state().uav_carried);
    assert_eq!(uav_offset(&env), Vec2::ZERO);
    // Lifted, a small horizontal command (under the release size) leaves it carried, and
    // the AGV drives on with it as when tethered.
    for _ in 0..30 {
        env.step([0.0, 0.0, 1.0, 0.0, 0.0]);
    }
    assert!(env.state().uav_lift_m > threshold);
    for _ in 0..10 {
        env.step([1.0, 0.0, 0.0, 0.8, 0.0]);
    }
    assert!(env.state().uav_carried);
    assert_eq!(uav_offset(&env), Vec2::ZERO);
    assert!(env.state().agv_velocity.x > 0.1);
    // A full command flies it off: the AGV holds still whatever its action, the UAV pays
    // its airborne cost and stays within range.
    let mut max_offset = 0.0f32;
    for _ in 0..250 {
        let t = env.step([1.0, 1.0, 0.0, 1.0, 0.0]);
        assert!(!env.state().uav_carried);
        assert_eq!(env.state().agv_velocity, Vec3::ZERO);
        assert!(t.info.uav_airborne < 0.0);
        max_offset = max_offset.max(uav_offset(&env).length());
    }
    assert!(
        (2.9..=3.0 + 1e-4).contains(&max_offset),
        "offset {max_offset}"
    );
    // Landing beside the AGV is not docking: it hovers at the docked height, still free.
    for _ in 0..200 {
        env.step([0.0, 0.0, -1.0, 0.0, 0.0]);
    }
    let st = env.state();
    assert_eq!(st.uav_lift_m, 0.0);
    assert!(!st.uav_carried);
    // Back over the AGV and down: docked, and the AGV drives again.
    for _ in 0..400 {
        let (d, v) = (uav_offset(&env), env.state().uav_horizontal_velocity_mps);
        let a = (-2.0 * d - 2.0 * v).clamp(Vec2::splat(-1.0), Vec2::splat(1.0));
        env.step([0.0, 0.0, 0.0, a.x, a.y]);
    }
    assert!(uav_offset(&env).length() < 0.1, "{}", uav_offset(&env));
    for _ in 0..20 {
        env.step([0.0, 0.0, -1.0, 0.0, 0.0]);
    }
    assert!(env.state().uav_carried);
    assert_eq!(uav_offset(&env), Vec2::ZERO);
    for _ in 0..20 {
        env.step([1.0, 0.0, 0.0, 0.0, 0.0]);
    }
    assert!(env.state().agv_velocity.x > 0.1);
}

#[test]
fn a_free_uav_stops_at_a_rack_and_pays_for_the_contact_once() {
    // Rack A spans x ∈ [−5, −1], z ∈ [−0.75, 0.75], 3 m tall; the AGV waits 3 m south of it.
    let s = free(fixed_small((-3.0, -3.0), &[(6.0, 6.0), (6.0, -6.0)]), 5.0);
    let (half_z, tolerance) = (s.uav.half_extents_m[2], s.physics.contact_tolerance_m);
    let mut env = Env::new(s);
    env.reset(0);
    // Lift to 1 m (below the rack's top) and hold it there while flying north.
    let hold = |env: &Env| {
        let s = env.state();
        (2.0 * (1.0 - s.uav_lift_m) - 2.0 * s.uav_vertical_speed_mps).clamp(-1.0, 1.0)
    };
    for _ in 0..100 {
        let up = hold(&env);
        env.step([0.0, 0.0, up, 0.0, 0.0]);
    }
    let mut collisions = 0;
    for _ in 0..300 {
        let up = hold(&env);
        let t = env.step([0.0, 0.0, up, 0.0, 1.0]);
        collisions += t.info.new_collisions;
    }
    assert!((env.state().uav_lift_m - 1.0).abs() < 0.1);
    assert_eq!(collisions, 1);
    let front = env.state().uav_position.z + half_z;
    assert!(
        (-0.75 - tolerance..=-0.75).contains(&front),
        "the UAV's front is at z = {front}"
    );
}

#[test]
fn free_flight_is_deterministic_and_a_vec_env_resumes_it_exactly() {
    let mut small = free(scene("small.ron"), 4.0);
    small.episode.max_steps = 150;
    let small = Arc::new(small);
    let random = |rng: &mut Rng| -> Action { std::array::from_fn(|_| rng.range_f32(-1.0, 1.0)) };
    let mut pair = [Env::new(small.clone()), Env::new(small.clone())];
    for env in &mut pair {
        env.reset(9);
    }
    let mut rng = Rng::new(4);
    let mut flew = false;
    for _ in 0..400 {
        let a = random(&mut rng);
        let [x, y] = &mut pair;
        assert_eq!(x.step(a), y.step(a));
        flew |= !x.state().uav_carried;
    }
    assert!(flew, "random actions never flew the UAV off");
    let mut vec_env = VecEnv::new(small.clone(), 3, 6);
    vec_env.reset();
    for _ in 0..60 {
        let a: Vec<Action> = (0..3).map(|_| random(&mut rng)).collect();
        vec_env.step_repeated(&a, 3);
    }
    let mut restored = VecEnv::restore(small, 6, &vec_env.snapshot()).unwrap();
    assert_eq!(restored.observations(), vec_env.observations());
    for _ in 0..30 {
        let a: Vec<Action> = (0..3).map(|_| random(&mut rng)).collect();
        assert_eq!(
            vec_env.step_repeated(&a, 3).to_vec(),
            restored.step_repeated(&a, 3).to_vec()
        );
    }
}

#[test]
fn a_free_flight_range_must_be_positive() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/warehouse-free.ron"),
    )
    .unwrap();
    let bad = text.replace("Free(range_m: 12.0)", "Free(range_m: 0.0)");
    let line = bad
        .lines()
        .position(|l| l.contains("Free(range_m"))
        .unwrap()
        + 1;
    let err = Scene::from_ron_str(&bad, Path::new("free.ron")).unwrap_err();
    assert_eq!(err.line, line, "{err}");
    assert!(
        err.message.contains("range_m must be a positive number"),
        "{err}"
    );
}

#[test]
fn the_planner_flies_over_a_wall_when_it_pays_and_drives_round_when_it_does_not() {
    // A low wall across most of the small room (the AGV passes only at its ends); the red
    // target is just beyond it, the green one beside the start. With a fast UAV whose
    // flight costs what driving costs, flying over from the green one beats driving round.
    let mut s = open_floor(1, (0.0, -1.6), &[(2.5, -1.6), (0.0, 1.2)]);
    s.racks = vec![agvuav::scene::Rack {
        name: "wall".into(),
        center_m: (0.0, 0.0),
        size_m: [12.6, 1.0, 0.5],
    }];
    s.uav.max_speed_mps = 8.0;
    s.uav.max_accel_mps2 = 6.0;
    s.rewards.uav_airborne_step = 0.0;
    let run = |s: Scene| {
        let (lengths, _, flew) = planner_runs_without_a_collision(s, FlightObjective::Return, 1);
        (lengths[0], flew)
    };
    let (tethered_steps, tethered_flew) = run(s.clone());
    let (free_steps, free_flew) = run(free(s.clone(), 6.0));
    assert!(!tethered_flew);
    assert!(free_flew, "the planner never flew");
    assert!(
        free_steps < tethered_steps,
        "free {free_steps} steps, tethered {tethered_steps}"
    );
    // At the paper's costs (a slow UAV, 6 × the AGV's cost airborne) it drives round.
    let mut paper_costs = s.clone();
    paper_costs.uav.max_speed_mps = 2.0;
    paper_costs.uav.max_accel_mps2 = 3.0;
    paper_costs.rewards.uav_airborne_step = -0.06;
    let (_, flew) = run(free(paper_costs, 6.0));
    assert!(!flew, "the planner flew where driving is cheaper");
}

#[test]
fn the_planner_flies_to_both_high_targets_of_free_flight_paper_episodes_without_a_collision() {
    let (_, flights) =
        planner_finishes_without_a_collision("warehouse-free.ron", FlightObjective::Always, 6);
    assert_eq!(flights, 12, "two high targets an episode, each by a flight");
}

#[test]
fn a_demo_step_writes_three_action_entries_when_tethered_and_five_in_free_flight() {
    let mut step = demo_step(0, 0, 4, 0.3);
    let text = ron::to_string(&step).unwrap();
    assert!(text.contains("action:(0.9553365,-0.5,1.0)"), "{text}");
    step.action[3] = 0.25;
    step.label = Some([0.1, 0.2, 0.3, 0.0, -0.5]);
    let text = ron::to_string(&step).unwrap();
    assert!(
        text.contains("action:(0.9553365,-0.5,1.0,0.25,0.0)"),
        "{text}"
    );
    let back: DemoStep = ron::from_str(&text).unwrap();
    assert_eq!(back, step);
    let short = text.replace(",0.25,0.0)", ")");
    let back: DemoStep = ron::from_str(&short).unwrap();
    assert_eq!(back.action, tethered([0.9553365, -0.5, 1.0]));
    for bad in [
        text.replace("(0.9553365,-0.5,1.0,0.25,0.0)", "(1.0,2.0)"),
        text.replace(",0.25,0.0)", ",0.25,0.0,0.0)"),
    ] {
        assert!(ron::from_str::<DemoStep>(&bad).is_err(), "{bad}");
    }
    // Through the demo writer and loader, as `agvuav expert` and `record` write them.
    let s = scene("warehouse-free.ron");
    let header = DemoHeader::new(&s, 1, "test");
    assert_eq!(header.action_names.len(), 5);
    assert_eq!(header.layout.version, OBS_LAYOUT_VERSION_FREE);
    let path = temp("free-demo.ron");
    let mut w = DemoWriter::create(&path, &header).unwrap();
    w.begin_episode(0, 3).unwrap();
    let mut steps = Vec::new();
    for k in 0..3 {
        let mut st = demo_step(0, k, header.layout.len(), k as f32);
        st.action[3] = 0.5 * k as f32;
        st.action[4] = -0.25;
        st.label = Some([0.1, 0.2, 0.3, 0.4, 0.0]);
        w.step(&st).unwrap();
        steps.push(st);
    }
    w.flush().unwrap();
    drop(w);
    let demo = Demo::load(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(demo.header.action_names.len(), 5);
    for (got, want) in demo.steps.iter().zip(&steps) {
        assert_eq!(got.action, want.action);
        assert_eq!(got.label, want.label);
    }
}

// ---- episodes that start from demo states, and the path-distance shaping

/// A keyboard demo of the small scene, its episodes as demo starts take them.
fn keyboard_episodes(steps: u64) -> (Demo, Vec<(u64, Vec<Action>)>) {
    let path = temp(&format!("keyboard-starts-{steps}.ron"));
    run_expert(
        Arc::new(scene("small.ron")),
        keyboard_run(steps),
        9,
        Some(&path),
        None,
    )
    .unwrap();
    let demo = Demo::load(&path).unwrap();
    let episodes = demo
        .episodes
        .iter()
        .map(|&(index, seed)| {
            let actions = demo
                .steps
                .iter()
                .filter(|s| s.episode == index)
                .map(|s| s.action);
            (seed, actions.collect())
        })
        .collect();
    (demo, episodes)
}

#[test]
fn an_episode_started_from_a_demo_state_is_that_state_and_survives_a_snapshot() {
    use agvuav::sim::starts::DemoStarts;
    let (demo, episodes) = keyboard_episodes(1500);
    let starts = Arc::new(DemoStarts::new(episodes).unwrap());
    let s = Arc::new(scene("small.ron"));
    let mut vec_env = VecEnv::new(s.clone(), 6, 4);
    vec_env.set_demo_starts(Some(starts.clone()), 1.0);
    let obs = vec_env.reset().to_vec();
    let len = vec_env.obs_len();
    // Every env starts at some recorded state of the demo (its obs, to the file's 4 decimals).
    for i in 0..6 {
        let own = &obs[i * len..(i + 1) * len];
        let matched = demo
            .steps
            .iter()
            .any(|step| step.obs.iter().zip(own).all(|(a, b)| (a - b).abs() < 1e-3));
        assert!(matched, "env {i} does not start in a demo state");
    }
    // Step on, snapshot mid-episode, restore: the same observations, and the same future.
    let actions = vec![[0.4, -0.3, 0.2, 0.0, 0.0]; 6];
    for _ in 0..40 {
        vec_env.step_repeated(&actions, 5);
    }
    let snapshot = vec_env.snapshot();
    assert_eq!(snapshot.demo_seeds.len(), 6);
    let mut restored = VecEnv::restore(s, 4, &snapshot).unwrap();
    restored.set_demo_starts(Some(starts), 1.0);
    assert_eq!(restored.observations(), vec_env.observations());
    for _ in 0..200 {
        let a: Vec<f32> = vec_env
            .step_repeated(&actions, 5)
            .iter()
            .map(|t| t.0.reward)
            .collect();
        let b: Vec<f32> = restored
            .step_repeated(&actions, 5)
            .iter()
            .map(|t| t.0.reward)
            .collect();
        assert_eq!(a, b);
        assert_eq!(restored.observations(), vec_env.observations());
    }
}

#[test]
fn the_shaping_of_a_finished_episode_adds_up_to_its_first_potential() {
    use agvuav::shaping::{PathShaping, ShapingConfig};
    let s = Arc::new(scene("small.ron"));
    let layout = ObsLayout::for_scene(&s);
    let gamma = 0.99f32;
    let mut shaping =
        PathShaping::new(&s, &layout, ShapingConfig { per_m: 1.0 }, gamma, 1).unwrap();
    let mut env = Env::new(s.clone());
    env.reset_in_place(31);
    let mut expert = Planner::new(s.clone());
    expert.begin_episode(&mut env);
    let first = env.observations().to_vec();
    let phi0 = shaping.potential(0, &first);
    // The planner's path is at least the straight line, and its potential falls as it goes.
    let (mut discounted, mut discount, mut decisions) = (0.0f64, 1.0f64, 0);
    let mut closer = 0;
    loop {
        let before = env.observations().to_vec();
        let action = expert.act(&mut env);
        env.step_held_all(&[action], 5);
        let t = env.transitions()[0];
        let after = (!t.terminated).then(|| env.observations().to_vec());
        let f = shaping.reward(0, &before, after.as_deref());
        closer += usize::from(f > 0.0);
        discounted += discount * f64::from(f);
        discount *= f64::from(gamma);
        decisions += 1;
        if t.terminated || t.truncated {
            assert!(t.terminated, "the planner finishes the layout");
            break;
        }
    }
    // Σ γ^t F_t telescopes to γ^T Φ(s_T) − Φ(s_0) = −Φ(s_0): the shaping pays back exactly
    // the potential it started from, whatever the path.
    assert!(
        (discounted + f64::from(phi0)).abs() < 1e-2,
        "{discounted} vs {phi0}"
    );
    assert!(
        closer * 2 > decisions,
        "{closer} of {decisions} decisions gained"
    );
}
