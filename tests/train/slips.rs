//! Nothing lost by a slip of the hand (docs/reliability.md): a run, a demo or an export
//! is never replaced silently, a run folder has one writer, and reading a run or demo
//! that is being written works and says so.

use super::*;
use agvuav::demo::{DemoHeader, DemoWriter};
use agvuav::guard::{FolderLock, partial_path};

#[test]
fn a_second_train_into_a_run_is_refused_and_force_moves_the_old_run_aside() {
    let run = temp("slip-run");
    train_small("ppo", &run, &["--steps", "2560"]);
    let first = progress(&run);
    let err = fails(&train_small_args("ppo", &run, &["--steps", "1280"]));
    assert!(
        err.contains(run.to_str().unwrap())
            && err.contains("--resume")
            && err.contains("--force")
            && err.contains("2 iterations logged"),
        "{err}"
    );
    assert_eq!(progress(&run), first, "the refused run changed nothing");
    train_small("ppo", &run, &["--steps", "1280", "--force"]);
    assert_eq!(progress(&run).lines().count(), 1, "a new run");
    let aside = PathBuf::from(format!("{}.replaced-1", run.display()));
    assert_eq!(progress(&aside), first, "the old run is kept whole");
    eval_once(&aside);
    let _ = std::fs::remove_dir_all(&aside);
}

#[test]
fn a_run_being_written_refuses_a_second_writer_and_reads_as_in_progress() {
    let run = temp("slip-lock");
    train_small("ppo", &run, &["--steps", "1280"]);
    // This test process holds the run's lock, as a training process would.
    let lock = FolderLock::acquire(&run, "agvuav train").unwrap();
    let pid = std::process::id().to_string();
    for extra in ["--resume", "--force"] {
        let err = fails(&train_small_args("ppo", &run, &["--steps", "2560", extra]));
        assert!(err.contains("in use") && err.contains(&pid), "{err}");
    }
    let out = agvuav(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("in progress") && stderr.contains(&pid),
        "{stderr}"
    );
    drop(lock);
    train_small("ppo", &run, &["--steps", "2560", "--resume"]);
    assert_eq!(progress(&run).lines().count(), 2);
}

#[test]
fn expert_and_export_never_replace_a_file_without_force() {
    let dir = temp("slip-files");
    std::fs::create_dir_all(&dir).unwrap();
    let demo = dir.join("d.ron");
    let expert = |extra: &[&str]| {
        let mut args = vec![
            "expert",
            "--scene",
            "scenes/small.ron",
            "--steps",
            "50",
            "--out",
            demo.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        agvuav(&args)
    };
    assert!(expert(&["--seed", "1"]).status.success());
    let first = std::fs::read(&demo).unwrap();
    let refused = expert(&["--seed", "2"]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&demo).unwrap(), first);
    assert!(!partial_path(&demo).exists());
    assert!(expert(&["--seed", "2", "--force"]).status.success());
    assert_ne!(std::fs::read(&demo).unwrap(), first);

    let run = dir.join("run");
    train_small("ppo", &run, &["--steps", "1280"]);
    let export = dir.join("policy");
    let export_args = |extra: &[&str]| {
        let mut args = vec![
            "export",
            "--checkpoint",
            run.to_str().unwrap(),
            "--out",
            export.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        agvuav(&args)
    };
    assert!(export_args(&[]).status.success());
    let refused = export_args(&[]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && err.contains("--force"),
        "{err}"
    );
    assert!(export_args(&["--force"]).status.success());
    assert!(dir.join("policy.replaced-1/meta.ron").exists());
    eval_once(&export);
}

#[test]
fn a_demo_being_written_reads_as_in_progress_and_a_cut_one_is_kept() {
    let dir = temp("slip-demo");
    let demo = dir.join("d.ron");
    let scene = agvuav::scene::Scene::load(Path::new("scenes/small.ron")).unwrap();
    let n = agvuav::sim::obs::ObsLayout::for_scene(&scene).len();
    let mut writer = DemoWriter::create(&demo, &DemoHeader::new(&scene, 3, "test"), false).unwrap();
    writer.begin_episode(0, 3).unwrap();
    for step in 0..4 {
        writer
            .step(&agvuav::demo::DemoStep {
                episode: 0,
                step,
                obs: vec![0.0; n],
                action: [0.0; agvuav::sim::ACTION_MAX],
                reward: -0.01,
                terms: Default::default(),
                terminated: false,
                truncated: false,
                label: None,
            })
            .unwrap();
    }
    writer.flush().unwrap();
    let info = |file: &Path| json(&ok(&["demo", "info", file.to_str().unwrap(), "--json"]));
    let live = info(&demo);
    assert_eq!(live["steps"], 4);
    assert!(
        live["partial"].as_str().unwrap().contains("in progress"),
        "{live}"
    );
    // A second writer of the same demo is refused.
    let busy = agvuav(&[
        "expert",
        "--steps",
        "20",
        "--force",
        "--out",
        demo.to_str().unwrap(),
    ]);
    assert!(!busy.status.success());
    assert!(String::from_utf8_lossy(&busy.stderr).contains("another process"));
    // Cut (the writer gone without finishing): the steps stay in the partial file, and a
    // new demo of that name is refused until it is dealt with.
    drop(writer);
    assert!(!demo.exists());
    let cut = info(&demo);
    assert_eq!(cut["steps"], 4);
    assert!(cut["partial"].as_str().unwrap().contains("cut"), "{cut}");
    let refused = agvuav(&["expert", "--steps", "20", "--out", demo.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&refused.stderr).contains("was cut"));
    assert_eq!(info(&demo)["steps"], 4, "the cut demo is untouched");
}
