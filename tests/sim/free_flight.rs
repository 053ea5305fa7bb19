use super::*;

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
fn a_free_uav_stops_at_a_rack_slides_along_it_and_pays_for_the_contact_once() {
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
    // Still pressed north against the face, told east as well: it slides east along the
    // face (the blocked axis stops, the free one moves) and the lasting contact is not
    // charged again.
    let x = env.state().uav_position.x;
    for _ in 0..50 {
        let up = hold(&env);
        let t = env.step([0.0, 0.0, up, 1.0, 1.0]);
        collisions += t.info.new_collisions;
    }
    let s = env.state();
    assert!(
        s.uav_position.x > x + 0.5,
        "it slid from x = {x} to {}",
        s.uav_position.x
    );
    let front = s.uav_position.z + half_z;
    assert!(
        (-0.75 - tolerance..=-0.75).contains(&front),
        "front at z = {front}"
    );
    assert_eq!(collisions, 1);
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
    let mut w = DemoWriter::create(&path, &header, false).unwrap();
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
    w.finish().unwrap();
    let demo = Demo::load(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(demo.header.action_names.len(), 5);
    for (got, want) in demo.steps.iter().zip(&steps) {
        assert_eq!(got.action, want.action);
        assert_eq!(got.label, want.label);
    }
}
