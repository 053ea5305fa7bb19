use super::*;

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
    let stats = run_expert(s.clone(), run, 6, Some(&path), false, None).unwrap();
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
