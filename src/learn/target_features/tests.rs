//! The target features' tests: the offsets' directions and log distances, the other
//! coalitions' directions, `rack_targets_last`'s order, the path direction, the flight
//! guide's entries.

use super::*;

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|n| n.to_string()).collect()
}

#[test]
fn coalition_directions_are_the_other_agvs_direction_and_log_distance() {
    let names = names(&[
        "target/red/dx",
        "target/red/dz",
        "target/red/collected",
        "coalition/+1/dx",
        "coalition/+1/dz",
    ]);
    let config = TrainConfig {
        target_directions: true,
        coalition_directions: true,
        ..TrainConfig::default()
    };
    let features = TargetFeatures::for_config(&config, &names, None).unwrap();
    assert_eq!(features.others, [(3, 4)]);
    assert_eq!(features.len(), 6);
    let mut out = Vec::new();
    features.append(&[0.0, 0.0, 1.0, -0.03, 0.04], &mut out);
    let want = [0.0, 0.0, 0.0, -0.6, 0.8, (0.05f32 + 1e-3).ln()];
    for (got, want) in out.iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "{out:?}");
    }
    let one: Vec<String> = names[..3].to_vec();
    let err = TargetFeatures::for_config(&config, &one, None).unwrap_err();
    assert!(err.contains("several coalitions"), "{err}");
}

/// A 40 × 40 m floor with one rack, `size` (X, height, Z) centred at `center`.
fn floor_with_rack(center: (f32, f32), size: [f32; 3]) -> FloorPlan {
    FloorPlan {
        size_x_m: 40.0,
        size_z_m: 40.0,
        agv_half_m: (0.6, 0.6),
        racks: vec![crate::scene::Rack {
            name: "A".into(),
            center_m: center,
            size_m: size,
        }],
        uav_range_m: None,
        agv_motion: None,
    }
}

#[test]
fn with_rack_targets_last_the_floor_targets_come_first_and_then_the_racks() {
    let names = names(&[
        "agv/x",
        "agv/z",
        "target/green/dx",
        "target/green/dz",
        "target/green/dy",
        "target/green/collected",
        "target/red/dx",
        "target/red/dz",
        "target/red/dy",
        "target/red/collected",
    ]);
    let config = TrainConfig {
        target_directions: true,
        next_target: true,
        path_guide: true,
        rack_targets_last: true,
        ..TrainConfig::default()
    };
    // A 4 × 2 m rack at (5, 0) on a 40 × 40 m floor; the AGV at the middle.
    let plan = floor_with_rack((5.0, 0.0), [4.0, 4.0, 2.0]);
    let last = TargetFeatures::for_config(&config, &names, Some(plan.clone())).unwrap();
    let nearest = TargetFeatures::for_config(
        &TrainConfig {
            rack_targets_last: false,
            ..config.clone()
        },
        &names,
        Some(plan.clone()),
    )
    .unwrap();
    // Green on the floor 10 m along −X, red on the rack's top 5 m along +X.
    let raw = [0.0, 0.0, -0.25, 0.0, 0.0, 0.0, 0.125, 0.0, 0.1, 0.0];
    let next = |f: &TargetFeatures, raw: &[f32]| {
        let mut out = Vec::new();
        f.append(raw, &mut out);
        // After the two targets' three: the next target's direction; then after its
        // log distance and dy, the path guide's direction.
        (out[6], out[10])
    };
    assert!(last.over_a_rack(&raw, &last.targets[1]));
    assert!(!last.over_a_rack(&raw, &last.targets[0]));
    let (to_next, guide) = next(&last, &raw);
    assert_eq!(to_next, -1.0, "green first");
    assert!(guide < -0.5, "the path guide leads to green: {guide}");
    assert_eq!(
        next(&nearest, &raw).0,
        1.0,
        "the nearest, red, without the option"
    );
    // Green collected: red is next.
    let mut done = raw;
    done[5] = 1.0;
    assert_eq!(next(&last, &done).0, 1.0);
    // It reads the racks from the path guide's plan: refused without it.
    let unguided = TrainConfig {
        path_guide: false,
        ..config
    };
    let err = TargetFeatures::for_config(&unguided, &names, Some(plan)).unwrap_err();
    assert!(err.contains("path_guide"), "{err}");
}

#[test]
fn the_path_direction_is_the_path_guides_features_direction() {
    let names = names(&[
        "agv/x",
        "agv/z",
        "target/green/dx",
        "target/green/dz",
        "target/green/dy",
        "target/green/collected",
    ]);
    let config = TrainConfig {
        target_directions: true,
        next_target: true,
        path_guide: true,
        ..TrainConfig::default()
    };
    // A 2 × 6 m rack at (3, 0) on a 40 × 40 m floor, between the AGV at the middle and
    // green 10 m along +X: the path leaves sideways, not straight at green.
    let plan = floor_with_rack((3.0, 0.0), [2.0, 4.0, 6.0]);
    let features = TargetFeatures::for_config(&config, &names, Some(plan)).unwrap();
    let raw = [0.0, 0.0, 0.25, 0.0, 0.0, 0.0];
    let mut out = Vec::new();
    features.append(&raw, &mut out);
    // After green's three and the next target's four: the path guide's direction.
    let dir = features.path_direction(&raw).unwrap();
    assert_eq!(dir, [out[7], out[8]]);
    assert!(
        dir[1].abs() > 0.3,
        "around the rack, not through it: {dir:?}"
    );
    // Green collected: nothing to lead to, no direction.
    let done = [0.0, 0.0, 0.25, 0.0, 0.0, 1.0];
    assert_eq!(features.path_direction(&done), Some([0.0, 0.0]));
    // Without the path guide there is none.
    let unguided = TargetFeatures::for_config(
        &TrainConfig {
            path_guide: false,
            ..config
        },
        &names,
        None,
    )
    .unwrap();
    assert_eq!(unguided.path_direction(&raw), None);
}

#[test]
fn the_flight_guide_sees_the_next_target_and_the_agv_from_the_uav() {
    let names = names(&[
        "uav/dx",
        "uav/dz",
        "target/red/dx",
        "target/red/dz",
        "target/red/dy",
        "target/red/collected",
    ]);
    let config = TrainConfig {
        target_directions: true,
        next_target: true,
        flight_guide: true,
        ..TrainConfig::default()
    };
    let plan = FloorPlan {
        size_x_m: 50.0,
        size_z_m: 40.0,
        agv_half_m: (0.6, 0.6),
        racks: Vec::new(),
        uav_range_m: Some(12.0),
        agv_motion: None,
    };
    let features = TargetFeatures::for_config(&config, &names, Some(plan.clone())).unwrap();
    assert_eq!(features.len(), 3 + 4 + 6);
    // The UAV 6 m along +X of its AGV (0.5 of its 12 m range); the target 10 m along
    // +X and 4 m along −Z of the AGV: from the UAV 4 m along +X, 4 m along −Z.
    let raw = [0.5, 0.0, 10.0 / 50.0, -4.0 / 40.0, 0.1, 0.0];
    let mut out = Vec::new();
    features.append(&raw, &mut out);
    let r = (0.08f32 * 0.08 + 0.1 * 0.1).sqrt();
    let target = [0.08 / r, -0.1 / r, (r + 1e-3).ln()];
    let home = [-1.0, 0.0, (0.12f32 + 1e-3).ln()];
    for (got, want) in out[7..].iter().zip(target.iter().chain(&home)) {
        assert!((got - want).abs() < 1e-5, "{:?}", &out[7..]);
    }
    let [to_target, to_home] = features.flight_directions(&raw).unwrap();
    assert_eq!(to_target, [out[7], out[8]]);
    assert_eq!(to_home, [-1.0, 0.0]);
    // With the goal frame held in range: the target 10.8 m from the AGV counts; 13 m
    // along +X it does not (no target direction), and the features stay as they were.
    let in_range = TargetFeatures::for_config(
        &TrainConfig {
            uav_goal_frame_in_range: true,
            ..config.clone()
        },
        &names,
        Some(plan.clone()),
    )
    .unwrap();
    assert_eq!(
        in_range.flight_directions(&raw),
        features.flight_directions(&raw)
    );
    let far = [0.5, 0.0, 13.0 / 50.0, 0.0, 0.1, 0.0];
    let [none, home] = in_range.flight_directions(&far).unwrap();
    assert_eq!(none, [0.0, 0.0]);
    assert_eq!(home, [-1.0, 0.0]);
    assert_eq!(features.flight_directions(&far).unwrap()[0], [1.0, 0.0]);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    in_range.append(&far, &mut a);
    features.append(&far, &mut b);
    assert_eq!(a, b);
    // A trainer built to load it takes the scale from the checkpoint.
    let mut acting = TargetFeatures::for_config(&config, &names, None).unwrap();
    assert_ne!(acting, features);
    acting.adopt_plan(&features);
    assert_eq!(acting, features);
    // Tethered, or without next_target, it is refused with the reason.
    let tethered = FloorPlan {
        uav_range_m: None,
        agv_motion: None,
        ..plan
    };
    let err = TargetFeatures::for_config(&config, &names, Some(tethered)).unwrap_err();
    assert!(err.contains("tethered"), "{err}");
    let alone = TrainConfig {
        next_target: false,
        ..config
    };
    let err = TargetFeatures::for_config(&alone, &names, None).unwrap_err();
    assert_eq!(err, "flight_guide adds to next_target: set both");
}

#[test]
fn target_features_are_the_offsets_direction_and_log_distance() {
    let names = names(&[
        "agv/x",
        "target/red/dx",
        "target/red/dz",
        "target/red/dy",
        "target/red/collected",
        "target/blue/dx",
        "target/blue/dz",
        "target/blue/dy",
        "target/blue/collected",
    ]);
    let features = TargetFeatures::for_names(&names).unwrap();
    assert_eq!(features.len(), 6);
    // red 3-4-5 away over the floor's size; blue collected.
    let raw = [0.5, 0.03, -0.04, 0.2, 0.0, 0.4, 0.1, 0.3, 1.0];
    let mut out = Vec::new();
    features.append(&raw, &mut out);
    let want = [0.6, -0.8, (0.05f32 + 1e-3).ln(), 0.0, 0.0, 0.0];
    for (got, want) in out.iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "{out:?} against {want:?}");
    }
    // Right under a target: no direction, the smallest distance.
    let mut under = Vec::new();
    features.append(&[0.5, 0.0, 0.0, 0.2, 0.0, 0.4, 0.1, 0.3, 1.0], &mut under);
    assert_eq!(&under[..3], &[0.0, 0.0, 1e-3f32.ln()]);
    // With next_target, the nearest uncollected target follows with its dy: red here.
    let mut next = features.clone();
    next.read_heights(&names);
    let mut with_next = Vec::new();
    next.append(&raw, &mut with_next);
    assert_eq!(next.len(), 10);
    assert_eq!(&with_next[..6], &out[..]);
    let near = |got: &[f32], want: &[f32]| got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-6);
    let want_red = [0.6, -0.8, (0.05f32 + 1e-3).ln(), 0.2];
    assert!(near(&with_next[6..], &want_red), "{with_next:?}");
    // Both uncollected: blue is nearer.
    let near_blue = [0.5, 0.03, -0.04, 0.2, 0.0, 0.01, 0.0, 0.3, 0.0];
    let mut both = Vec::new();
    next.append(&near_blue, &mut both);
    let want_blue = [1.0, 0.0, (0.01f32 + 1e-3).ln(), 0.3];
    assert!(near(&both[6..], &want_blue), "{both:?}");
    // All collected: zeros.
    let mut none = Vec::new();
    next.append(&[0.5, 0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.3, 1.0], &mut none);
    assert_eq!(&none[6..], &[0.0; 4]);
    // With fine_height, red's dy 0.2 once more as sign · ln(1 + 20) after its four.
    let mut fine = next.clone();
    fine.fine_height = true;
    let mut with_fine = Vec::new();
    fine.append(&raw, &mut with_fine);
    assert_eq!(fine.len(), 11);
    assert!(near(&with_fine[6..10], &want_red), "{with_fine:?}");
    assert!((with_fine[10] - 21f32.ln()).abs() < 1e-5, "{with_fine:?}");
    assert!((TargetFeatures::fine_height(-0.01) + 2f32.ln()).abs() < 1e-6);
    assert_eq!(TargetFeatures::fine_height(0.0), 0.0);
    // A layout without targets, or with a target's entry missing, is refused.
    assert!(TargetFeatures::for_names(&names[..1]).is_err());
    assert!(TargetFeatures::for_names(&names[..3]).is_err());
}
