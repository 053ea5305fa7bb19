//! `agvuav train`, `eval` and their files, end to end through the binary: each of the
//! paper's five models trains on the small scene and writes a checkpoint and a Rerun log
//! the real `rerun` CLI accepts; a resumed run equals an uninterrupted one; evaluation
//! reports the documented fields; bad input is a sentence. The trainer does not depend on
//! the window, so these run in the headless build only (CI builds both; once is enough).
//! By topic: [`learning`] (each model, the fixed-run losses, the gym tasks, the shipped
//! policies, DAgger, coalitions, free flight), [`resume`], [`bad_input`] (damaged files,
//! full disks, bad configs), [`slips`] (nothing replaced, one writer), [`eval`], [`configs`],
//! [`rerun_log`], [`study`], [`soak`]; the
//! command-line helpers they share are here.

#![cfg(not(feature = "window"))]

mod bad_input;
mod configs;
mod eval;
mod learning;
mod rerun_log;
mod resume;
mod slips;
mod soak;
mod study;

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
    json(&ok(&train_small_args(model, out, extra)))
}

/// `train --algo MODEL` on the small scene with `configs/ci/MODEL.ron` into `out`, headless,
/// with a JSON summary, then `extra`: the arguments.
fn train_small_args<'a>(model: &'a str, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    // A few bytes per call, kept for the test's life, so the arguments stay `&str`.
    let config: &'a str = Box::leak(format!("configs/ci/{model}.ron").into_boxed_str());
    train_args(model, config, out, extra)
}

/// `train --algo MODEL` on the small scene with the config file `config` into `out`,
/// headless, with a JSON summary, then `extra`: the arguments.
fn train_args<'a>(
    model: &'a str,
    config: &'a str,
    out: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec![
        "train",
        "--algo",
        model,
        "--scene",
        "scenes/small.ron",
        "--config",
        config,
        "--no-render",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    args
}
