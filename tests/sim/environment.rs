use super::*;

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
