use super::*;

/// A full disk under a demo (a file-size limit: writes past it fail as on a full disk),
/// a run folder or a Rerun log (`/dev/full`): a sentence and a non-zero exit, never a
/// panic; the demo's final name is never a half file.
#[test]
fn writes_to_a_full_disk_end_with_a_clear_error() {
    let demo = temp("full-demo").join("d.ron");
    let limited = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f 16; exec {} expert --scene scenes/small.ron --episodes 2 --out {}",
            env!("CARGO_BIN_EXE_agvuav"),
            demo.display()
        ))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&limited.stderr);
    assert_eq!(limited.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cannot write the demo file") && err.contains("File too large"),
        "{err}"
    );
    assert!(!demo.exists(), "a cut demo never takes the final name");
    assert!(
        agvuav::guard::partial_path(&demo).exists(),
        "the flushed part is kept"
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
        // /dev/full exists: --force lets the run write to it.
        "--force",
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
    // `--resume` into a folder with no run (a typo in its name): refused, and neither the
    // folder nor a lock file is left behind.
    let missing = out.join("no-such-run");
    let err = fails(&[
        "train",
        "--algo",
        "ppo",
        "--scene",
        "scenes/small.ron",
        "--config",
        "configs/ci/ppo.ron",
        "--no-render",
        "--resume",
        "--out",
        missing.to_str().unwrap(),
    ]);
    assert!(err.contains("holds no run to resume"), "{err}");
    assert!(
        !missing.exists(),
        "nothing is created for a run that is not there"
    );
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
