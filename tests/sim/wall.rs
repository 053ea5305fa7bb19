//! A floor where flight pays (`scenes/warehouse-wall.ron`): placements within an area
//! (`InArea`), what validation refuses about them, and the planner, which flies over the
//! wall and beats the drive round through the gap.

use super::*;

#[test]
fn area_placements_draw_inside_their_areas_and_bad_areas_are_refused_with_their_line() {
    let s = scene("warehouse-wall.ron");
    let inside = |xz: [f32; 2], area: agvuav::scene::Area| {
        (area.x_m.0..=area.x_m.1).contains(&xz[0]) && (area.z_m.0..=area.z_m.1).contains(&xz[1])
    };
    let agv_area = s.spawn.agv.area().unwrap();
    let mut spread = [f32::INFINITY, f32::NEG_INFINITY];
    for seed in 0..200 {
        let layout = agvuav::scene::spawn::sample_layout(&s, &mut Rng::new(seed)).unwrap();
        assert!(inside(layout.agvs_xz[0], agv_area), "seed {seed}");
        for (t, xz) in s.targets.iter().zip(&layout.targets_xz) {
            assert!(
                inside(*xz, t.placement.area().unwrap()),
                "seed {seed}: {}",
                t.name
            );
        }
        spread = [
            spread[0].min(layout.agvs_xz[0][0]),
            spread[1].max(layout.agvs_xz[0][0]),
        ];
    }
    // Uniform over the area: 200 draws span most of its 18 m.
    assert!(spread[0] < -36.0 && spread[1] > -22.0, "{spread:?}");
    // A target's area drawn back to front, and the AGV's off the floor.
    let line = |needle: &str| {
        scene_text("warehouse-wall.ron")
            .lines()
            .position(|l| l.contains(needle))
            .unwrap()
            + 1
    };
    let backwards = edited_scene_error("warehouse-wall.ron", |t| {
        t.replace(
            "placement: InArea(x_m: (-38.0, -20.0), z_m: (1.0, 8.0))),\n        (name: \"purple\"",
            "placement: InArea(x_m: (-20.0, -38.0), z_m: (1.0, 8.0))),\n        (name: \"purple\"",
        )
    });
    assert!(
        backwards.starts_with(&format!("edited.ron:{}: ", line("name: \"red\"")))
            && backwards.contains("target \"red\"'s area x_m is (-20, -38)"),
        "{backwards}"
    );
    let outside = edited_scene_error("warehouse-wall.ron", |t| {
        t.replace(
            "agv: InArea(x_m: (-38.0, -20.0), z_m: (-12.0, -1.0))",
            "agv: InArea(x_m: (50.0, 60.0), z_m: (-12.0, -1.0))",
        )
    });
    assert!(
        outside.contains("the AGV's area") && outside.contains("lies outside the room"),
        "{outside}"
    );
}

#[test]
fn the_planner_flies_over_the_wall_and_beats_the_drive_round() {
    let free = scene("warehouse-wall.ron");
    let mut tethered = free.clone();
    tethered.uav.mode = UavMode::Tethered;
    let (free_steps, flights, _) =
        planner_runs_without_a_collision(free, FlightObjective::Return, 2);
    let (tethered_steps, _, flew) =
        planner_runs_without_a_collision(tethered, FlightObjective::Return, 2);
    assert!(!flew);
    assert!(flights >= 2, "{flights} flights in 2 episodes");
    for (f, t) in free_steps.iter().zip(&tethered_steps) {
        assert!(
            f < t,
            "free {free_steps:?} steps, tethered {tethered_steps:?}"
        );
    }
}
