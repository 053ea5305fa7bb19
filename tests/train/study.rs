use super::*;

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
fn a_study_lists_its_tasks_for_a_cluster_and_refuses_one_it_does_not_have() {
    let out = temp("plan");
    let out_s = out.to_str().unwrap();
    let study = [
        "experiment",
        "--scene",
        "scenes/small.ron",
        "--models",
        "ppo,bc",
        "--seeds",
        "2",
        "--configs",
        "configs/ci",
        "--demo-sizes",
        "none",
        "--out",
        out_s,
    ];
    let plan: serde_json::Value =
        serde_json::from_str(&ok(&[&study[..], &["--plan-json"]].concat())).unwrap();
    let names: Vec<&str> = plan["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["ppo-s0", "ppo-s1", "bc-s0", "bc-s1", "references", "gym"]
    );
    assert!(plan["tasks"][0]["finished"] == false && plan["tasks"][0]["total_steps"] == 4096);
    assert!(
        Path::new(plan["out"].as_str().unwrap()).is_absolute(),
        "{plan}"
    );
    assert!(!out.exists(), "--plan-json wrote {}", out.display());
    let unknown = fails(&[&study[..], &["--run", "ppo-s7"]].concat());
    assert!(
        unknown.contains("no such task") && unknown.contains("bc-s1"),
        "{unknown}"
    );
    assert!(!out.exists(), "an unknown task wrote {}", out.display());
    std::fs::remove_dir_all(&out).ok();
}
