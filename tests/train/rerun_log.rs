use super::*;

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
