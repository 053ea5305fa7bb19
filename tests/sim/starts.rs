use super::*;

/// A keyboard demo of the small scene, its episodes as demo starts take them.
fn keyboard_episodes(steps: u64) -> (Demo, Vec<(u64, Vec<Action>)>) {
    let path = temp(&format!("keyboard-starts-{steps}.ron"));
    run_expert(
        Arc::new(scene("small.ron")),
        keyboard_run(steps),
        9,
        Some(&path),
        false,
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

#[test]
fn an_episode_that_ends_says_whether_it_started_from_a_demo_state() {
    use agvuav::sim::starts::DemoStarts;
    let (_, episodes) = keyboard_episodes(1400);
    let starts = Arc::new(DemoStarts::new(episodes).unwrap());
    let s = Arc::new(scene("small.ron"));
    for share in [1.0, 0.0] {
        let mut vec_env = VecEnv::new(s.clone(), 2, 9);
        vec_env.set_demo_starts(Some(starts.clone()), share);
        vec_env.reset();
        let actions = vec![[0.0; 5]; 2];
        let mut ended = 0;
        while ended < 2 {
            let done: Vec<bool> = vec_env
                .step_repeated(&actions, 20)
                .iter()
                .map(|(t, _)| t.terminated || t.truncated)
                .collect();
            for (i, _) in done.iter().enumerate().filter(|(_, d)| **d) {
                assert_eq!(vec_env.ended_from_demo(i), share == 1.0);
                ended += 1;
            }
        }
    }
}

#[test]
fn an_episode_from_a_demo_state_is_cut_after_its_steps_and_the_cut_survives_a_snapshot() {
    use agvuav::sim::starts::DemoStarts;
    let (_, episodes) = keyboard_episodes(1600);
    let starts = Arc::new(DemoStarts::new(episodes).unwrap());
    let s = Arc::new(scene("small.ron"));
    let build = || {
        let mut v = VecEnv::new(s.clone(), 4, 7);
        v.set_demo_starts(Some(starts.clone()), 1.0);
        v.set_demo_episode_steps(Some(60));
        v
    };
    let mut vec_env = build();
    vec_env.reset();
    // Held still, no episode of the small room ends by itself within 60 steps of its start.
    let still = vec![[0.0; 5]; 4];
    let started: Vec<u32> = (0..4).map(|i| vec_env.env(i).episode().step).collect();
    let mut cuts = [None; 4];
    for k in 1..=25u32 {
        let stepped = vec_env.step_repeated(&still, 5).to_vec();
        for (i, (t, _)) in stepped.iter().enumerate() {
            if t.truncated && cuts[i].is_none() {
                assert!(!t.terminated && t.episode.truncated);
                assert!(vec_env.final_observation(i).is_some() && vec_env.ended_from_demo(i));
                cuts[i] = Some((k * 5, t.episode.step));
            }
        }
    }
    for i in 0..4 {
        // Cut at the first decision that reaches 60 steps past the start, not before.
        let (after, step) = cuts[i].unwrap_or_else(|| panic!("env {i} was never cut"));
        assert_eq!(after, 60, "env {i}");
        assert_eq!(step, started[i] + 60, "env {i}");
    }
    // Mid-way through the next demo starts, a snapshot restores the same cuts.
    for _ in 0..5 {
        vec_env.step_repeated(&still, 5);
    }
    let snapshot = vec_env.snapshot();
    assert_eq!(snapshot.demo_prefixes.len(), 4);
    let mut restored = VecEnv::restore(s.clone(), 7, &snapshot).unwrap();
    restored.set_demo_starts(Some(starts.clone()), 1.0);
    restored.set_demo_episode_steps(Some(60));
    for _ in 0..30 {
        let a: Vec<(bool, f32)> = vec_env
            .step_repeated(&still, 5)
            .iter()
            .map(|t| (t.0.truncated, t.0.reward))
            .collect();
        let b: Vec<(bool, f32)> = restored
            .step_repeated(&still, 5)
            .iter()
            .map(|t| (t.0.truncated, t.0.reward))
            .collect();
        assert_eq!(a, b);
        assert_eq!(restored.observations(), vec_env.observations());
    }
}

#[test]
fn a_fresh_episode_is_cut_after_its_own_steps_and_a_demo_started_one_is_not() {
    use agvuav::sim::starts::DemoStarts;
    let (_, episodes) = keyboard_episodes(1700);
    let starts = Arc::new(DemoStarts::new(episodes).unwrap());
    let s = Arc::new(scene("small.ron"));
    // Held still, no episode of the small room ends by itself within 100 steps.
    let still = vec![[0.0; 5]; 4];
    for (share, cut_expected) in [(0.0, true), (1.0, false)] {
        let mut vec_env = VecEnv::new(s.clone(), 4, 7);
        vec_env.set_demo_starts(Some(starts.clone()), share);
        vec_env.set_fresh_episode_steps(Some(60));
        vec_env.reset();
        let mut cut_after = [None; 4];
        for k in 1..=20u32 {
            let stepped = vec_env.step_repeated(&still, 5).to_vec();
            for (i, (t, _)) in stepped.iter().enumerate() {
                if t.truncated && cut_after[i].is_none() {
                    assert!(!t.terminated && !vec_env.ended_from_demo(i));
                    cut_after[i] = Some(k * 5);
                }
            }
        }
        let expected = cut_expected.then_some(60);
        assert_eq!(cut_after, [expected; 4], "share {share}");
    }
}
