//! `agvuav train`, `eval` and their files, end to end through the binary: each of the
//! paper's five models trains on the small scene and writes a checkpoint and a Rerun log
//! the real `rerun` CLI accepts; a resumed run equals an uninterrupted one; evaluation
//! reports the documented fields; bad input is a sentence. The trainer does not depend on
//! the window, so these run in the headless build only (CI builds both; once is enough).
#![cfg(not(feature = "window"))]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn agvuav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_agvuav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = agvuav(args);
    assert!(
        out.status.success(),
        "agvuav {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails(args: &[&str]) -> String {
    let out = agvuav(args);
    assert!(!out.status.success(), "agvuav {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("agvuav-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text.trim().lines().last().unwrap_or("")).unwrap()
}

/// A run folder's `progress.jsonl`, as text.
fn progress(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("progress.jsonl")).unwrap()
}

/// Evaluates the checkpoint in `dir` for one episode: it must load and act.
fn eval_once(dir: &Path) {
    ok(&[
        "eval",
        "--checkpoint",
        dir.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
}

/// `rerun ARGS` (from `pip install rerun-sdk==0.36.3`, which scripts/deps.sh installs).
fn rerun(args: &[&str]) -> String {
    let out = Command::new("rerun")
        .args(args)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("the rerun CLI is missing: run scripts/deps.sh (pip install rerun-sdk==0.36.3)");
    assert!(
        out.status.success(),
        "rerun {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

fn train_small(model: &str, out: &Path, extra: &[&str]) -> serde_json::Value {
    let config = format!("configs/ci/{model}.ron");
    let mut args = vec![
        "train",
        "--algo",
        model,
        "--scene",
        "scenes/small.ron",
        "--config",
        &config,
        "--no-render",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    json(&ok(&args))
}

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

#[test]
fn a_run_stopped_and_resumed_equals_an_uninterrupted_one() {
    let (whole, split) = (temp("whole"), temp("split"));
    train_small("ppo-cma-gail", &whole, &["--steps", "6400"]);
    let first = train_small("ppo-cma-gail", &split, &["--steps", "2560"]);
    assert_eq!(first["iterations"], 2);
    let resumed = train_small("ppo-cma-gail", &split, &["--steps", "6400", "--resume"]);
    assert_eq!(resumed["iterations"], 5);
    // Every iteration's losses, stds, accuracies and episodes, to the last bit.
    assert_eq!(progress(&whole).lines().count(), 5);
    assert_eq!(progress(&whole), progress(&split));
    // And the networks act alike.
    let eval = |dir: &Path| {
        let mut report = json(&ok(&[
            "eval",
            "--checkpoint",
            dir.to_str().unwrap(),
            "--episodes",
            "2",
            "--json",
        ]));
        report.as_object_mut().unwrap().remove("policy");
        report
    };
    assert_eq!(eval(&whole), eval(&split));
}

/// A flipped byte in the newest checkpoint: `eval` refuses it naming the file, and
/// `--resume` goes on from `checkpoint.prev`, saying so; the progress lines logged after
/// that checkpoint are dropped and run again, so the run still equals an uninterrupted one.
#[test]
fn a_damaged_checkpoint_is_refused_and_resume_falls_back_to_the_previous_one() {
    let (whole, split) = (temp("whole-prev"), temp("split-prev"));
    train_small("ppo-cma-gail", &whole, &["--steps", "7680"]);
    train_small("ppo-cma-gail", &split, &["--steps", "5120"]);
    let newest = split.join("checkpoint");
    assert!(split.join("checkpoint.prev/meta.ron").exists());
    let weights = newest.join("policy_mean.bpk");
    let mut bytes = std::fs::read(&weights).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x04;
    std::fs::write(&weights, &bytes).unwrap();
    let err = fails(&[
        "eval",
        "--checkpoint",
        newest.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    assert!(
        err.contains("policy_mean.bpk") && err.contains("damaged"),
        "{err}"
    );

    let config = "configs/ci/ppo-cma-gail.ron";
    let out = agvuav(&[
        "train",
        "--algo",
        "ppo-cma-gail",
        "--scene",
        "scenes/small.ron",
        "--config",
        config,
        "--no-render",
        "--json",
        "--steps",
        "7680",
        "--resume",
        "--out",
        split.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("policy_mean.bpk")
            && stderr.contains("resuming from the previous checkpoint"),
        "{stderr}"
    );
    assert_eq!(progress(&whole).lines().count(), 6);
    assert_eq!(progress(&whole), progress(&split));
    // The damaged one was replaced: both checkpoints verify again.
    eval_once(&newest);
    eval_once(&split.join("checkpoint.prev"));
}

/// SIGKILL at seeded random moments (during iterations, during checkpoint writes), each
/// time started again with `--resume` from whatever checkpoint is complete: the run ends
/// with a valid checkpoint and the same progress, line for line, as an uninterrupted run.
#[test]
fn a_training_run_killed_at_random_moments_resumes_to_the_same_result() {
    let (whole, cut) = (temp("whole-kill"), temp("cut-kill"));
    let steps = "10240"; // 8 iterations, a checkpoint every 2
    train_small("ppo-cma-gail", &whole, &["--steps", steps]);
    let args = |resume: bool| {
        let mut a: Vec<String> = [
            "train",
            "--algo",
            "ppo-cma-gail",
            "--scene",
            "scenes/small.ron",
            "--config",
            "configs/ci/ppo-cma-gail.ron",
            "--no-render",
            "--json",
            "--steps",
            steps,
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        a.push(cut.to_str().unwrap().into());
        if resume {
            a.push("--resume".into());
        }
        a
    };
    let resumable = || cut.join("checkpoint").exists() || cut.join("checkpoint.prev").exists();
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut kills = 0;
    for _ in 0..5 {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        let delay_ms = 800 + seed % 2500;
        let mut child = Command::new(env!("CARGO_BIN_EXE_agvuav"))
            .args(args(resumable()))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL
            kills += 1;
        }
        child.wait().unwrap();
    }
    assert!(
        kills >= 3,
        "only {kills} of 5 runs were still going when killed"
    );
    let out = agvuav(
        &args(resumable())
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(progress(&whole).lines().count(), 8);
    assert_eq!(progress(&whole), progress(&cut));
    eval_once(&cut);
}

/// A full disk (`/dev/full`) under a demo, a run folder or a Rerun log: a sentence and a
/// non-zero exit, never a panic.
#[test]
fn writes_to_a_full_disk_end_with_a_clear_error() {
    let err = fails(&[
        "expert",
        "--scene",
        "scenes/small.ron",
        "--episodes",
        "2",
        "--out",
        "/dev/full",
    ]);
    assert!(
        err.contains("cannot write the demo file") && err.contains("No space left"),
        "{err}"
    );
    let err = fails(&[
        "train",
        "--algo",
        "bc",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/bc.ron",
        "--no-render",
        "--steps",
        "1280",
        "--out",
        "/dev/full/run",
    ]);
    assert!(err.contains("cannot create /dev/full/run"), "{err}");
    let out = temp("rrd-full");
    let err = fails(&[
        "train",
        "--algo",
        "ppo",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/ppo.ron",
        "--no-render",
        "--steps",
        "1280",
        "--rrd",
        "/dev/full",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        err.contains("cannot write /dev/full") && err.contains("No space left"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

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
}

#[test]
fn bad_configs_and_missing_demos_are_refused_with_a_reason() {
    let out = temp("bad");
    std::fs::create_dir_all(&out).unwrap();
    let config = out.join("bad.ron");
    std::fs::write(&config, "(\n    model: Ppo,\n    envs: -3,\n)\n").unwrap();
    let err = fails(&[
        "train",
        "--algo",
        "ppo",
        "--scene",
        "scenes/small.ron",
        "--config",
        config.to_str().unwrap(),
        "--no-render",
    ]);
    assert!(err.contains("bad.ron:3"), "{err}");
    let err = fails(&[
        "train",
        "--algo",
        "gail",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/ppo.ron",
        "--no-render",
    ]);
    assert!(err.contains("the config is for model ppo"), "{err}");
    let err = fails(&[
        "train",
        "--algo",
        "gail",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/gail.ron",
        "--demos",
        "/nowhere.ron",
        "--no-render",
    ]);
    assert!(err.contains("/nowhere.ron"), "{err}");
    let unseen = out.join("unseen.ron");
    std::fs::write(
        &unseen,
        "(\n    model: Gail,\n    gail: (unseen: [\"episode/progress\", \"no/such\"]),\n)\n",
    )
    .unwrap();
    let err = fails(&[
        "train",
        "--algo",
        "gail",
        "--scene",
        "scenes/small.ron",
        "--config",
        unseen.to_str().unwrap(),
        "--no-render",
    ]);
    assert!(
        err.contains("\"no/such\", which is not an observation entry"),
        "{err}"
    );
}

#[test]
fn every_config_for_the_small_scene_and_the_warehouse_parses_and_is_sane() {
    let mut seen = 0;
    for folder in [
        "configs/small",
        "configs/warehouse",
        "configs/warehouse-2x",
        "configs/warehouse-free",
    ] {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(folder);
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let config =
                agvuav::learn::config::TrainConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
            config
                .validate()
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let name = path.file_stem().unwrap().to_string_lossy().to_string();
            assert!(
                name.starts_with(config.model.name()),
                "{} holds model {}",
                path.display(),
                config.model.name()
            );
            seen += 1;
        }
    }
    assert!(seen >= 8, "{seen} configs");
}

#[test]
fn the_shipped_configs_parse_and_the_paper_ones_are_the_defaults() {
    for model in ["ppo", "ppo-cma", "bc", "gail", "iadrl", "ppo-cma-gail"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/paper/{model}.ron"));
        let shipped = agvuav::learn::config::TrainConfig::load(&path).unwrap();
        let printed = ok(&["config", "--algo", model]);
        let default: agvuav::learn::config::TrainConfig = ron::from_str(&printed).unwrap();
        assert_eq!(
            shipped, default,
            "configs/paper/{model}.ron is not `agvuav config --algo {model}`"
        );
        let ci = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/ci/{model}.ron"));
        assert_eq!(
            agvuav::learn::config::TrainConfig::load(&ci).unwrap().model,
            shipped.model
        );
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
fn ppo_cma_gail_from_covering_demos_finishes_the_small_scene() {
    let out = temp("learn");
    let demo = temp("learn-dart.ron");
    let demo_arg = demo.to_str().unwrap();
    // The demo the config names: 1,000 noise-injected planner episodes, decisions only.
    ok(&[
        "expert",
        "--scene",
        "scenes/small.ron",
        "--episodes",
        "1000",
        "--noise",
        "0.2",
        "--seed",
        "11",
        "--decisions-only",
        "--out",
        demo_arg,
    ]);
    let summary = json(&ok(&[
        "train",
        "--algo",
        "ppo-cma-gail",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/ppo-cma-gail-learn.ron",
        "--demos",
        demo_arg,
        "--no-render",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]));
    let _ = std::fs::remove_file(&demo);
    assert!(summary["env_steps"].as_u64().unwrap() >= 300_000);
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
    // Random actions held for the models' decision period (5), the fair baseline.
    let random = eval(&["--random"]);
    assert_eq!(random["decision_period"], 5);
    let trained = eval(&["--checkpoint", out.to_str().unwrap()]);
    let (r, t) = (
        random["completion_rate"].as_f64().unwrap(),
        trained["completion_rate"].as_f64().unwrap(),
    );
    eprintln!(
        "completion over 40 unseen episodes (policy mean): ppo-cma-gail {t:.3}, random {r:.3}"
    );
    // Measured (release, 100 unseen episodes): 0.93 for seed 0 (docs/training.md).
    assert!(t >= 0.8 && t >= r + 0.5, "ppo-cma-gail {t} vs random {r}");
}

#[test]
fn the_shipped_policies_load_and_collect_the_targets() {
    // trained/small-ppo-cma-gail: the paper's model from DAgger demos
    // (configs/small/ppo-cma-gail-dagger.ron), 0.99 over 100 unseen episodes;
    // trained/small-bc: BC on 2,000 noise-injected planner episodes, 0.945 (docs/training.md).
    // Both 1.00 on these 10.
    for dir in [
        "trained/small-ppo-cma-gail",
        "trained/small-bc",
        "trained/warehouse-bc",
        "trained/warehouse-ppo-cma-gail",
        "trained/warehouse-free-ppo-cma-gail",
    ] {
        let meta = std::fs::read_to_string(Path::new(dir).join("meta.ron")).unwrap();
        assert!(meta.contains("fnv1a64"), "{dir} ships without checksums");
    }
    for (dir, model) in [
        ("trained/small-ppo-cma-gail", "ppo-cma-gail"),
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
    // The paper scene, both with target_directions (docs/training.md): trained/warehouse-bc,
    // BC on 2,000 noise-injected planner episodes (configs/warehouse/bc-directions.ron),
    // 0.973 over 100 unseen episodes from seed 1000, and trained/warehouse-ppo-cma-gail,
    // the paper's model started from such a clone, 1.5M env steps
    // (configs/warehouse/ppo-cma-gail-directions.ron), 0.970; both 1.00 on these 3.
    for (dir, model) in [
        ("trained/warehouse-bc", "bc"),
        ("trained/warehouse-ppo-cma-gail", "ppo-cma-gail"),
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

/// A Rerun receiver saving what arrives to `saved`, listening on `port`, and its URL. It
/// runs in its own process group: `rerun` is a Python launcher around the native viewer,
/// so killing the group is what takes the viewer away.
fn start_receiver(port: u32, saved: &Path) -> (std::process::Child, String) {
    use std::os::unix::process::CommandExt;
    let receiver = Command::new("rerun")
        .args([
            "--port",
            &port.to_string(),
            "--save",
            saved.to_str().unwrap(),
        ])
        .env("RERUN_ANALYTICS", "0")
        .process_group(0)
        .spawn()
        .expect("the rerun CLI is missing: run scripts/deps.sh (pip install rerun-sdk==0.36.3)");
    let listening = (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(100));
        std::net::TcpStream::connect(("127.0.0.1", port as u16)).is_ok()
    });
    assert!(listening, "rerun did not listen on {port}");
    (receiver, format!("rerun+http://127.0.0.1:{port}/proxy"))
}

#[test]
fn rerun_streams_the_series_live_to_a_receiver() {
    let out = temp("live");
    std::fs::create_dir_all(&out).unwrap();
    let saved = out.join("received.rrd");
    let port = 20_000 + std::process::id() % 20_000;
    let (mut receiver, url) = start_receiver(port, &saved);
    let run = out.join("run");
    train_small("ppo", &run, &["--rerun", &url]);
    std::thread::sleep(std::time::Duration::from_secs(1));
    // SIGINT to the receiver's group (the Python launcher and the rerun binary, as Ctrl-C
    // in a terminal) lets it finish the file; a receiver still there after 20 s (seen
    // under load: the launcher ignores SIGINT and the binary may wait on its server) is
    // stopped with SIGTERM; the file is written as the data arrives, either way.
    let group = format!("-{}", receiver.id());
    Command::new("kill")
        .args(["-s", "INT", "--", &group])
        .status()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while receiver.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    if receiver.try_wait().unwrap().is_none() {
        Command::new("kill")
            .args(["-s", "TERM", "--", &group])
            .status()
            .unwrap();
    }
    receiver.wait().unwrap();
    let printed = rerun(&["rrd", "print", saved.to_str().unwrap()]);
    for series in ["/episode/reward", "/loss/value", "/perf/sps"] {
        assert!(printed.contains(series), "{series} did not arrive live");
    }
}

/// The figures a study writes, with their size in pixels.
const STUDY_FIGURES: [(&str, u32, u32); 8] = [
    ("fig1-toy.png", 1800, 560),
    ("fig2-gym-reward.png", 900, 560),
    ("fig3-gym-std.png", 900, 560),
    ("fig5-reward.png", 900, 560),
    ("fig6-steps-gail-bc.png", 1500, 560),
    ("fig7-data-size.png", 1500, 560),
    ("fig8-collisions.png", 900, 560),
    ("fig9-iadrl-vs-proposed.png", 1500, 560),
];

#[test]
fn a_tiny_study_writes_its_report_and_figures_and_resumes_without_redoing_a_run() {
    let out = temp("study");
    let out_s = out.to_str().unwrap();
    let args = [
        "experiment",
        "--scene",
        "scenes/small.ron",
        "--models",
        "ppo,ppo-cma-gail",
        "--seeds",
        "2",
        "--configs",
        "configs/ci",
        "--steps",
        "5120",
        "--demo-sizes",
        "1000",
        "--episodes",
        "3",
        "--gym-iterations",
        "2",
        "--out",
        out_s,
    ];
    let runs = ["ppo-s0", "ppo-s1", "ppo-cma-gail-s0", "ppo-cma-gail-s1"];
    let runs: Vec<String> = runs
        .iter()
        .map(|r| r.to_string())
        .chain((0..2).map(|s| format!("ppo-cma-gail-demo1000-s{s}")))
        .collect();
    // The first sitting is killed once a run has finished.
    let mut first = Command::new(env!("CARGO_BIN_EXE_agvuav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first_done = out.join("runs").join(&runs[0]).join("eval.json");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    while !first_done.exists() && std::time::Instant::now() < deadline {
        if first.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    first.kill().ok();
    first.wait().unwrap();
    assert!(first_done.exists(), "the first run never finished");
    let kept = std::fs::read(&first_done).unwrap();
    // The second sitting finishes the study without redoing the finished run.
    let second = agvuav(&args);
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.success(), "the study failed: {stderr}");
    assert!(
        stderr.contains("runs already finished, skipped"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&first_done).unwrap(),
        kept,
        "a finished run was run again"
    );
    for run in &runs {
        let eval = json(
            &std::fs::read_to_string(out.join("runs").join(run).join("eval.json"))
                .unwrap()
                .replace('\n', " "),
        );
        assert_eq!(eval["episodes"], 3, "{run}: {eval}");
    }
    for (file, w, h) in STUDY_FIGURES {
        let path = out.join(file);
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(&path).unwrap_or_else(|e| panic!("{file}: {e}")),
        ));
        let mut reader = decoder.read_info().unwrap();
        assert_eq!(
            (reader.info().width, reader.info().height),
            (w, h),
            "{file}"
        );
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut pixels).unwrap();
        // Fig. 6 shows GAIL and BC, which this study does not train.
        let coloured = pixels
            .chunks(3)
            .filter(|p| p[0] != p[1] || p[1] != p[2])
            .count();
        if !file.starts_with("fig6") {
            assert!(
                coloured > 1000,
                "{file} has almost no coloured pixels: nothing drawn"
            );
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "random actions, decision period 5",
        "planner (A*, privileged)",
        "| `ppo` | 2 |",
        "| `ppo-cma-gail` | 2 |",
        "## Demo size (Fig. 7)",
        "fig5-reward.png",
        "agvuav train --algo ppo --scene",
    ] {
        assert!(
            report.contains(needle),
            "report.md lacks {needle:?}:\n{report}"
        );
    }
    // A third sitting has nothing to train: every run is skipped, the report is redrawn.
    let third = String::from_utf8_lossy(&agvuav(&args).stderr).into_owned();
    assert!(third.contains("6 of 6 runs already finished"), "{third}");
    std::fs::remove_dir_all(&out).ok();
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

#[test]
fn a_viewer_that_goes_away_mid_run_is_said_once_and_training_goes_on_to_its_checkpoint() {
    let out = temp("viewer-gone");
    std::fs::create_dir_all(&out).unwrap();
    let port = 20_000 + (std::process::id() + 7) % 20_000;
    let (mut receiver, url) = start_receiver(port, &out.join("received.rrd"));
    let run = out.join("run");
    let train = Command::new(env!("CARGO_BIN_EXE_agvuav"))
        .args([
            "train",
            "--algo",
            "ppo",
            "--scene",
            "scenes/small.ron",
            "--config",
            "configs/ci/ppo.ron",
        ])
        .args([
            "--steps",
            "128000",
            "--no-render",
            "--json",
            "--rerun",
            &url,
            "--out",
            run.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The viewer goes away once the run is under way.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    while std::fs::read_to_string(run.join("progress.jsonl")).map_or(0, |t| t.lines().count()) < 2 {
        assert!(
            std::time::Instant::now() < deadline,
            "the run never got under way"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let killed = Command::new("kill")
        .args(["-s", "KILL", "--", &format!("-{}", receiver.id())])
        .status()
        .unwrap();
    assert!(
        killed.success(),
        "could not kill the receiver's process group"
    );
    receiver.wait().unwrap();
    let done = train.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert!(done.status.success(), "training stopped: {stderr}");
    assert_eq!(stderr.matches("was lost").count(), 1, "{stderr}");
    // Every iteration ran (env steps fall a little short of --steps where episodes end
    // inside a decision).
    let summary = json(&String::from_utf8_lossy(&done.stdout));
    assert_eq!(summary["iterations"], 100, "{summary}");
    assert!(
        summary["env_steps"].as_u64().unwrap() > 120_000,
        "{summary}"
    );
    eval_once(&run);
    std::fs::remove_dir_all(&out).ok();
}

/// Seeded damage to a file: a flipped bit, an inserted or deleted byte or run of bytes, a
/// cut, an empty file, or (in text) a number replaced by a huge one, NaN or infinity, or a
/// line dropped or doubled. Returns what was done and the damaged bytes.
fn damage(bytes: &[u8], rng: &mut agvuav::rng::Rng, text: bool) -> (String, Vec<u8>) {
    let mut b = bytes.to_vec();
    let at = |rng: &mut agvuav::rng::Rng, n: usize| (rng.next_u64() % n.max(1) as u64) as usize;
    let kinds = if text { 9 } else { 6 };
    match rng.next_u64() % kinds {
        0 => {
            let i = at(rng, b.len());
            let bit = rng.next_u64() % 8;
            if let Some(v) = b.get_mut(i) {
                *v ^= 1 << bit;
            }
            (format!("bit {bit} of byte {i} flipped"), b)
        }
        1 => {
            let i = at(rng, b.len() + 1);
            let v = (rng.next_u64() % 256) as u8;
            b.insert(i, v);
            (format!("byte {v:#04x} inserted at {i}"), b)
        }
        2 => {
            let i = at(rng, b.len());
            let n = 1 + at(rng, 64).min(b.len().saturating_sub(i + 1));
            b.drain(i..(i + n).min(b.len()));
            (format!("{n} bytes deleted at {i}"), b)
        }
        3 => {
            let i = at(rng, b.len());
            b.truncate(i);
            (format!("cut at byte {i}"), b)
        }
        4 => (String::from("emptied"), Vec::new()),
        5 => {
            let i = at(rng, b.len());
            let n = 1 + at(rng, 16);
            for k in i..(i + n).min(b.len()) {
                b[k] = (rng.next_u64() % 256) as u8;
            }
            (format!("{n} bytes overwritten at {i}"), b)
        }
        6 => {
            // A number (a digit run with its sign, dot and exponent) replaced.
            let starts: Vec<usize> = (0..b.len())
                .filter(|&i| b[i].is_ascii_digit() && (i == 0 || !b[i - 1].is_ascii_alphanumeric()))
                .collect();
            if starts.is_empty() {
                return (String::from("no number to replace"), b);
            }
            let i = starts[at(rng, starts.len())];
            let mut j = i;
            while j < b.len() && (b[j].is_ascii_digit() || b"._eE-+".contains(&b[j])) {
                j += 1;
            }
            let with = [
                "NaN",
                "inf",
                "-inf",
                "1e39",
                "1e308",
                "-1e308",
                "18446744073709551616",
                "4294967296",
                "999999999999",
                "-1",
                "0",
                "0.0",
            ][at(rng, 12)];
            let old = String::from_utf8_lossy(&b[i..j]).into_owned();
            b.splice(i..j, with.bytes());
            (format!("number {old} at byte {i} replaced by {with}"), b)
        }
        7 | 8 => {
            let lines: Vec<&[u8]> = bytes.split_inclusive(|&c| c == b'\n').collect();
            let k = at(rng, lines.len());
            let mut out = Vec::new();
            let twice = rng.next_u64().is_multiple_of(2);
            for (i, l) in lines.iter().enumerate() {
                if i != k || twice {
                    out.extend_from_slice(l);
                }
                if i == k && twice {
                    out.extend_from_slice(l);
                }
            }
            let what = if twice { "doubled" } else { "dropped" };
            (format!("line {} {what}", k + 1), out)
        }
        _ => unreachable!(),
    }
}

/// The number of damaged copies per file (`AGVUAV_DAMAGE_CASES` scales it: 1 is CI's share).
fn damage_cases(base: usize) -> usize {
    let scale = std::env::var("AGVUAV_DAMAGE_CASES")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or(1);
    base * scale.max(1)
}

/// Damages `file` in `cases` seeded ways and runs `read` on each: it must not panic, and an
/// error must name the file. Returns (accepted, refused).
fn survive_damage(
    file: &Path,
    cases: usize,
    seed: u64,
    text: bool,
    read: &dyn Fn() -> Result<(), String>,
) -> (usize, usize) {
    let original = std::fs::read(file).unwrap();
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    let started = std::time::Instant::now();
    let mut rng = agvuav::rng::Rng::new(seed);
    let (mut accepted, mut refused) = (0, 0);
    for case in 0..cases {
        let (what, bytes) = damage(&original, &mut rng, text);
        std::fs::write(file, &bytes).unwrap();
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
        match result {
            Err(_) => {
                std::fs::write(file, &original).unwrap();
                panic!("{name}, case {case} ({what}): the reader panicked");
            }
            Ok(Ok(())) => accepted += 1,
            Ok(Err(message)) => {
                assert!(
                    message.contains(&name),
                    "{name}, case {case} ({what}): the error does not name the file: {message}"
                );
                refused += 1;
            }
        }
    }
    std::fs::write(file, &original).unwrap();
    println!(
        "{name}: {accepted} accepted, {refused} refused in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    (accepted, refused)
}

#[test]
fn every_file_the_cli_reads_survives_seeded_damage_without_a_panic() {
    use agvuav::learn::config::TrainConfig;
    use agvuav::loaded_policy::LoadedPolicy;
    use agvuav::scene::Scene;
    use agvuav::sim::env::Env;
    use agvuav::sim::obs::ObsLayout;
    use agvuav::train::{TrainOptions, load_experts};
    use std::sync::Arc;

    let dir = temp("damage");
    std::fs::create_dir_all(&dir).unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Arc::new(Scene::load(&repo.join("scenes/small.ron")).unwrap());
    let layout = ObsLayout::for_scene(&scene);
    let mut report = Vec::new();

    // Scene: load (parse and validate), then an accepted scene must simulate.
    let scene_file = dir.join("small.ron");
    std::fs::copy(repo.join("scenes/small.ron"), &scene_file).unwrap();
    let read_scene = || -> Result<(), String> {
        let s = Scene::load(&scene_file).map_err(|e| e.to_string())?;
        let mut env = Env::new(s);
        env.reset(1);
        for i in 0..20 {
            let t = env.step(agvuav::sim::tethered([1.0, (i % 3) as f32 - 1.0, 1.0]));
            assert!(
                t.obs.iter().all(|v| v.is_finite()),
                "an accepted scene gave NaN"
            );
        }
        Ok(())
    };
    report.push((
        "scene",
        survive_damage(&scene_file, damage_cases(80), 1, true, &read_scene),
    ));

    // Config: load and validate as `train --config` does; an accepted one has no NaN or
    // infinity in it.
    let config_file = dir.join("ppo-cma-gail.ron");
    std::fs::copy(repo.join("configs/ci/ppo-cma-gail.ron"), &config_file).unwrap();
    let read_config = || -> Result<(), String> {
        let c = TrainConfig::load(&config_file)?;
        let text = c.to_ron();
        assert!(
            !text.contains("NaN") && !text.contains("inf"),
            "an accepted config holds a non-finite number:\n{text}"
        );
        Ok(())
    };
    report.push((
        "config",
        survive_damage(&config_file, damage_cases(80), 2, true, &read_config),
    ));

    // Demo: the first 400 lines of the shipped planner demo, loaded as training pools it.
    let demo_file = dir.join("demo.ron");
    let shipped = std::fs::read_to_string(repo.join("demos/planner-small.ron")).unwrap();
    let head: String = shipped.split_inclusive('\n').take(400).collect();
    std::fs::write(&demo_file, head).unwrap();
    let read_demo = || -> Result<(), String> {
        let e = load_experts(std::slice::from_ref(&demo_file), &layout)?;
        assert!(
            e.obs.iter().chain(&e.actions).all(|v| v.is_finite()),
            "an accepted demo holds a non-finite number"
        );
        Ok(())
    };
    report.push((
        "demo",
        survive_damage(&demo_file, damage_cases(80), 3, true, &read_demo),
    ));

    // Checkpoint: every file of a ppo-cma-gail run's checkpoint, read by `eval` (the
    // acting files) and by `train --resume` (all of them; no checkpoint.prev to fall
    // back on, so the damage has to be refused or harmless).
    let run = dir.join("run");
    train_small("ppo-cma-gail", &run, &["--seed", "5"]);
    let _ = std::fs::remove_dir_all(run.join("checkpoint.prev"));
    let checkpoint = run.join("checkpoint");
    let config = TrainConfig::load(&repo.join("configs/ci/ppo-cma-gail.ron")).unwrap();
    let obs = {
        let mut env = Env::new(scene.clone());
        env.reset(9)
    };
    let read_for_eval = || -> Result<(), String> {
        let p = LoadedPolicy::load(&checkpoint, &layout)?;
        let a = p.action(&obs);
        assert!(
            a.iter().all(|v| v.is_finite()),
            "an accepted checkpoint acts NaN"
        );
        Ok(())
    };
    // The demos only feed the discriminator here: an undamaged short one keeps each
    // resume fast.
    let resume_demo = dir.join("resume-demo.ron");
    std::fs::copy(&demo_file, &resume_demo).unwrap();
    let options = TrainOptions {
        demos: vec![resume_demo.clone()],
        seed: 5,
        resume: true,
        ..TrainOptions::new(scene.clone(), config.clone(), run.clone())
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let read_for_resume =
        || -> Result<(), String> { agvuav::train::train(&options, &stop).map(|_| ()) };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&checkpoint)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 10, "{files:?}");
    for (k, file) in files.iter().enumerate() {
        let text = file.extension().is_some_and(|e| e == "ron");
        let cases = damage_cases(if text { 40 } else { 8 });
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let eval = survive_damage(file, cases, 100 + k as u64, text, &read_for_eval);
        let resume = survive_damage(file, cases / 2, 200 + k as u64, text, &read_for_resume);
        if !text {
            assert_eq!(
                eval.0 + resume.0,
                0,
                "{name}: damage to a checksummed file was accepted"
            );
        }
        report.push((Box::leak(format!("{name} eval").into_boxed_str()), eval));
        report.push((Box::leak(format!("{name} resume").into_boxed_str()), resume));
    }
    let total: usize = report.iter().map(|(_, (a, r))| a + r).sum();
    for (what, (a, r)) in &report {
        println!("{what}: {a} accepted, {r} refused");
    }
    println!("{total} damaged files, no panic");
    assert!(total >= 300);
}

#[test]
fn soak_reports_resident_memory_for_the_envs_and_a_training_run() {
    let out = ok(&[
        "soak",
        "--env-steps",
        "20000",
        "--train-steps",
        "4096",
        "--max-growth-pct",
        "1000",
        "--json",
    ]);
    let r = json(&out);
    for phase in ["env_memory", "train_memory"] {
        let m = &r[phase];
        let samples = m["samples"].as_array().unwrap();
        assert!(samples.len() >= 3, "{phase}: {samples:?}");
        assert!(m["warm_mib"].as_f64().unwrap() > 10.0, "{phase}: {m}");
        assert!(m["peak_mib"].as_f64().unwrap() >= m["end_mib"].as_f64().unwrap());
    }
    assert_eq!(r["env_steps"], 20000);
    assert!(
        r["env_memory"]["samples"]
            .as_array()
            .unwrap()
            .last()
            .unwrap()[0]
            .as_u64()
            >= Some(20000)
    );
    assert_eq!(r["flat"], true);
    // A limit the tiny run cannot meet fails with a sentence.
    let err = fails(&[
        "soak",
        "--env-steps",
        "2000",
        "--train-steps",
        "2048",
        "--max-growth-pct=-1",
    ]);
    assert!(err.contains("resident memory grew"), "{err}");
}

#[test]
fn a_disk_that_fills_during_a_checkpoint_write_ends_the_run_with_a_sentence_and_keeps_the_last_checkpoint()
 {
    // A finished short run, then a resume whose files may not grow past 16 KiB
    // (RLIMIT_FSIZE: writes past it fail with EFBIG, as on a full disk).
    let out = temp("fsize");
    train_small("ppo-cma-gail", &out, &["--seed", "3"]);
    let before = std::fs::read(out.join("checkpoint/meta.ron")).unwrap();
    let bin = env!("CARGO_BIN_EXE_agvuav");
    let limited = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f 16; exec {bin} train --algo ppo-cma-gail --scene scenes/small.ron \
             --config configs/ci/ppo-cma-gail.ron --no-render --seed 3 --resume --steps 8192 --out {}",
            out.display()
        ))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&limited.stderr);
    assert_eq!(limited.status.code(), Some(2), "{err}");
    assert!(
        err.contains("File too large") && err.contains("cannot write"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // What was written before stays valid: the last complete checkpoint loads and acts,
    // and the run resumes from it once the disk has room.
    let after = std::fs::read(out.join("checkpoint/meta.ron")).unwrap();
    println!(
        "the checkpoint was {}",
        if after == before {
            "left as it was"
        } else {
            "replaced by a complete newer one"
        }
    );
    eval_once(&out);
    let resumed = train_small(
        "ppo-cma-gail",
        &out,
        &["--seed", "3", "--resume", "--steps", "8192"],
    );
    assert!(resumed["env_steps"].as_u64().unwrap() >= 8192, "{resumed}");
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
