//! How a config picks out observation and action entries: the observations it hides
//! (names and `*` patterns), the policy's initial standard deviation per action entry and
//! the demo rows the BC auxiliary reads.

use crate::learn::bc::airborne_rows;
use crate::learn::config::TrainConfig;
use crate::learn::envs::ExpertData;

/// With `bc.auxiliary_airborne_only`, the demo rows whose UAV is airborne (`None`: the
/// auxiliary reads every row); an error where the layout has no `uav/airborne` entry or
/// the demos never lift the UAV.
pub(super) fn bc_auxiliary_rows(
    config: &TrainConfig,
    names: &[String],
    expert: &ExpertData,
) -> Result<Option<Vec<usize>>, String> {
    if !config.bc.auxiliary_airborne_only {
        return Ok(None);
    }
    let airborne = names
        .iter()
        .position(|n| n == "uav/airborne")
        .ok_or("bc.auxiliary_airborne_only reads uav/airborne, which this layout lacks")?;
    let rows = airborne_rows(&expert.obs, names.len(), airborne);
    if rows.is_empty() {
        return Err(
            "bc.auxiliary_airborne_only: no demo row has the UAV airborne, so the BC \
             auxiliary would read nothing"
                .into(),
        );
    }
    Ok(Some(rows))
}

/// The policy's initial standard deviation of each of its `k` action entries:
/// `initial_std_by_entry` where given (one per entry), else `initial_std` for all.
pub(super) fn initial_stds(config: &TrainConfig, k: usize) -> Result<Vec<f32>, String> {
    match config.initial_std_by_entry.len() {
        0 => Ok(vec![config.initial_std; k]),
        n if n == k => Ok(config.initial_std_by_entry.clone()),
        n => Err(format!(
            "initial_std_by_entry gives {n} standard deviations; this scene's action has {k} entries"
        )),
    }
}

/// The indices of the entries `hidden` names among `names`: a name, or a pattern where
/// `*` stands for any run of characters (`"uav/ray/*"`: every UAV ray entry;
/// `"agv/ray/*/rack"`: the AGV rays' rack tags). A pattern that matches nothing is an
/// error, so a typo never leaves an entry visible.
pub(super) fn hidden_entries(hidden: &[String], names: &[String]) -> Result<Vec<usize>, String> {
    let mut entries = Vec::new();
    for pattern in hidden {
        let matched: Vec<usize> = (0..names.len())
            .filter(|&i| glob_matches(pattern, &names[i]))
            .collect();
        if matched.is_empty() {
            return Err(format!(
                "hidden_observations names {pattern:?}, which is not an observation entry"
            ));
        }
        entries.extend(matched);
    }
    entries.sort_unstable();
    entries.dedup();
    Ok(entries)
}

/// Whether `name` matches `pattern`, `*` matching any run of characters.
fn glob_matches(pattern: &str, name: &str) -> bool {
    let mut parts = pattern.split('*');
    let first = parts.next().unwrap_or("");
    let Some(mut rest) = name.strip_prefix(first) else {
        return false;
    };
    let middle: Vec<&str> = parts.collect();
    let Some((last, between)) = middle.split_last() else {
        return rest.is_empty(); // no `*`: the whole name
    };
    for part in between {
        match rest.find(part) {
            Some(at) => rest = &rest[at + part.len()..],
            None => return false,
        }
    }
    rest.ends_with(last)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::config::Model;

    #[test]
    fn hidden_observations_take_names_and_prefixes() {
        let names: Vec<String> = ["agv/x", "agv/ray/00/rack", "agv/ray/01/rack", "uav/lift"]
            .iter()
            .map(|n| n.to_string())
            .collect();
        let hide = |patterns: &[&str]| {
            let patterns: Vec<String> = patterns.iter().map(|p| p.to_string()).collect();
            hidden_entries(&patterns, &names)
        };
        assert_eq!(hide(&["agv/ray/*"]).unwrap(), vec![1, 2]);
        assert_eq!(hide(&["uav/lift", "agv/ray/01/rack"]).unwrap(), vec![2, 3]);
        assert_eq!(hide(&["agv/*", "agv/x"]).unwrap(), vec![0, 1, 2]);
        assert_eq!(hide(&["agv/ray/*/rack"]).unwrap(), vec![1, 2]);
        assert_eq!(hide(&["*/01/*"]).unwrap(), vec![2]);
        assert_eq!(hide(&["*"]).unwrap(), vec![0, 1, 2, 3]);
        for typo in ["agv/rays/*", "uav/lft", "agv/ray/*/wall", "agv/x*x"] {
            let err = hide(&[typo]).unwrap_err();
            assert!(err.contains(typo), "{err}");
        }
    }

    #[test]
    fn the_bc_auxiliary_reads_the_airborne_rows_only_when_asked() {
        let names: Vec<String> = ["agv/x", "uav/airborne"].map(String::from).to_vec();
        let expert = |flags: [f32; 3]| {
            let obs = flags.iter().flat_map(|&f| [0.1, f]).collect();
            ExpertData::demonstrated(obs, vec![0.0; 3], 1)
        };
        let mut config = TrainConfig::for_model(Model::PpoCmaGail);
        let flying = expert([0.0, 1.0, 1.0]);
        assert_eq!(bc_auxiliary_rows(&config, &names, &flying).unwrap(), None);
        config.bc.auxiliary_airborne_only = true;
        assert_eq!(
            bc_auxiliary_rows(&config, &names, &flying).unwrap(),
            Some(vec![1, 2])
        );
        let grounded = bc_auxiliary_rows(&config, &names, &expert([0.0; 3])).unwrap_err();
        assert!(grounded.contains("no demo row"), "{grounded}");
        let lacking = bc_auxiliary_rows(&config, &names[..1], &expert([1.0; 3])).unwrap_err();
        assert!(lacking.contains("uav/airborne"), "{lacking}");
    }

    #[test]
    fn the_initial_std_may_be_set_per_action_entry_and_must_match_the_action() {
        let mut config = TrainConfig::for_model(Model::PpoCma);
        config.initial_std = 0.3;
        assert_eq!(initial_stds(&config, 3).unwrap(), vec![0.3; 3]);
        config.initial_std_by_entry = vec![0.2, 0.5];
        assert_eq!(initial_stds(&config, 2).unwrap(), vec![0.2, 0.5]);
        let err = initial_stds(&config, 5).unwrap_err();
        assert!(err.contains("gives 2") && err.contains("has 5"), "{err}");
        config.initial_std_by_entry = vec![0.2, 0.0];
        assert!(
            config
                .validate()
                .unwrap_err()
                .contains("initial_std_by_entry")
        );
    }
}
