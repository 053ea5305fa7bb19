use super::*;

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
