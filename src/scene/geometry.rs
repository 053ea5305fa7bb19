//! Axis-aligned geometry shared by validation, spawning and pick-up: footprints against
//! racks, spheres against boxes. Pure functions, no Bevy.

use super::Rack;

/// Whether a footprint centred at `xz` with half sizes `half_xz`, grown by `clearance`,
/// overlaps the rack's footprint.
pub fn footprint_hits_rack(xz: [f32; 2], half_xz: [f32; 2], clearance: f32, rack: &Rack) -> bool {
    let (cx, cz) = rack.center_m;
    (xz[0] - cx).abs() < half_xz[0] + clearance + rack.size_m[0] / 2.0
        && (xz[1] - cz).abs() < half_xz[1] + clearance + rack.size_m[2] / 2.0
}

/// Squared distance from `p` to the box `[center - half, center + half]`.
pub fn box_distance_sq(p: [f32; 3], center: [f32; 3], half: [f32; 3]) -> f32 {
    (0..3)
        .map(|i| {
            let d = ((p[i] - center[i]).abs() - half[i]).max(0.0);
            d * d
        })
        .sum()
}

/// The centre and half sizes of a rack's box.
pub fn rack_box(rack: &Rack) -> ([f32; 3], [f32; 3]) {
    let half = [
        rack.size_m[0] / 2.0,
        rack.size_m[1] / 2.0,
        rack.size_m[2] / 2.0,
    ];
    ([rack.center_m.0, half[1], rack.center_m.1], half)
}

/// Whether a sphere overlaps the rack's box.
pub fn sphere_hits_rack(center: [f32; 3], radius: f32, rack: &Rack) -> bool {
    let (c, h) = rack_box(rack);
    box_distance_sq(center, c, h) < radius * radius
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rack() -> Rack {
        Rack {
            name: "r".into(),
            center_m: (0.0, 0.0),
            size_m: [2.0, 3.0, 2.0],
        }
    }

    #[test]
    fn footprints_touching_at_the_clearance_do_not_overlap() {
        assert!(footprint_hits_rack([1.4, 0.0], [0.5, 0.5], 0.0, &rack()));
        assert!(!footprint_hits_rack([1.5, 0.0], [0.5, 0.5], 0.0, &rack()));
        assert!(footprint_hits_rack([1.5, 0.0], [0.5, 0.5], 0.1, &rack()));
    }

    #[test]
    fn sphere_above_a_rack_misses_it() {
        assert!(!sphere_hits_rack([0.0, 3.6, 0.0], 0.5, &rack()));
        assert!(sphere_hits_rack([0.0, 3.4, 0.0], 0.5, &rack()));
    }
}
