use super::*;

#[test]
fn a_demo_round_trips_and_discarded_episodes_are_dropped() {
    let s = scene("small.ron");
    let n = ObsLayout::for_scene(&s).len();
    let path = temp("roundtrip.ron");
    let mut w = DemoWriter::create(&path, &DemoHeader::new(&s, 7, "test"), false).unwrap();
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
    w.finish().unwrap();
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
    run_expert(s, run, 3, Some(&path), false, None).unwrap();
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

#[test]
fn a_keyboard_demo_holds_key_states_a_person_could_press_and_still_finishes_layouts() {
    let s = Arc::new(scene("small.ron"));
    let path = temp("keyboard.ron");
    let run = keyboard_run(3000);
    let stats = run_expert(s.clone(), run, 5, Some(&path), false, None).unwrap();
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
        false,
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
    DemoWriter::create(&path, &header, false)
        .unwrap()
        .finish()
        .unwrap();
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
    let stats = run_expert(s.clone(), run, 4, Some(&path), false, None).unwrap();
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
    run_expert(s.clone(), compact_run, 4, Some(&compact), false, None).unwrap();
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
    run_expert(s, run, 4, Some(&clean), false, None).unwrap();
    let text = std::fs::read_to_string(&clean).unwrap();
    assert!(!text.contains("label"));
    let demo = Demo::load(&clean).unwrap();
    assert!(
        demo.steps
            .iter()
            .all(|st| st.imitated_action() == st.action)
    );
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

#[test]
fn a_demo_step_holding_nan_or_infinity_is_refused_naming_its_line() {
    let path = temp("nan-demo.ron");
    let s = scene("small.ron");
    let mut w = DemoWriter::create(&path, &DemoHeader::new(&s, 0, "test"), false).unwrap();
    let n = ObsLayout::for_scene(&s).len();
    w.begin_episode(0, 7).unwrap();
    for k in 0..3 {
        w.step(&demo_step(0, k, n, 0.5)).unwrap();
    }
    w.finish().unwrap();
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
