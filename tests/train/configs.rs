use super::*;

#[test]
fn every_config_for_the_small_scene_and_the_warehouse_parses_and_is_sane() {
    let mut seen = 0;
    for folder in [
        "configs/small",
        "configs/small-first-study",
        "configs/warehouse-first-study",
        "configs/warehouse",
        "configs/warehouse-2x",
        "configs/warehouse-free",
        "configs/warehouse-shelves",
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
