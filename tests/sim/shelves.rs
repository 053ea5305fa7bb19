//! Cargo on rack tops (`placement: OnRack("B2")`, `scenes/warehouse-shelves.ron`): where
//! such targets appear, what validation refuses, the floor the AGV goes to beside a rack,
//! and the planner: the tethered rule cannot finish the scene (and says why), the flying
//! one does, by flights.

use super::*;
use agvuav::floor_grid::FloorGrid;

#[test]
fn a_rack_target_appears_anywhere_on_its_rack_top_and_the_floor_ones_as_before() {
    let s = scene("warehouse-shelves.ron");
    let on_racks: Vec<usize> = (0..s.targets.len())
        .filter(|&i| s.targets[i].placement.rack().is_some())
        .collect();
    assert_eq!(on_racks, [1, 2]);
    let mut spread = [f32::INFINITY, f32::NEG_INFINITY];
    for seed in 0..200 {
        let layout = agvuav::scene::spawn::sample_layout(&s, &mut Rng::new(seed)).unwrap();
        for &i in &on_racks {
            let (t, xz) = (&s.targets[i], layout.targets_xz[i]);
            let rack = s.rack_below(t).unwrap();
            let (dx, dz) = (xz[0] - rack.center_m.0, xz[1] - rack.center_m.1);
            assert!(
                dx.abs() <= rack.size_m[0] / 2.0 - t.radius_m,
                "seed {seed}: {dx}"
            );
            assert!(
                dz.abs() <= rack.size_m[2] / 2.0 - t.radius_m,
                "seed {seed}: {dz}"
            );
            assert!(t.height_m - t.radius_m >= rack.size_m[1]);
            if i == 1 {
                spread = [spread[0].min(dx), spread[1].max(dx)];
            }
        }
    }
    // Uniform over the top: 200 draws span most of A2's 7.2 m of free length.
    assert!(spread[0] < -3.0 && spread[1] > 3.0, "{spread:?}");
    // A floor target is drawn as on the free-flight scene, whose layouts it shares.
    let free = scene("warehouse-free.ron");
    for seed in 0..20 {
        let a = agvuav::scene::spawn::sample_layout(&s, &mut Rng::new(seed)).unwrap();
        let b = agvuav::scene::spawn::sample_layout(&free, &mut Rng::new(seed)).unwrap();
        assert_eq!(a.agvs_xz, b.agvs_xz);
        assert_eq!(a.targets_xz[0], b.targets_xz[0]);
    }
}

#[test]
fn a_rack_target_on_a_missing_rack_sunk_into_it_or_out_of_range_is_refused_with_its_line() {
    let line = scene_text("warehouse-shelves.ron")
        .lines()
        .position(|l| l.contains("OnRack(\"A2\")"))
        .unwrap()
        + 1;
    let missing = edited_scene_error("warehouse-shelves.ron", |t| {
        t.replace("OnRack(\"A2\")", "OnRack(\"Z9\")")
    });
    assert_eq!(
        missing,
        format!(
            "edited.ron:{line}: target \"red\" stands on rack \"Z9\", which the scene does not have"
        )
    );
    let sunk = edited_scene_error("warehouse-shelves.ron", |t| {
        t.replace("height_m: 4.45", "height_m: 4.2")
    });
    assert!(
        sunk.starts_with(&format!(
            "edited.ron:{line}: target \"red\" is sunk into rack \"A2\""
        )),
        "{sunk}"
    );
    assert!(sunk.contains("(height_m ≥ 4.40)"), "{sunk}");
    let short = edited_scene_error("warehouse-shelves.ron", |t| {
        t.replace("Free(range_m: 12.0)", "Free(range_m: 1.0)")
    });
    assert!(
        short.contains("target \"red\" is beyond the UAV's range on rack \"A2\""),
        "{short}"
    );
    let wide = edited_scene_error("warehouse-shelves.ron", |t| {
        t.replace(
            "radius_m: 0.4, placement: OnRack(\"A2\")",
            "radius_m: 1.5, placement: OnRack(\"A2\")",
        )
    });
    assert!(wide.contains("wider than the top of rack \"A2\""), "{wide}");
}

#[test]
fn the_agv_goes_to_the_free_floor_nearest_a_rack_target_and_to_a_floor_one_itself() {
    let s = scene("warehouse-shelves.ron");
    let grid = FloorGrid::new(&s);
    let open = Vec2::new(5.0, 6.0);
    assert_eq!(grid.ground_goal(open), Some(open));
    // On A2's top (8 × 2 m at (0, −12)): beside its long side, just clear of it.
    let on_top = Vec2::new(1.0, -12.3);
    let beside = grid.ground_goal(on_top).unwrap();
    let half_agv = s.agv.half_extents_m[2];
    assert!((beside.x - on_top.x).abs() <= 0.25, "{beside}");
    let gap = (beside.y + 12.0).abs() - 1.0 - half_agv;
    assert!(
        (agvuav::floor_grid::HARD_CLEARANCE_M..0.5).contains(&gap),
        "{beside}: {gap} m clear"
    );
    assert!(beside.y < -12.0, "the nearer side: {beside}");
    // Path costs count to there: a path from the open floor ends beside the rack.
    let costs = grid.costs_to(on_top, f32::INFINITY);
    assert!(grid.cost_at(&costs, beside) < 0.3);
    assert!(grid.cost_at(&costs, open).is_finite());
}

#[test]
fn the_tethered_rule_cannot_finish_the_shelves_and_the_planner_says_why() {
    let mut s = scene("warehouse-shelves.ron");
    s.uav.mode = UavMode::Tethered;
    agvuav::scene::validate(&s, "").unwrap_or_else(|(_, e)| panic!("{e}"));
    let why = Planner::cannot_finish(&s).expect("a reason");
    assert!(
        why.contains("target \"red\" stands on rack \"A2\"") && why.contains("tethered UAV"),
        "{why}"
    );
    let run = ExpertRun {
        steps: 100,
        ..keyboard_run(100)
    };
    let err = run_expert(Arc::new(s), run, 0, None, false, None).unwrap_err();
    assert_eq!(err.to_string(), why);
    assert_eq!(
        Planner::cannot_finish(&scene("warehouse-shelves.ron")),
        None
    );
    assert_eq!(Planner::cannot_finish(&scene("warehouse.ron")), None);
}

#[test]
fn the_flying_planner_finishes_the_shelves_by_one_flight_to_both_rack_targets_without_a_collision()
{
    let (lengths, flights) =
        planner_finishes_without_a_collision("warehouse-shelves.ron", FlightObjective::Return, 4);
    // The floor target first, then both rack targets in one flight (the order's final
    // chain), which ends the episode: one take-off an episode.
    assert_eq!(flights, 4, "one flight an episode for both rack targets");
    assert!(lengths.iter().all(|&n| n < 6_000), "{lengths:?}");
}

#[test]
fn the_planner_at_the_keys_flies_to_the_rack_tops() {
    let s = Arc::new(scene("warehouse-shelves.ron"));
    let stats = run_expert(s, keyboard_run(6_000), 0, None, false, None).unwrap();
    assert!(stats.finished_episodes >= 2, "{stats:?}");
    assert_eq!(stats.completed_episodes, stats.finished_episodes);
    assert_eq!(stats.collisions, 0);
}

#[test]
fn demo_starts_may_end_their_window_at_the_demos_dockings_too() {
    // The wall floor's demo docks between its two flights; the shelves' flies once.
    let wall = scene("warehouse-wall.ron");
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("demos/keyboard-warehouse-wall.ron");
    let layout = ObsLayout::for_scene(&wall);
    let load = |dockings| {
        agvuav::train::load_demo_starts(std::slice::from_ref(&demo), &layout, None, dockings)
            .unwrap()
    };
    let (pickups, events) = (load(false), load(true));
    assert_eq!(pickups.points(), events.points());
    // Each of the 8 finished layouts flies out and back once (a docking) before its
    // second flight.
    assert!(
        events.anchors() >= pickups.anchors() + 8,
        "{} vs {}",
        events.anchors(),
        pickups.anchors()
    );
    let tethered = ObsLayout::for_scene(&scene("warehouse.ron"));
    let kb = Path::new(env!("CARGO_MANIFEST_DIR")).join("demos/keyboard-warehouse.ron");
    let err = agvuav::train::load_demo_starts(&[kb], &tethered, None, true).unwrap_err();
    assert!(
        err.contains("anchor_dockings") && err.contains("Free"),
        "{err}"
    );
}
