use super::*;

#[test]
fn each_paper_model_trains_and_writes_a_checkpoint_and_a_verified_rrd_with_the_named_series() {
    for model in ["ppo", "bc", "gail", "iadrl", "ppo-cma-gail"] {
        let out = temp(model);
        let rrd = out.join("run.rrd");
        let summary = train_small(model, &out, &["--rrd", rrd.to_str().unwrap()]);
        assert_eq!(summary["model"], model);
        assert_eq!(summary["iterations"], 4, "{summary}");
        assert!(summary["episodes"].as_u64().unwrap() >= 4, "{summary}");
        for file in ["meta.ron", "trainer.ron", "value.bpk", "envs.bin"] {
            assert!(
                out.join("checkpoint").join(file).exists(),
                "{model}: no {file}"
            );
        }
        assert!(rerun(&["rrd", "verify", rrd.to_str().unwrap()]).contains("verified"));
        let printed = rerun(&["rrd", "print", rrd.to_str().unwrap()]);
        let mut wanted = vec![
            "/episode/reward",
            "/episode/steps",
            "/episode/collisions",
            "/episode/completion",
            "/policy/std/agv_accel_x",
            "/policy/std/uav_accel_z",
            "/perf/sps",
            "/world/racks",
            "/world/trajectory/agv",
        ];
        match model {
            "bc" => wanted.push("/loss/bc"),
            "ppo-cma-gail" => wanted.extend(["/loss/policy_mean", "/loss/policy_variance"]),
            _ => wanted.push("/loss/policy"),
        }
        if model != "bc" {
            wanted.extend([
                "/loss/value",
                "/diagnostics/positive_advantages",
                "/diagnostics/explained_variance",
            ]);
        }
        wanted.extend([
            "/diagnostics/clipped_actions",
            "/diagnostics/saturated_means",
        ]);
        let progress = std::fs::read_to_string(out.join("progress.jsonl")).unwrap();
        let last: serde_json::Value =
            serde_json::from_str(progress.lines().last().unwrap()).unwrap();
        let share = last["diagnostics"]["clipped_actions"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share), "{model}: {last}");
        if model != "ppo" && model != "bc" {
            wanted.extend([
                "/loss/discriminator",
                "/discriminator/expert_accuracy",
                "/discriminator/policy_accuracy",
            ]);
        }
        for series in wanted {
            assert!(
                printed.contains(series),
                "{model}: {series} missing from the .rrd"
            );
        }
    }
}

/// The losses of the first iterations of a fixed run (configs/ci/ppo-cma-gail.ron, seed 0),
/// recorded with the release build of commit 353fe43, before the learner's speed work
/// (AVX-512 matmul kernels, burn-flex's SIMD element-wise ops): the faster kernels sum in
/// another order, so the figures may move in the last digits, not more. Recorded again
/// when the AGV's collider got rounded edges (a physics change: the rollouts differ where
/// the AGV touches a wall); the build before that change still gave the old figures to
/// 1e-6, so the learner itself did not move.
#[test]
fn a_fixed_run_gives_the_losses_recorded_before_the_speed_work() {
    let out = temp("fixed-losses");
    // The demo the figures were recorded with (before the keyboard demo became the default).
    let demo = ["--steps", "3840", "--demos", "demos/planner-small.ron"];
    train_small("ppo-cma-gail", &out, &demo);
    let recorded: [[(&str, f64); 4]; 3] = [
        [
            ("discriminator", 7.2345862),
            ("value", 0.01382487),
            ("policy_variance", 0.1266153),
            ("policy_mean", 0.2660616),
        ],
        [
            ("discriminator", 5.284461),
            ("value", 0.003531181),
            ("policy_variance", 0.1086261),
            ("policy_mean", -0.012210462),
        ],
        [
            ("discriminator", 3.3940778),
            ("value", 0.008057563),
            ("policy_variance", 0.03421591),
            ("policy_mean", 0.05129906),
        ],
    ];
    let progress = std::fs::read_to_string(out.join("progress.jsonl")).unwrap();
    let rows: Vec<serde_json::Value> = progress
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), recorded.len(), "{progress}");
    for (row, want) in rows.iter().zip(recorded) {
        let losses = row["losses"].as_array().unwrap();
        assert_eq!(losses.len(), want.len(), "{row}");
        for (got, (name, value)) in losses.iter().zip(want) {
            assert_eq!(got[0], name, "{row}");
            let got = got[1].as_f64().unwrap();
            assert!(
                (got - value).abs() <= 1e-4 * value.abs() + 1e-6,
                "iteration {}: {name} {got} against {value} recorded",
                row["iteration"]
            );
        }
    }
}

/// Mean return of the episodes that ended in the last `n` iterations of a `gym --json` run.
fn late_mean_return(reports: &serde_json::Value, n: usize) -> f64 {
    let reports = reports.as_array().unwrap();
    let returns: Vec<f64> = reports[reports.len() - n..]
        .iter()
        .flat_map(|r| r["episodes"].as_array().unwrap().iter())
        .map(|e| e["env_return"].as_f64().unwrap())
        .collect();
    returns.iter().sum::<f64>() / returns.len().max(1) as f64
}

fn late_std(reports: &serde_json::Value) -> f64 {
    let last = reports.as_array().unwrap().last().unwrap();
    last["policy_std"][0].as_f64().unwrap()
}

#[test]
fn ppo_cma_learns_pendulum_to_better_than_minus_250() {
    let reports = json(&ok(&[
        "gym",
        "--env",
        "pendulum",
        "--algo",
        "ppo-cma",
        "--iterations",
        "32",
        "--json",
    ]));
    let late = late_mean_return(&reports, 4);
    assert!(late > -250.0, "Pendulum-v1 after 128k steps: {late}");
}

#[test]
fn ppo_cma_and_ppo_solve_mountain_car_at_a_five_step_decision_period() {
    let run = |algo: &str| {
        json(&ok(&[
            "gym",
            "--env",
            "mountain-car",
            "--algo",
            algo,
            "--iterations",
            "12",
            "--decision-period",
            "5",
            "--json",
        ]))
    };
    let (cma, ppo) = (run("ppo-cma"), run("ppo"));
    for (name, reports) in [("PPO-CMA", &cma), ("PPO", &ppo)] {
        let late = late_mean_return(reports, 3);
        assert!(late >= 90.0, "{name} on MountainCarContinuous-v0: {late}");
    }
    // The paper's Fig. 3 (PPO-CMA's std shrinks more slowly than PPO's) does not hold
    // with the reference PPO-CMA here: docs/learning.md has the numbers.
    eprintln!(
        "exploration std after 12 iterations: PPO-CMA {:.3}, PPO {:.3}",
        late_std(&cma),
        late_std(&ppo)
    );
}

#[test]
fn ppo_cma_gail_from_the_keyboard_demo_finishes_the_small_scene() {
    // The paper's pipeline at a CI budget: the shipped 10,000-step keyboard demo, the
    // path-guide config (configs/ci/ppo-cma-gail-learn.ron, 400,000 env steps).
    let out = temp("learn");
    let summary = json(&ok(&[
        "train",
        "--algo",
        "ppo-cma-gail",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/ppo-cma-gail-learn.ron",
        "--demos",
        "demos/keyboard-small.ron",
        "--seed",
        "101",
        "--no-render",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(summary["env_steps"].as_u64().unwrap() >= 400_000);
    let eval = |driver: &[&str]| {
        let mut args = vec![
            "eval",
            "--scene",
            "scenes/small.ron",
            "--episodes",
            "40",
            "--seed",
            "1000",
            "--json",
        ];
        args.extend_from_slice(driver);
        json(&ok(&args))
    };
    // Random actions held for the config's decision period (20), the fair baseline.
    let random = eval(&["--random", "--decision-period", "20"]);
    assert_eq!(random["decision_period"], 20);
    let trained = eval(&["--checkpoint", out.to_str().unwrap()]);
    let (r, t) = (
        random["completion_rate"].as_f64().unwrap(),
        trained["completion_rate"].as_f64().unwrap(),
    );
    eprintln!(
        "completion over 40 unseen episodes (policy mean): ppo-cma-gail {t:.3}, random {r:.3}"
    );
    // Measured (release, 100 unseen episodes, seeds 101-103): docs/training.md.
    assert!(t >= 0.8 && t >= r + 0.5, "ppo-cma-gail {t} vs random {r}");
}

#[test]
fn the_shipped_policies_load_and_collect_the_targets() {
    // trained/small-ppo-cma-gail: the paper's model from the 10,000-step keyboard demo
    // (configs/small/ppo-cma-gail-kb-p20-next-lr2-path.ron, seed 103), 0.990 over 100
    // unseen episodes; trained/small-ppo-cma-gail-dagger: from 2,000 planner layouts and
    // DAgger (configs/small/ppo-cma-gail-dagger.ron), 0.99; trained/small-bc: BC on 2,000
    // noise-injected planner episodes, 0.945 (docs/training.md). All 1.00 on these 10.
    for dir in [
        "trained/small-ppo-cma-gail",
        "trained/small-ppo-cma-gail-dagger",
        "trained/small-bc",
        "trained/warehouse-bc",
        "trained/warehouse-ppo-cma-gail",
        "trained/warehouse-ppo-cma-gail-layouts",
        "trained/warehouse-iadrl",
        "trained/warehouse-free-ppo-cma-gail",
        "trained/warehouse-2x-ppo-cma-gail",
        "trained/warehouse-wall-ppo-cma-gail",
        "trained/warehouse-shelves-ppo-cma-gail",
    ] {
        let meta = std::fs::read_to_string(Path::new(dir).join("meta.ron")).unwrap();
        assert!(meta.contains("fnv1a64"), "{dir} ships without checksums");
    }
    for (dir, model) in [
        ("trained/small-ppo-cma-gail", "ppo-cma-gail"),
        ("trained/small-ppo-cma-gail-dagger", "ppo-cma-gail"),
        ("trained/small-bc", "bc"),
    ] {
        let report = json(&ok(&[
            "eval",
            "--checkpoint",
            dir,
            "--episodes",
            "10",
            "--json",
        ]));
        assert_eq!(report["scene"], "small");
        assert_eq!(report["policy"], model);
        let completion = report["completion_rate"].as_f64().unwrap();
        assert!(completion >= 0.9, "{report}");
    }
    // The paper scene (docs/training.md): trained/warehouse-ppo-cma-gail, the paper's model
    // from the 10,000-step keyboard demo (the default, configs/warehouse/ppo-cma-gail.ron,
    // seed 103), 1.000 in 1,681 steps over 100 unseen episodes from seed 1000; with target_directions,
    // trained/warehouse-bc, BC on 2,000 noise-injected planner episodes
    // (configs/warehouse/bc-directions.ron), 0.973, and
    // trained/warehouse-ppo-cma-gail-layouts, the paper's model started from such a clone,
    // 1.5M env steps (configs/warehouse/ppo-cma-gail-directions.ron), 0.970;
    // trained/warehouse-iadrl, IADRL from the keyboard demo (configs/warehouse/iadrl.ron,
    // seed 0 of the study in docs/results.md), 1.000 in 1,505 steps. All 1.00 on these 3.
    for (dir, model) in [
        ("trained/warehouse-ppo-cma-gail", "ppo-cma-gail"),
        ("trained/warehouse-iadrl", "iadrl"),
        ("trained/warehouse-bc", "bc"),
        ("trained/warehouse-ppo-cma-gail-layouts", "ppo-cma-gail"),
    ] {
        let report = json(&ok(&[
            "eval",
            "--checkpoint",
            dir,
            "--episodes",
            "3",
            "--seed",
            "1000",
            "--json",
        ]));
        assert_eq!(report["scene"], "warehouse");
        assert_eq!(report["policy"], model);
        assert!(
            report["completion_rate"].as_f64().unwrap() >= 0.9,
            "{report}"
        );
    }
    // trained/warehouse-free-ppo-cma-gail: the same recipe on the paper scene with free
    // flight (configs/warehouse-free/ppo-cma-gail-directions.ron), 0.950 over 100 unseen
    // episodes; five outputs; 1.00 on these 3.
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        "trained/warehouse-free-ppo-cma-gail",
        "--episodes",
        "3",
        "--seed",
        "1000",
        "--json",
    ]));
    assert_eq!(report["scene"], "warehouse-free");
    assert!(
        report["completion_rate"].as_f64().unwrap() >= 0.9,
        "{report}"
    );
    // trained/warehouse-2x-ppo-cma-gail: one policy for both coalitions of the two-coalition
    // scene (configs/warehouse-2x/ppo-cma-gail.ron, seed 0's best policy: claimed targets,
    // the idle path guide that spares the other's target), 1.000 in 1,100 team steps and
    // 0.40 collisions over 100 unseen episodes; 1.00 on these 3, the work split between
    // the coalitions.
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        "trained/warehouse-2x-ppo-cma-gail",
        "--episodes",
        "3",
        "--seed",
        "1000",
        "--json",
    ]));
    assert_eq!(report["scene"], "warehouse-2x");
    assert!(
        report["completion_rate"].as_f64().unwrap() >= 0.9,
        "{report}"
    );
    let split = report["team"]["targets_by_coalition"].as_array().unwrap();
    assert_eq!(split.len(), 2);
    assert!(split.iter().all(|t| t.as_f64().unwrap() > 0.0), "{report}");
    // trained/warehouse-wall-ppo-cma-gail: the floor where flight pays, from its 10,000-step
    // keyboard demo (configs/warehouse-wall/ppo-cma-gail-rcvgr-45m.ron, seed 1's kept best),
    // 1.000 in 847 steps over 100 unseen episodes, both high targets by flight; 1.00 on
    // these 3, flying to both.
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        "trained/warehouse-wall-ppo-cma-gail",
        "--episodes",
        "3",
        "--seed",
        "1000",
        "--json",
    ]));
    assert_eq!(report["scene"], "warehouse-wall");
    assert!(
        report["completion_rate"].as_f64().unwrap() >= 0.9,
        "{report}"
    );
    let flown = report["free_flight"]["targets_flown_to_per_episode"].as_f64();
    assert!(flown.unwrap() >= 1.5, "{report}");
    // trained/warehouse-shelves-ppo-cma-gail: cargo on rack tops, from its 10,000-step
    // keyboard demo (configs/warehouse-shelves/…-chain-finalflight-lift-sight-shape5-bc-aux-45m.ron,
    // seed 0's kept best at 33.4M env steps), 1.000 and 0.970 over 100 unseen episodes
    // from seeds 1000 and 2000, both rack targets in one flight; 1.00 on these 3, flying
    // to both, the release and lift masks and the look-ahead in sight on.
    let meta = std::fs::read_to_string("trained/warehouse-shelves-ppo-cma-gail/meta.ron").unwrap();
    assert!(meta.contains("final_flight_release: true"));
    assert!(meta.contains("final_flight_lift: true"));
    assert!(meta.contains("path_guide_in_sight: true"));
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        "trained/warehouse-shelves-ppo-cma-gail",
        "--episodes",
        "3",
        "--seed",
        "1000",
        "--json",
    ]));
    assert_eq!(report["scene"], "warehouse-shelves");
    assert_eq!(report["completion_rate"].as_f64(), Some(1.0), "{report}");
    let flown = report["free_flight"]["targets_flown_to_per_episode"].as_f64();
    assert_eq!(flown, Some(2.0), "{report}");
}

#[test]
fn dagger_demos_are_the_policys_states_with_the_planners_labels() {
    let dir = temp("dagger");
    std::fs::create_dir_all(&dir).unwrap();
    let demo = |name: &str, beta: &str| {
        let path = dir.join(name);
        let stats = json(&ok(&[
            "expert",
            "--scene",
            "scenes/small.ron",
            "--dagger",
            "trained/small-bc",
            "--beta",
            beta,
            "--episodes",
            "3",
            "--max-episode-steps",
            "60",
            "--seed",
            "5",
            "--out",
            path.to_str().unwrap(),
            "--json",
        ]));
        // Every episode is stopped at 60 steps, before the policy can finish.
        assert_eq!(stats["cut_episodes"], 3, "{stats}");
        assert_eq!(stats["steps"], 180, "{stats}");
        (path.clone(), std::fs::read_to_string(&path).unwrap())
    };
    let steps = |text: &str| -> Vec<(Vec<f64>, Vec<f64>)> {
        text.lines()
            .filter(|l| l.starts_with("Step("))
            .map(|l| {
                let field = |name: &str| -> Vec<f64> {
                    let rest = &l[l.find(&format!("{name}:")).unwrap() + name.len() + 1..];
                    // `action:(a,b,c)` or `label:Some((a,b,c))`: the innermost parentheses.
                    let upto = &rest[..rest.find(')').unwrap()];
                    let inner = &upto[upto.rfind('(').unwrap() + 1..];
                    inner
                        .split(',')
                        .map(|x| x.trim().parse().unwrap())
                        .collect()
                };
                (field("action"), field("label"))
            })
            .collect()
    };
    // β = 0: the policy drives, so its actions differ from the planner's labels.
    let (policy_drives, text) = demo("policy.ron", "0");
    assert!(text.contains("source:\"dagger\""), "{}", &text[..400]);
    let pairs = steps(&text);
    assert_eq!(pairs.len(), 180);
    assert!(pairs.iter().any(|(a, l)| a != l));
    // β = 1: the planner executes every decision itself, so action = label everywhere.
    let (_, text) = demo("planner.ron", "1");
    assert!(steps(&text).iter().all(|(a, l)| a == l));
    // A decisions-only demo trains but is refused by replay, which needs every step.
    let compact = dir.join("compact.ron");
    ok(&[
        "expert",
        "--scene",
        "scenes/small.ron",
        "--episodes",
        "1",
        "--decisions-only",
        "--out",
        compact.to_str().unwrap(),
    ]);
    let err = fails(&["replay", compact.to_str().unwrap()]);
    assert!(err.contains("only the decision steps"), "{err}");
    // DAgger states alone are refused; pooled with a planner demo they train.
    let err = fails(&[
        "train",
        "--algo",
        "bc",
        "--scene",
        "scenes/small.ron",
        "--no-render",
        "--config",
        "configs/ci/bc.ron",
        "--demos",
        policy_drives.to_str().unwrap(),
        "--out",
        dir.join("alone").to_str().unwrap(),
    ]);
    assert!(err.contains("only DAgger demos"), "{err}");
    // Pooled, the planner's own pairs come first and only they count as demonstrated
    // (what the discriminator reads), whatever the order of the files.
    let scene = agvuav::scene::Scene::load(Path::new("scenes/small.ron")).unwrap();
    let layout = agvuav::sim::obs::ObsLayout::for_scene(&scene);
    let planner = PathBuf::from("demos/planner-small.ron");
    let alone = agvuav::train::load_expert(&planner, &layout).unwrap();
    let dagger = agvuav::train::load_expert(&policy_drives, &layout).unwrap();
    assert_eq!(dagger.demonstrated, 0);
    assert_eq!(
        dagger.actions.len(),
        3 * 36,
        "one pair per decision: 180 steps / 5"
    );
    let both = agvuav::train::load_experts(&[policy_drives.clone(), planner], &layout).unwrap();
    assert_eq!(both.demonstrated, alone.demonstrated);
    assert_eq!(both.obs[..alone.obs.len()], alone.obs[..]);
    assert_eq!(both.actions[alone.actions.len()..], dagger.actions[..]);
    let pooled = format!("demos/planner-small.ron,{}", policy_drives.display());
    let train_pooled = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--algo",
            "ppo-cma-gail",
            "--scene",
            "scenes/small.ron",
            "--no-render",
            "--config",
            "configs/ci/ppo-cma-gail.ron",
            "--demos",
            &pooled,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        agvuav(&args)
    };
    let trained = train_pooled(&dir.join("pooled"), &["--steps", "1024", "--json"]);
    assert!(
        trained.status.success(),
        "{}",
        String::from_utf8_lossy(&trained.stderr)
    );
    // `export` keeps what acting needs and acts the same: the PPO-CMA history and the
    // optimizer states stay behind.
    let run = dir.join("pooled");
    let exported = dir.join("exported");
    ok(&[
        "export",
        "--checkpoint",
        run.to_str().unwrap(),
        "--out",
        exported.to_str().unwrap(),
    ]);
    let mut kept: Vec<String> = std::fs::read_dir(&exported)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept.sort();
    assert_eq!(
        kept,
        [
            "meta.ron",
            "policy_log_var.bpk",
            "policy_mean.bpk",
            "trainer.ron"
        ]
    );
    let eval = |dir: &Path| {
        ok(&[
            "eval",
            "--checkpoint",
            dir.to_str().unwrap(),
            "--episodes",
            "3",
            "--json",
        ])
    };
    assert_eq!(eval(&run), eval(&exported));
    // An exported policy is not a checkpoint to resume from: refused with a reason.
    let fake_run = dir.join("fake-run");
    ok(&[
        "export",
        "--checkpoint",
        run.to_str().unwrap(),
        "--out",
        fake_run.join("checkpoint").to_str().unwrap(),
    ]);
    let resumed = train_pooled(&fake_run, &["--resume"]);
    assert!(!resumed.status.success());
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(
        err.contains("optimizer") || err.contains("history"),
        "{err}"
    );
}

#[test]
fn a_run_started_from_an_exported_policy_acts_as_that_policy_and_a_mismatch_is_refused() {
    let first = temp("init-first");
    let exported = temp("init-exported");
    let second = temp("init-second");
    train_small("ppo-cma-gail", &first, &["--steps", "1280"]);
    ok(&[
        "export",
        "--checkpoint",
        first.to_str().unwrap(),
        "--out",
        exported.to_str().unwrap(),
    ]);
    // No iteration: the new run's checkpoint holds the policy it started from.
    let summary = train_small(
        "ppo-cma-gail",
        &second,
        &["--steps", "0", "--init-from", exported.to_str().unwrap()],
    );
    assert_eq!(summary["env_steps"], 0, "{summary}");
    let eval = |dir: &Path| {
        let out = ok(&[
            "eval",
            "--checkpoint",
            dir.to_str().unwrap(),
            "--episodes",
            "3",
            "--json",
        ]);
        let mut report = json(&out);
        report["policy"] = serde_json::Value::Null;
        report
    };
    assert_eq!(
        eval(&second),
        eval(&exported),
        "the started run does not act as its policy"
    );
    let config = "configs/ci/ppo.ron";
    let refused = fails(&[
        "train",
        "--algo",
        "ppo",
        "--scene",
        "scenes/small.ron",
        "--config",
        config,
        "--no-render",
        "--out",
        temp("init-ppo").to_str().unwrap(),
        "--init-from",
        exported.to_str().unwrap(),
    ]);
    assert!(refused.contains("cannot start a ppo run"), "{refused}");
    for dir in [first, exported, second] {
        std::fs::remove_dir_all(dir).ok();
    }
}

/// Two coalitions on the small room: 4 envs hold 8 agents that one policy drives
/// (parameter sharing); a run stopped and resumed equals an uninterrupted one (the env
/// snapshot holds both coalitions' actions); `eval` drives both and reports the team.
/// `train ARGS` for 3,840 env steps, and again stopped at 2,560 and resumed: both runs'
/// progress must be the same. Returns the whole run's folder and summary.
fn trains_and_resumes_exactly(name: &str, train: &[&str]) -> (PathBuf, serde_json::Value) {
    let run = |out: &Path, steps: &str, resume: bool| {
        let mut args = vec!["train"];
        args.extend_from_slice(train);
        args.extend(["--no-render", "--json", "--steps", steps]);
        args.extend(["--out", out.to_str().unwrap()]);
        if resume {
            args.push("--resume");
        }
        json(&ok(&args))
    };
    let (whole, split) = (
        temp(&format!("{name}-whole")),
        temp(&format!("{name}-split")),
    );
    let done = run(&whole, "3840", false);
    run(&split, "2560", false);
    run(&split, "3840", true);
    assert_eq!(progress(&whole), progress(&split));
    (whole, done)
}

/// `eval` of the run in `whole` on `scene` (named `name`) for 2 episodes, and of the
/// planner for 3, which completes every one.
fn evaluates_beside_a_planner_that_finishes(whole: &Path, scene: &str, name: &str) {
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        whole.to_str().unwrap(),
        "--scene",
        scene,
        "--episodes",
        "2",
        "--json",
    ]));
    assert_eq!(report["scene"], name);
    assert_eq!(report["episodes"], 2);
    let planner = json(&ok(&[
        "eval",
        "--planner",
        "--scene",
        scene,
        "--episodes",
        "3",
        "--json",
    ]));
    assert_eq!(planner["completion_rate"], 1.0, "{planner}");
}

#[test]
fn two_coalitions_train_one_shared_policy_and_resume_exactly() {
    let scene = "tests/fixtures/small-2x.ron";
    let (whole, done) = trains_and_resumes_exactly(
        "2x",
        &[
            "--algo",
            "ppo-cma",
            "--scene",
            scene,
            "--config",
            "configs/ci/ppo-cma.ron",
        ],
    );
    assert_eq!(done["iterations"], 3);
    // 256 samples an iteration over 8 agents: 32 decisions of 5 steps each, per agent.
    let first: serde_json::Value =
        serde_json::from_str(progress(&whole).lines().next().unwrap()).unwrap();
    assert_eq!(first["env_steps"], 256 * 5);
    // `eval` runs the shared policy; the planner splits the targets between the two
    // coalitions and finishes.
    evaluates_beside_a_planner_that_finishes(&whole, scene, "small-2x");
}

#[test]
fn a_free_flight_scene_trains_a_five_entry_policy_from_its_planner_demo_and_resumes_exactly() {
    let scene = "tests/fixtures/small-free.ron";
    let demo = temp("free-demo.ron");
    ok(&[
        "expert",
        "--scene",
        scene,
        "--episodes",
        "4",
        "--noise",
        "0.2",
        "--out",
        demo.to_str().unwrap(),
    ]);
    let (whole, _) = trains_and_resumes_exactly(
        "free",
        &[
            "--algo",
            "ppo-cma-gail",
            "--scene",
            scene,
            "--config",
            "configs/ci/ppo-cma-gail.ron",
            "--demos",
            demo.to_str().unwrap(),
        ],
    );
    // The policy has one output per action entry: the AGV's two, the UAV's three.
    let first: serde_json::Value =
        serde_json::from_str(progress(&whole).lines().next().unwrap()).unwrap();
    assert_eq!(first["policy_std"].as_array().unwrap().len(), 5, "{first}");
    evaluates_beside_a_planner_that_finishes(&whole, scene, "small-free");
    // A tethered scene's checkpoint does not load on it.
    let err = fails(&[
        "eval",
        "--checkpoint",
        whole.to_str().unwrap(),
        "--scene",
        "scenes/small.ron",
        "--episodes",
        "1",
    ]);
    assert!(err.contains("observation layout mismatch"), "{err}");
}
