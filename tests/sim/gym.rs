use super::*;

fn fixture(name: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn check_against<E: agvuav::gym::GymEnv>(name: &str, make: impl Fn(&[f64]) -> E) {
    let data = fixture(name);
    let mut terminated_seen = false;
    for (e, ep) in data["episodes"].as_array().unwrap().iter().enumerate() {
        let state: Vec<f64> = ep["initial_state"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let mut env = make(&state);
        let f = |v: &serde_json::Value| v.as_f64().unwrap() as f32;
        for (t, action) in ep["actions"].as_array().unwrap().iter().enumerate() {
            let a: Vec<f32> = action.as_array().unwrap().iter().map(f).collect();
            let (obs, reward, terminated) = env.step(&a);
            let want: Vec<f32> = ep["obs"][t].as_array().unwrap().iter().map(f).collect();
            for (got, want) in obs.iter().zip(&want) {
                assert!(
                    (got - want).abs() <= 1e-5,
                    "{name} episode {e} step {t}: obs {obs:?} vs {want:?}"
                );
            }
            assert!(
                (reward - f(&ep["rewards"][t])).abs() <= 1e-5,
                "{name} episode {e} step {t}: reward"
            );
            assert_eq!(
                terminated,
                ep["terminated"][t].as_bool().unwrap(),
                "{name} episode {e} step {t}"
            );
            terminated_seen |= terminated;
        }
    }
    if name.contains("mountain") {
        assert!(terminated_seen, "the car fixture reaches the goal");
    }
}

#[test]
fn pendulum_matches_gymnasium_to_1e_5() {
    check_against("gym-pendulum.json", |s| {
        agvuav::gym::Pendulum::from_state(s[0], s[1])
    });
}

#[test]
fn mountain_car_continuous_matches_gymnasium_to_1e_5() {
    check_against("gym-mountain-car-continuous.json", |s| {
        agvuav::gym::MountainCarContinuous::from_state(s[0] as f32, s[1] as f32)
    });
}

#[test]
fn toy_rrd_is_a_file_the_real_rerun_cli_accepts_with_the_three_panels() {
    let bin = env!("CARGO_BIN_EXE_agvuav");
    let rrd = temp("toy.rrd");
    let out = std::process::Command::new(bin)
        .args(["toy", "--json", "--rrd", rrd.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "ppo_cma_final_mean_norm",
        "ppo_final_mean_norm",
        "pg_final_mean_norm",
    ] {
        assert!(summary[key].as_f64().is_some(), "toy --json lacks {key}");
    }
    assert!(summary["ppo_cma_final_mean_norm"].as_f64().unwrap() < 0.05);
    let rerun = |args: &[&str]| {
        std::process::Command::new("rerun").args(args).output().unwrap_or_else(|e| {
            panic!("the Rerun CLI is missing ({e}): run scripts/deps.sh (pip install rerun-sdk==0.36.3)")
        })
    };
    let verify = rerun(&["rrd", "verify", rrd.to_str().unwrap()]);
    assert!(
        verify.status.success(),
        "rerun rrd verify: {}{}",
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );
    let print = rerun(&["rrd", "print", "--verbose", rrd.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&print.stdout).to_string()
        + &String::from_utf8_lossy(&print.stderr);
    for panel in [
        "toy/ppo_cma/actions",
        "toy/ppo/actions",
        "toy/pg/actions",
        "toy/ppo_cma/mean_norm",
    ] {
        assert!(text.contains(panel), "the .rrd lacks {panel}");
    }
}
