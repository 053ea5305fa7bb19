use super::*;

#[test]
fn eval_reports_the_documented_fields_and_refuses_a_checkpoint_of_another_layout() {
    let out = temp("eval");
    train_small("bc", &out, &["--steps", "1280"]);
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        out.to_str().unwrap(),
        "--episodes",
        "3",
        "--json",
    ]));
    for field in [
        "completion_rate",
        "mean_steps",
        "mean_collisions",
        "mean_return",
    ] {
        assert!(report[field].is_number(), "{field} missing: {report}");
    }
    assert_eq!(report["episodes"], 3);
    assert_eq!(report["scene"], "small");
    let err = fails(&[
        "eval",
        "--checkpoint",
        out.to_str().unwrap(),
        "--scene",
        "scenes/warehouse.ron",
    ]);
    assert!(err.contains("observation layout mismatch"), "{err}");
    let err = fails(&["eval", "--checkpoint", "/nowhere/at/all"]);
    assert!(err.contains("not a checkpoint folder"), "{err}");
    assert_eq!(report["decision_period"], 5, "the checkpoint's own period");
}

#[test]
fn the_baselines_act_at_the_models_decision_period_and_the_planner_finishes() {
    let eval = |driver: &[&str]| {
        let mut args = vec![
            "eval",
            "--scene",
            "scenes/small.ron",
            "--episodes",
            "12",
            "--json",
        ];
        args.extend_from_slice(driver);
        json(&ok(&args))
    };
    let random = eval(&["--random"]);
    assert_eq!(random["decision_period"], 5, "{random}");
    let every_step = eval(&["--random", "--decision-period", "1"]);
    assert_eq!(every_step["decision_period"], 1);
    assert_ne!(random["mean_return"], every_step["mean_return"]);
    // The unfinished episodes are listed with what they missed: as many as the completed
    // share says, each with a target name of the scene.
    let unfinished = random["unfinished"].as_array().unwrap();
    let completed = random["completed_episodes"].as_f64().unwrap();
    assert_eq!(
        unfinished.len(),
        ((1.0 - completed) * 12.0).round() as usize
    );
    for u in unfinished {
        let missed = u["missed"].as_array().unwrap();
        assert!(
            !missed.is_empty() && missed.iter().all(|m| m == "green" || m == "red"),
            "{u}"
        );
        assert_eq!(u["steps"], 1000, "{u}");
    }
    let planner = eval(&["--planner"]);
    assert_eq!(planner["policy"], "planner");
    assert!(
        planner["completed_episodes"].as_f64().unwrap() >= 11.0 / 12.0,
        "{planner}"
    );
    assert_eq!(planner["mean_collisions"].as_f64().unwrap(), 0.0);
    assert!(planner["unfinished"].as_array().unwrap().len() <= 1);
    let err = fails(&["eval", "--random", "--decision-period", "0"]);
    assert!(err.contains("at least 1"), "{err}");
    // A trained policy's switches mean nothing to random actions: refused, not ignored.
    let err = fails(&["eval", "--random", "--final-flight-release", "true"]);
    assert!(err.contains("need --checkpoint"), "{err}");
}
