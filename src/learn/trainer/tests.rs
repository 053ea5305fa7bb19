//! The trainer's tests: the derived features and the floor plan through a checkpoint, the
//! policy's own action frames (the UAV's release, the AGV along its path, the safety
//! field) read off the demos and mapped back, hidden entries, BC pretraining.

use super::*;
use crate::learn::bc::BcConfig;
use crate::learn::path_guide::PathGuide;

/// A new trainer of two actions for `config` on entries `names`, no demos, no floor plan.
fn trainer_for(config: &TrainConfig, names: &[String]) -> Trainer {
    Trainer::for_layout(
        config.clone(),
        names,
        2,
        ExpertData::default(),
        1,
        true,
        None,
    )
    .unwrap()
}

#[test]
fn target_directions_widen_every_network_and_survive_a_checkpoint() {
    let names: Vec<String> = ["a", "target/t/dx", "target/t/dz", "target/t/collected"]
        .iter()
        .map(|n| n.to_string())
        .collect();
    let config = TrainConfig {
        policy_hidden: vec![8],
        value_hidden: vec![8],
        target_directions: true,
        ..TrainConfig::for_model(Model::PpoCma)
    };
    let trainer = trainer_for(&config, &names);
    assert_eq!(trainer.state.norm.input_dim(), 7);
    assert_eq!(trainer.state.norm.raw_dim(), 4);
    // Two observations that differ only in the target's direction: the critic, which
    // starts random, reads the derived entries.
    let (east, north) = ([0.1, 0.2, 0.0, 0.0], [0.1, 0.0, 0.2, 0.0]);
    let values = trainer.value_of(&[east, north].concat());
    assert_eq!(values.len(), 2);
    assert_ne!(values[0], values[1]);
    let dir = std::env::temp_dir().join(format!("agvuav-derived-{}", std::process::id()));
    trainer.save(&dir).unwrap();
    let acting = Trainer::for_inference(config.clone(), &names, 2)
        .unwrap()
        .load_for_acting(&dir)
        .unwrap();
    assert_eq!(acting.act(&east), trainer.act(&east));
    // A checkpoint without the features does not load into a trainer that wants them.
    let plain = TrainConfig {
        target_directions: false,
        ..config
    };
    let err = Trainer::for_inference(plain, &names, 2)
        .unwrap()
        .load_for_acting(&dir)
        .err()
        .unwrap();
    assert!(err.contains("target_directions"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_path_guide_travels_in_the_checkpoint_with_its_floor_plan() {
    let scene = crate::scene::Scene::load(std::path::Path::new("scenes/small.ron")).unwrap();
    let names = crate::sim::obs::ObsLayout::for_scene(&scene).names();
    let config = TrainConfig {
        policy_hidden: vec![8],
        value_hidden: vec![8],
        target_directions: true,
        path_guide: true,
        obstacle_guide: true,
        path_guide_far: true,
        ..TrainConfig::for_model(Model::PpoCma)
    };
    let without_path = TrainConfig {
        path_guide: false,
        ..config.clone()
    };
    let err = Trainer::for_inference(without_path, &names, scene.action_len()).err();
    assert!(err.unwrap().contains("path_guide"));
    let act = scene.action_len();
    let build = |floor| {
        Trainer::for_layout(
            config.clone(),
            &names,
            act,
            ExpertData::default(),
            1,
            true,
            floor,
        )
    };
    let err = build(None).err().unwrap();
    assert!(err.contains("floor plan"), "{err}");
    let trainer = build(Some(FloorPlan::of_scene(&scene))).unwrap();
    let targets = scene.targets.len();
    assert_eq!(
        trainer.state.norm.input_dim(),
        names.len() + 3 * targets + PathGuide::LEN + PathGuide::FAR_LEN + PathGuide::OBSTACLE_LEN
    );
    let dir = std::env::temp_dir().join(format!("agvuav-path-{}", std::process::id()));
    trainer.save(&dir).unwrap();
    // A trainer built to act has no plan of its own: it takes the checkpoint's.
    let acting = Trainer::for_inference(config.clone(), &names, act)
        .unwrap()
        .load_for_acting(&dir)
        .unwrap();
    let mut env = crate::sim::env::Env::new(std::sync::Arc::new(scene.clone()));
    env.reset_in_place(7);
    let obs = env.observations().to_vec();
    assert_eq!(acting.act(&obs), trainer.act(&obs));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn release_choice_gives_the_policy_a_sixth_entry_and_reads_the_demos_as_its_own() {
    let scene =
        crate::scene::Scene::load(std::path::Path::new("scenes/warehouse-shelves.ron")).unwrap();
    let names = crate::sim::obs::ObsLayout::for_scene(&scene).names();
    let at = |name: &str| names.iter().position(|n| n == name).unwrap();
    let mut lifted = vec![0.0; names.len()];
    lifted[at("uav/carried")] = 1.0;
    lifted[at("uav/airborne")] = 1.0;
    // Two demo steps from a lifted, carried UAV: the first flies it off.
    let expert = ExpertData::demonstrated(
        [lifted.clone(), lifted.clone()].concat(),
        vec![0.0, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0, 0.2, 0.0, 0.0],
        scene.action_len(),
    );
    let config = TrainConfig {
        policy_hidden: vec![8],
        value_hidden: vec![8],
        release_choice: true,
        ..TrainConfig::for_model(Model::PpoCmaGail)
    };
    let build = |config: &TrainConfig, expert| {
        Trainer::for_layout(
            config.clone(),
            &names,
            scene.action_len(),
            expert,
            1,
            true,
            None,
        )
    };
    let trainer = build(&config, expert.clone()).unwrap();
    assert_eq!(trainer.act_dim(), scene.action_len() + 1);
    assert_eq!(
        trainer.expert.actions,
        vec![0.0, 0.0, 0.2, 0.0, 1.0, 1.0, 0.0, 0.0, 0.2, 0.0, 0.0, -1.0]
    );
    let released = trainer.env_actions(&lifted, &[0.0, 0.0, 0.0, 0.1, 0.0, 0.3]);
    assert_eq!(*released, [0.0, 0.0, 0.0, 1.0, 0.0]);
    // A checkpoint's trainer maps as the trained one does.
    let acting = Trainer::for_inference(config.clone(), &names, trainer.act_dim()).unwrap();
    assert_eq!(
        acting.env_actions(&lifted, &[0.0, 0.0, 0.0, 0.1, 0.0, 0.3]),
        released
    );
    // Without it, nothing is mapped.
    let plain = TrainConfig {
        release_choice: false,
        ..config.clone()
    };
    let trainer = build(&plain, expert).unwrap();
    assert_eq!(trainer.act_dim(), scene.action_len());
    assert_eq!(*trainer.env_actions(&lifted, &[0.5; 5]), [0.5; 5]);
    // A tethered scene has no release to choose.
    let tethered = crate::scene::Scene::load(std::path::Path::new("scenes/small.ron")).unwrap();
    let names = crate::sim::obs::ObsLayout::for_scene(&tethered).names();
    let err = Trainer::for_inference(config, &names, 4).err().unwrap();
    assert!(
        err.contains("release_choice") && err.contains("Free"),
        "{err}"
    );
}

/// The shelves scene, its observation's entry names and the observation at the start of
/// layout 3.
fn shelves_start() -> (crate::scene::Scene, Vec<String>, Vec<f32>) {
    let scene =
        crate::scene::Scene::load(std::path::Path::new("scenes/warehouse-shelves.ron")).unwrap();
    let names = crate::sim::obs::ObsLayout::for_scene(&scene).names();
    let mut env = crate::sim::env::Env::new(std::sync::Arc::new(scene.clone()));
    env.reset_in_place(3);
    let obs = env.observation_of(0).to_vec();
    (scene, names, obs)
}

/// A small ppo-cma-gail config that commands the AGV along its path at gain 3.2.
fn agv_path_frame_config() -> TrainConfig {
    TrainConfig {
        policy_hidden: vec![8],
        value_hidden: vec![8],
        target_directions: true,
        next_target: true,
        path_guide: true,
        agv_path_velocity_gain: 3.2,
        ..TrainConfig::for_model(Model::PpoCmaGail)
    }
}

#[test]
fn the_agv_path_frame_reads_the_demos_as_its_own_and_maps_back() {
    let (scene, names, obs) = shelves_start();
    // One demo step at the layout's start: full throttle along +X.
    let demo_action = vec![1.0, 0.0, 0.0, 0.0, 0.0];
    let expert = ExpertData::demonstrated(obs.clone(), demo_action.clone(), 5);
    let config = agv_path_frame_config();
    let plan = Some(FloorPlan::of_scene(&scene));
    let trainer = Trainer::for_layout(config.clone(), &names, 5, expert, 1, false, plan).unwrap();
    let dir = trainer.state.norm.derived.path_direction(&obs).unwrap();
    assert!(
        (dir[0] * dir[0] + dir[1] * dir[1] - 1.0).abs() < 1e-5,
        "{dir:?}"
    );
    // At rest the key asks for 1 / 3.2 of the top speed along +X: along the path
    // `dir[0] / 3.2`, across it `−dir[1] / 3.2`.
    let read = &trainer.expert.actions;
    assert!((read[0] - dir[0] / 3.2).abs() < 1e-5, "{read:?} {dir:?}");
    assert!((read[1] + dir[1] / 3.2).abs() < 1e-5, "{read:?} {dir:?}");
    assert_eq!(read[2..], demo_action[2..]);
    // The policy's reading, sent back, is the demo's command; the UAV's entries pass.
    let sent = trainer.env_actions(&obs, read);
    assert!(
        (sent[0] - 1.0).abs() < 1e-5 && sent[1].abs() < 1e-5,
        "{sent:?}"
    );
    // Forward at half speed from rest: 3.2 · 0.5 along the path, clipped to ±1.
    let forward = trainer.env_actions(&obs, &[0.5, 0.0, 0.3, 0.0, 0.0]);
    let want = [
        (1.6 * dir[0]).clamp(-1.0, 1.0),
        (1.6 * dir[1]).clamp(-1.0, 1.0),
    ];
    assert!((forward[0] - want[0]).abs() < 1e-5 && (forward[1] - want[1]).abs() < 1e-5);
    assert_eq!(forward[2], 0.3);
    // The frame is the path guide's: refused without it.
    let unguided = TrainConfig {
        path_guide: false,
        ..config
    };
    let err = Trainer::for_inference(unguided, &names, 5).err().unwrap();
    assert!(err.contains("path_guide"), "{err}");
}

#[test]
fn the_safety_field_cuts_the_agv_command_into_a_rack_and_leaves_it_elsewhere() {
    let (scene, names, mut obs) = shelves_start();
    let at = |name: &str| names.iter().position(|n| n == name).unwrap();
    // The AGV at rest 0.3 m off rack B2's +Z side (B2: 8 × 2 m at the centre).
    obs[at("agv/x")] = 0.0;
    obs[at("agv/z")] = (1.0 + 0.6 + 0.3) / (scene.room.size_z_m / 2.0);
    obs[at("agv/vx")] = 0.0;
    obs[at("agv/vz")] = 0.0;
    let config = TrainConfig {
        agv_safety_margin_m: 0.1,
        ..agv_path_frame_config()
    };
    let plan = Some(FloorPlan::of_scene(&scene));
    let expert = ExpertData::demonstrated(obs.clone(), vec![0.0; 5], 5);
    let safe = Trainer::for_layout(
        config.clone(),
        &names,
        5,
        expert.clone(),
        1,
        false,
        plan.clone(),
    )
    .unwrap();
    let free = TrainConfig {
        agv_safety_margin_m: 0.0,
        ..config
    };
    let free = Trainer::for_layout(free, &names, 5, expert, 1, false, plan).unwrap();
    // The policy's entries for the top speed towards −Z (into the rack) in the guide's
    // frame: along `d` its −Z part, across it (left, `(−d.z, d.x)`) its −Z part.
    let d = safe.state.norm.derived.path_direction(&obs).unwrap();
    let into = [-d[1], -d[0], 0.0, 0.0, 0.0];
    let unlimited = free.env_actions(&obs, &into);
    assert!(
        unlimited[0].abs() < 1e-5 && (unlimited[1] + 1.0).abs() < 1e-5,
        "{unlimited:?}"
    );
    // With the field: (0.3 − 0.1) / 0.8 = 0.25 m/s, 1/16 of the top speed, so the
    // command is 3.2 · (−1/16) = −0.2 on Z.
    let limited = safe.env_actions(&obs, &into);
    assert!(
        limited[0].abs() < 1e-5 && (limited[1] + 0.2).abs() < 1e-5,
        "{limited:?}"
    );
    // Along the side (+X) the field lets the top speed through.
    let along = [d[0], -d[1], 0.0, 0.0, 0.0];
    assert_eq!(
        *safe.env_actions(&obs, &along),
        *free.env_actions(&obs, &along)
    );
    // `eval --agv-safety-margin` switches it on for a policy trained without.
    let mut switched = free;
    switched.set_agv_safety_margin(0.1, &scene).unwrap();
    assert_eq!(*switched.env_actions(&obs, &into), *limited);
    // The margin needs the AGV's velocity commands.
    let bare = TrainConfig {
        agv_path_velocity_gain: 0.0,
        agv_safety_margin_m: 0.1,
        path_guide: true,
        ..TrainConfig::for_model(Model::PpoCmaGail)
    };
    let err = bare.validate().unwrap_err();
    assert!(err.contains("agv_path_velocity_gain"), "{err}");
}

#[test]
fn hidden_observations_reach_no_network() {
    // Entry 1 ("b") hidden: the networks answer the same whatever its value, and the
    // normaliser writes 0 there; an unknown name and the layout-less constructor are
    // refused.
    let names: Vec<String> = ["a", "b", "c"].iter().map(|n| n.to_string()).collect();
    let config = TrainConfig {
        policy_hidden: vec![8],
        value_hidden: vec![8],
        hidden_observations: vec!["b".into()],
        ..TrainConfig::for_model(Model::PpoCma)
    };
    let trainer = trainer_for(&config, &names);
    assert_eq!(trainer.state.norm.hidden, vec![1]);
    // The critic (randomly initialised, unlike the policy mean's zero start).
    let v1 = trainer.value_of(&[0.3, -4.0, 0.7]);
    assert_eq!(v1, trainer.value_of(&[0.3, 9.0, 0.7]));
    assert_ne!(
        v1,
        trainer.value_of(&[0.9, -4.0, 0.7]),
        "a seen entry still matters"
    );
    assert_eq!(trainer.state.norm.normalize(&[0.3, 9.0, 0.7])[1], 0.0);
    let unknown = TrainConfig {
        hidden_observations: vec!["nope".into()],
        ..config.clone()
    };
    let err = Trainer::for_layout(unknown, &names, 2, ExpertData::default(), 1, true, None)
        .err()
        .unwrap();
    assert!(err.contains("\"nope\""), "{err}");
    assert!(Trainer::new(config, 3, 2, ExpertData::default(), 1).is_err());
}

#[test]
fn bc_pretraining_starts_the_policy_at_the_demonstrated_actions() {
    // Demos of a = (0.5, −0.3, 0.8) whatever the state: after pretraining the mean of
    // a fresh PPO-CMA policy is there; without it, at 0.
    let (d, k, n) = (4, 3, 256);
    let mut rng = Rng::new(3);
    let expert = ExpertData::demonstrated(
        (0..n * d).map(|_| rng.range_f32(-1.0, 1.0)).collect(),
        (0..n).flat_map(|_| [0.5, -0.3, 0.8]).collect(),
        k,
    );
    let config = |updates| TrainConfig {
        policy_hidden: vec![16],
        value_hidden: vec![16],
        bc_pretrain_updates: updates,
        bc: BcConfig {
            learning_rate: 1e-2,
            minibatch: 64,
            ..BcConfig::default()
        },
        ..TrainConfig::for_model(Model::PpoCmaGail)
    };
    let probe = expert.obs[..d].to_vec();
    let pretrained = Trainer::new(config(400), d, k, expert.clone(), 1).unwrap();
    let (mean, _) = pretrained.act(&probe);
    for (m, want) in mean.iter().zip([0.5, -0.3, 0.8]) {
        assert!((m - want).abs() < 0.05, "{mean:?}");
    }
    let fresh = Trainer::new(config(0), d, k, expert, 1).unwrap();
    assert!(fresh.act(&probe).0.iter().all(|m| m.abs() < 1e-6));
}

#[test]
fn the_final_flight_mask_lets_the_uav_off_only_where_one_flight_takes_every_target_left() {
    use bevy::math::Vec2;
    let (scene, names, mut obs) = shelves_start();
    let at = |name: &str| names.iter().position(|n| n == name).unwrap();
    let size = Vec2::new(scene.room.size_x_m, scene.room.size_z_m);
    let agv = |o: &[f32]| Vec2::new(o[at("agv/x")], o[at("agv/z")]) * size / 2.0;
    let targets = ["green", "red", "purple"];
    let offset = |t: &str| [at(&format!("target/{t}/dx")), at(&format!("target/{t}/dz"))];
    let world: Vec<Vec2> = targets
        .iter()
        .map(|t| {
            let [dx, dz] = offset(t);
            agv(&obs) + Vec2::new(obs[dx], obs[dz]) * size
        })
        .collect();
    // Red stands on A2 (centre (0, −12)), purple on B2 (the floor's centre).
    assert!(world[1].distance(Vec2::new(0.0, -12.0)) < 2.0, "{world:?}");
    assert!(world[2].distance(Vec2::ZERO) < 2.0, "{world:?}");
    let place = |o: &mut Vec<f32>, p: Vec2| {
        o[at("agv/x")] = p.x / (size.x / 2.0);
        o[at("agv/z")] = p.y / (size.y / 2.0);
        for (t, w) in targets.iter().zip(&world) {
            let [dx, dz] = offset(t);
            o[dx] = (w.x - p.x) / size.x;
            o[dz] = (w.y - p.y) / size.y;
        }
    };
    obs[at("uav/carried")] = 1.0;
    obs[at("uav/airborne")] = 1.0;
    let config = TrainConfig {
        release_choice: true,
        final_flight_release: true,
        ..agv_path_frame_config()
    };
    let plan = Some(FloorPlan::of_scene(&scene));
    let expert = ExpertData::demonstrated(obs.clone(), vec![0.0; 5], 5);
    let mut trainer = Trainer::for_layout(config, &names, 5, expert, 1, false, plan).unwrap();
    // The release asked for, along +X.
    let release = [0.0, 0.0, 0.0, 1.0, 0.0, 1.0];
    let flies_off = |t: &Trainer, o: &[f32]| t.env_actions(o, &release)[3] == 1.0;
    // Between the two racks' tops, 7–8 m from each: a flight takes both, but only once
    // the floor target is collected.
    let between = Vec2::new(5.0, -6.0);
    place(&mut obs, between);
    assert!(!flies_off(&trainer, &obs));
    obs[at("target/green/collected")] = 1.0;
    assert!(flies_off(&trainer, &obs));
    // North of B2, ≈ 20 m from A2's top: the UAV stays on its AGV.
    place(&mut obs, Vec2::new(5.0, 8.0));
    assert!(!flies_off(&trainer, &obs));
    // Red collected: purple alone is in range from there.
    obs[at("target/red/collected")] = 1.0;
    assert!(flies_off(&trainer, &obs));
    obs[at("target/red/collected")] = 0.0;
    // `eval --final-flight-release false` lifts the mask.
    trainer.set_final_flight_release(false).unwrap();
    assert!(flies_off(&trainer, &obs));
    // The mask reads the racks off the path guide.
    let unguided = TrainConfig {
        path_guide: false,
        agv_path_velocity_gain: 0.0,
        release_choice: true,
        final_flight_release: true,
        ..agv_path_frame_config()
    };
    let err = Trainer::for_inference(unguided, &names, 6).err().unwrap();
    assert!(
        err.contains("final_flight_release") && err.contains("path_guide"),
        "{err}"
    );
}

#[test]
fn in_sight_the_path_direction_runs_along_the_face_the_agv_hugs() {
    use bevy::math::Vec2;
    let (scene, names, mut obs) = shelves_start();
    let at = |name: &str| names.iter().position(|n| n == name).unwrap();
    let size = Vec2::new(scene.room.size_x_m, scene.room.size_z_m);
    // The AGV 0.1 m off rack A2's −Z face (A2: 8 × 2 m at (0, −12); the AGV's half size
    // 0.6 m), 0.08 m short of its +X end; the one target left north of A2, round that end.
    let agv = Vec2::new(3.92, -12.0 - 1.0 - 0.6 - 0.1);
    obs[at("agv/x")] = agv.x / (size.x / 2.0);
    obs[at("agv/z")] = agv.y / (size.y / 2.0);
    let green = Vec2::new(5.0, 8.0);
    obs[at("target/green/dx")] = (green.x - agv.x) / size.x;
    obs[at("target/green/dz")] = (green.y - agv.y) / size.y;
    obs[at("target/red/collected")] = 1.0;
    obs[at("target/purple/collected")] = 1.0;
    let plan = Some(FloorPlan::of_scene(&scene));
    let expert = ExpertData::demonstrated(obs.clone(), vec![0.0; 5], 5);
    let config = agv_path_frame_config();
    let mut trainer = Trainer::for_layout(config, &names, 5, expert, 1, false, plan).unwrap();
    let plain = trainer.state.norm.derived.path_direction(&obs).unwrap();
    // Towards a point round the corner: north-east, across A2's end.
    assert!(plain[0] > 0.3 && plain[1] > 0.5, "{plain:?}");
    trainer.set_path_guide_in_sight(true).unwrap();
    let seen = trainer.state.norm.derived.path_direction(&obs).unwrap();
    assert!(seen[0] > 0.9, "{seen:?}");
    // Clear of the face, the same direction as ever.
    obs[at("agv/z")] = (agv.y - 1.5) / (size.y / 2.0);
    obs[at("target/green/dz")] = (green.y - agv.y + 1.5) / size.y;
    let in_sight = trainer.state.norm.derived.path_direction(&obs).unwrap();
    trainer.set_path_guide_in_sight(false).unwrap();
    assert_eq!(
        in_sight,
        trainer.state.norm.derived.path_direction(&obs).unwrap()
    );
}
