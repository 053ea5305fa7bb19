use super::*;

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
        } else if cut.exists() {
            // Killed before its first checkpoint: nothing to resume, and the folder holds
            // the cut run's log, which train refuses to overwrite without --force.
            a.push("--force".into());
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

/// `keep_best`: the policy of the best validation evaluation is kept in `best/`, whose
/// figures `eval` gives again on the same layouts; each evaluation is a line of
/// `validation.jsonl`; and the run trains as it does without (a run split and resumed
/// with it equals a plain uninterrupted one, every progress line to the bit).
#[test]
fn keep_best_keeps_the_best_validated_policy_and_changes_nothing_trained() {
    let (plain, kept) = (temp("plain-best"), temp("kept-best"));
    train_small("ppo-cma-gail", &plain, &["--steps", "6400"]);
    let base = std::fs::read_to_string("configs/ci/ppo-cma-gail.ron").unwrap();
    let end = base.rfind(')').unwrap();
    let config = temp("keep-best.ron");
    std::fs::write(
        &config,
        format!(
            "{}    keep_best: Some((episodes: 2, seed: 77)),\n)\n",
            &base[..end]
        ),
    )
    .unwrap();
    let config = config.to_str().unwrap();
    let train = |steps: &str, resume: bool| {
        let mut extra = vec!["--steps", steps];
        if resume {
            extra.push("--resume");
        }
        ok(&train_args("ppo-cma-gail", config, &kept, &extra));
    };
    train("2560", false);
    train("6400", true);
    assert_eq!(progress(&plain), progress(&kept));
    // Validated at the checkpoints every 2 iterations and at each run's end: 2, 4, 5.
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(kept.join("validation.jsonl"))
        .unwrap()
        .lines()
        .map(json)
        .collect();
    let at: Vec<u64> = lines
        .iter()
        .map(|v| v["iteration"].as_u64().unwrap())
        .collect();
    assert_eq!(at, [2, 4, 5]);
    let best_return = lines
        .iter()
        .map(|v| v["mean_return"].as_f64().unwrap())
        .fold(f64::MIN, f64::max);
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(kept.join("best/validation.json")).unwrap())
            .unwrap();
    assert_eq!(best["mean_return"].as_f64().unwrap(), best_return);
    let report = json(&ok(&[
        "eval",
        "--checkpoint",
        kept.join("best").to_str().unwrap(),
        "--episodes",
        "2",
        "--seed",
        "77",
        "--json",
    ]));
    assert_eq!(report["mean_return"].as_f64().unwrap(), best_return);
}
