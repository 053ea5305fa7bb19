//! Which targets a coalition counts as its own where several share the floor
//! (`claimed_targets`, `claims_one_each`), and what one with none left to it reads
//! (`idle_parks`, `idle_path_guide`, `idle_guide_spares_others`), and in which turn the
//! targets count (`rack_targets_last`): the rules [`TargetFeatures`] applies to its next
//! target and its path guide.

use super::target_features::{TargetEntries, TargetFeatures};
use bevy::math::Vec2;

/// Squared distance from the other AGV at offset `(ox, oz)` to a target at `(x, z)`.
fn squared_distance(ox: f32, oz: f32, x: f32, z: f32) -> f32 {
    (x - ox).powi(2) + (z - oz).powi(2)
}

impl TargetFeatures {
    /// Whether target `t` counts for the next target and the path guide: always, but with
    /// `claimed`, where no other coalition's AGV stands nearer to it than this one (with
    /// `one_each`: no other coalition whose nearest target it is).
    pub(super) fn is_claimed(&self, raw: &[f32], t: &TargetEntries) -> bool {
        if !self.claimed {
            return true;
        }
        let (dx, dz) = (raw[t.dx], raw[t.dz]);
        let mine = dx * dx + dz * dz;
        self.others.iter().all(|&(ox, oz)| {
            let theirs = squared_distance(raw[ox], raw[oz], dx, dz);
            // Nearer to them than to this AGV: theirs unless (`one_each`) another target
            // left is nearer still to them.
            theirs >= mine || (self.one_each && !self.is_nearest_to(raw, (ox, oz), t))
        })
    }

    /// Whether no uncollected target stands nearer than `t` to the other AGV whose offset
    /// sits at entries `(ox, oz)`.
    fn is_nearest_to(&self, raw: &[f32], (ox, oz): (usize, usize), t: &TargetEntries) -> bool {
        let (ox, oz) = (raw[ox], raw[oz]);
        let theirs = squared_distance(ox, oz, raw[t.dx], raw[t.dz]);
        !self.targets.iter().any(|u| {
            raw[u.collected] <= 0.5 && squared_distance(ox, oz, raw[u.dx], raw[u.dz]) < theirs
        })
    }

    /// Whether the path guide counts uncollected target `t`, for a coalition that is `idle`
    /// (no target left to it): a claimed one; when idle with `idle_path`, any, but with
    /// `idle_spares_others` none that is another coalition's nearest.
    pub(super) fn guide_counts(&self, raw: &[f32], t: &TargetEntries, idle: bool) -> bool {
        if !(idle && self.idle_path) {
            return self.is_claimed(raw, t);
        }
        !self.idle_spares_others || !self.others.iter().any(|&o| self.is_nearest_to(raw, o, t))
    }

    /// Whether, with `idle_spares_others`, a coalition that is `idle` while targets are
    /// left (`any_left`) spares each of them (each is another coalition's nearest), so its
    /// path guide reads as arrived where it stands.
    pub(super) fn spares_every_target_left(&self, raw: &[f32], idle: bool, any_left: bool) -> bool {
        self.idle_spares_others
            && idle
            && any_left
            && !self
                .targets
                .iter()
                .any(|t| raw[t.collected] <= 0.5 && self.guide_counts(raw, t, true))
    }

    /// With `rack_targets_last`: whether an uncollected target stands on free floor.
    pub(super) fn floor_targets_left(&self, raw: &[f32]) -> bool {
        self.rack_targets_last
            && self
                .targets
                .iter()
                .any(|t| raw[t.collected] <= 0.5 && !self.over_a_rack(raw, t))
    }

    /// Whether target `t` is counted now: all are, except those over a rack's top while
    /// `floor_first` (a floor target is left, with `rack_targets_last`).
    pub(super) fn in_turn(&self, raw: &[f32], t: &TargetEntries, floor_first: bool) -> bool {
        !floor_first || !self.over_a_rack(raw, t)
    }

    /// Whether target `t` stands over a rack's footprint (the path guide's plan).
    pub(super) fn over_a_rack(&self, raw: &[f32], t: &TargetEntries) -> bool {
        self.path
            .as_ref()
            .is_some_and(|guide| guide.over_a_rack(raw, Vec2::new(raw[t.dx], raw[t.dz])))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::config::TrainConfig;

    /// Each target's `dx`, `dz`, `dy` and `collected`, then the other coalition's offset.
    fn claim_entries(targets: &[&str]) -> Vec<String> {
        let mut entries: Vec<String> = targets
            .iter()
            .flat_map(|t| ["dx", "dz", "dy", "collected"].map(|e| format!("target/{t}/{e}")))
            .collect();
        entries.extend(["coalition/+1/dx", "coalition/+1/dz"].map(String::from));
        entries
    }

    /// The features `claimed_targets` needs, and it.
    fn claims() -> TrainConfig {
        TrainConfig {
            target_directions: true,
            next_target: true,
            coalition_directions: true,
            claimed_targets: true,
            ..TrainConfig::default()
        }
    }

    #[test]
    fn claimed_targets_lead_only_to_a_target_no_other_agv_stands_nearer_to() {
        let names = claim_entries(&["red", "blue"]);
        let config = claims();
        let features = TargetFeatures::for_config(&config, &names, None).unwrap();
        assert!(features.claimed);
        // Red 0.1 east of this AGV, blue 0.2 west; the other AGV 0.12 east, 0.02 from red.
        let raw = [0.1, 0.0, 0.3, 0.0, -0.2, 0.0, 0.0, 0.0, 0.12, 0.0];
        let next = |raw: &[f32]| {
            let mut out = Vec::new();
            features.append(raw, &mut out);
            // After the two targets' three features each: the next target's four.
            out[6..10].to_vec()
        };
        // Blue is the nearer one left to this AGV, though red is nearer in all.
        let want = [-1.0, 0.0, (0.2f32 + 1e-3).ln(), 0.0];
        for (got, want) in next(&raw).iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{:?}", next(&raw));
        }
        // Blue collected: red is the other AGV's, so no next target at all.
        let mut only_red = raw;
        only_red[7] = 1.0;
        (only_red[4], only_red[5]) = (0.0, 0.0);
        assert_eq!(next(&only_red), [0.0; 4]);
        // The other AGV farther from red than this one: red is this one's again.
        only_red[8] = 0.25;
        assert_eq!(next(&only_red)[0], 1.0);
        // Without the other coalitions' directions there is nothing to compare with.
        let alone = TrainConfig {
            coalition_directions: false,
            ..config
        };
        let err = TargetFeatures::for_config(&alone, &names, None).unwrap_err();
        assert!(err.contains("coalition_directions"), "{err}");
    }

    #[test]
    fn with_one_claim_each_another_coalition_claims_only_its_nearest_target() {
        let names = claim_entries(&["red", "blue"]);
        let config = TrainConfig {
            claims_one_each: true,
            ..claims()
        };
        let features = TargetFeatures::for_config(&config, &names, None).unwrap();
        // Two targets' three features, the next target's four, the flag, the other's three.
        assert_eq!(features.len(), 6 + 4 + 1 + 3);
        let next = |raw: &[f32]| {
            let mut out = Vec::new();
            features.append(raw, &mut out);
            out[6..11].to_vec()
        };
        // Red 0.12 east, blue 0.3 east; the other AGV 0.2 east: nearer to both (0.08 from
        // red, 0.1 from blue), red its nearest.
        let raw = [0.12, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.2, 0.0];
        // The rule of `claimed_targets` alone leaves this AGV nothing; one claim each
        // leaves it blue, and the flag reads 0.
        let want = [1.0, 0.0, (0.3f32 + 1e-3).ln(), 0.0, 0.0];
        for (got, want) in next(&raw).iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{:?}", next(&raw));
        }
        // Red collected: blue is now the other's nearest, so none is left to this one.
        let mut only_blue = raw;
        only_blue[3] = 1.0;
        (only_blue[0], only_blue[1]) = (0.0, 0.0);
        assert_eq!(next(&only_blue), [0.0, 0.0, 0.0, 0.0, 1.0]);
        // Without claimed_targets the rule has nothing to change.
        let alone = TrainConfig {
            claimed_targets: false,
            ..config
        };
        let err = TargetFeatures::for_config(&alone, &names, None).unwrap_err();
        assert!(err.contains("claims_one_each"), "{err}");
    }

    #[test]
    fn a_coalition_with_no_target_left_to_it_reads_as_arrived_with_idle_parks() {
        let names = claim_entries(&["red"]);
        let config = TrainConfig {
            idle_parks: true,
            ..claims()
        };
        let features = TargetFeatures::for_config(&config, &names, None).unwrap();
        assert_eq!(features.len(), 3 + 4 + 3);
        let next = |raw: &[f32]| {
            let mut out = Vec::new();
            features.append(raw, &mut out);
            out[3..7].to_vec()
        };
        // Red 0.3 east, the other AGV 0.25 east: red is the other's. Parked: a target under
        // this AGV, log distance ln(0 + 10⁻³), no height offset.
        let raw = [0.3, 0.0, 0.2, 0.0, 0.25, 0.0];
        assert_eq!(next(&raw), [0.0, 0.0, 1e-3f32.ln(), 0.0]);
        // The other AGV farther: red is this one's.
        let mine = [0.3, 0.0, 0.2, 0.0, 0.7, 0.0];
        assert_eq!(next(&mine)[0], 1.0);
        // Every target collected: "none", as without idle_parks.
        let done = [0.0, 0.0, 0.0, 1.0, 0.25, 0.0];
        assert_eq!(next(&done), [0.0; 4]);
        let err = TargetFeatures::for_config(
            &TrainConfig {
                claimed_targets: false,
                ..config
            },
            &names,
            None,
        )
        .unwrap_err();
        assert!(err.contains("idle_parks"), "{err}");
    }

    #[test]
    fn with_no_target_left_the_path_guide_reads_none_arrived_or_leads_on_as_asked() {
        let scene = crate::scene::Scene::load(std::path::Path::new("scenes/small.ron")).unwrap();
        let mut entries = vec!["agv/x".to_string(), "agv/z".to_string()];
        entries.extend(claim_entries(&["red"]));
        let base = TrainConfig {
            path_guide: true,
            ..claims()
        };
        // The path guide's three, after the target's three and the next target's four.
        let guide_of = |config: &TrainConfig, raw: &[f32]| {
            let plan = crate::floor_grid::FloorPlan::of_scene(&scene);
            let features = TargetFeatures::for_config(config, &entries, Some(plan)).unwrap();
            let mut out = Vec::new();
            features.append(raw, &mut out);
            out[7..10].to_vec()
        };
        // The AGV at the middle, red a fifth of the floor east, the other AGV nearer to it.
        let raw = [0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.15, 0.0];
        assert_eq!(guide_of(&base, &raw), [0.0; 3]);
        let parks = TrainConfig {
            idle_parks: true,
            ..base.clone()
        };
        assert_eq!(guide_of(&parks, &raw), [0.0, 0.0, 0.01f32.ln()]);
        let leads = TrainConfig {
            idle_path_guide: true,
            ..base.clone()
        };
        let led = guide_of(&leads, &raw);
        assert!(led[0] > 0.9 && led[2] > 0.0, "{led:?}");
        let unguided = TrainConfig {
            path_guide: false,
            ..leads
        };
        let err = TargetFeatures::for_config(&unguided, &entries, None).unwrap_err();
        assert!(err.contains("idle_path_guide"), "{err}");
    }

    #[test]
    fn sparing_others_the_idle_guide_leads_to_a_target_no_other_coalition_makes_for() {
        let scene = crate::scene::Scene::load(std::path::Path::new("scenes/small.ron")).unwrap();
        let mut entries = vec!["agv/x".to_string(), "agv/z".to_string()];
        entries.extend(claim_entries(&["red", "blue"]));
        let leads = TrainConfig {
            path_guide: true,
            idle_path_guide: true,
            ..claims()
        };
        let spares = TrainConfig {
            idle_guide_spares_others: true,
            ..leads.clone()
        };
        // The path guide's three, after two targets' three and the next target's four.
        let guide_of = |config: &TrainConfig, raw: &[f32]| {
            let plan = crate::floor_grid::FloorPlan::of_scene(&scene);
            let features = TargetFeatures::for_config(config, &entries, Some(plan)).unwrap();
            let mut out = Vec::new();
            features.append(raw, &mut out);
            out[10..13].to_vec()
        };
        // The AGV at the middle; red 0.15 east, blue 0.2 north; the other AGV at (0.14,
        // 0.1): 0.10 from red, its nearest, and 0.17 from blue, nearer to both than this AGV.
        let raw = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.14, 0.1];
        let to_red = guide_of(&leads, &raw);
        assert!(to_red[0] > 0.9, "{to_red:?}");
        // Sparing the other its red: led as if blue were the only target left.
        let mut blue_only = raw;
        blue_only[5] = 1.0;
        (blue_only[2], blue_only[3]) = (0.0, 0.0);
        let to_blue = guide_of(&leads, &blue_only);
        assert_ne!(to_blue, to_red);
        assert_eq!(guide_of(&spares, &raw), to_blue);
        // Blue alone is then the other's nearest: arrived, where idle_path_guide leads on.
        assert_eq!(guide_of(&spares, &blue_only), [0.0, 0.0, 0.01f32.ln()]);
        // The next target reads "none" throughout, as with idle_path_guide alone.
        let plan = crate::floor_grid::FloorPlan::of_scene(&scene);
        let features = TargetFeatures::for_config(&spares, &entries, Some(plan)).unwrap();
        let mut out = Vec::new();
        features.append(&raw, &mut out);
        assert_eq!(out[6..10], [0.0; 4]);
        let alone = TrainConfig {
            idle_path_guide: false,
            ..spares
        };
        let err = TargetFeatures::for_config(&alone, &entries, None).unwrap_err();
        assert!(err.contains("idle_guide_spares_others"), "{err}");
    }
}
