//! Model files: round trips, every way a file can be bad, team loading, architecture checks.

use super::*;

/// The `[td]` settings of a linear value function.
fn lin() -> TdConfig {
    TdConfig {
        value: ValueKind::Linear,
        ..TdConfig::default()
    }
}

fn model() -> TdModel {
    TdModel::linear(
        "uav",
        (0..FEATURES).map(|i| i as f64 * 0.25 - 1.0).collect(),
        TrainingMeta {
            episodes: 3,
            seeds: [1_000_000, 1_000_002],
            config_hash: 0xfeed,
            train_seed: 0,
            batch: 2,
            command: "hetsearch train x".into(),
        },
    )
}

#[test]
fn model_round_trips_through_its_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("sub/uav.bin");
    let m = model();
    let bytes = save(&path, &m).expect("save");
    assert_eq!(&bytes[..8], b"HSTDMODL");
    assert_eq!(load(&path, "uav", &lin()).expect("load"), m);
    assert_eq!(encode_model(&m).expect("encode"), bytes, "encoding is stable");
}

/// Every way a model file can be bad gives its own clear error.
///
/// Wrong kind, other version, bad magic, wrong feature count, truncated, trailing bytes and a
/// missing file.
#[test]
fn bad_models_are_clear_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.bin");
    let good = encode_model(&model()).expect("encode");
    std::fs::write(&path, &good).expect("write");
    assert!(matches!(load(&path, "ugv", &lin()), Err(ModelError::WrongKind { .. })));

    let mut other_version = good.clone();
    other_version[8] = 9; // the version's varint follows the 8 magic bytes
    assert!(matches!(
        decode_model(&other_version),
        Err(ModelError::Version { found: 9, expected: 2 })
    ));

    let mut magic = good.clone();
    magic[0] = b'X';
    assert_eq!(decode_model(&magic), Err(ModelError::Magic));
    assert_eq!(decode_model(b"HST"), Err(ModelError::Magic));

    for cut in [9, good.len() / 2, good.len() - 1] {
        assert!(
            matches!(decode_model(&good[..cut]), Err(ModelError::Corrupt(_))),
            "truncated at {cut}"
        );
    }
    let mut trailing = good.clone();
    trailing.push(0);
    assert!(matches!(decode_model(&trailing), Err(ModelError::Corrupt(_))));

    let mut short = model();
    short.weights.pop();
    let err = short.check("uav", &lin()).expect_err("12 weights");
    assert!(matches!(err, ModelError::Features { .. }), "{err}");
    let mut renamed = model();
    if let Architecture::Linear { features, .. } = &mut renamed.arch {
        features.pop();
    }
    assert!(matches!(renamed.check("uav", &lin()), Err(ModelError::Features { .. })));
    let mut other_set = model();
    if let Architecture::Linear { feature_set, .. } = &mut other_set.arch {
        *feature_set = "td-moves-v0".into();
    }
    assert!(matches!(
        other_set.check("uav", &lin()),
        Err(ModelError::Features { .. })
    ));
    let mut nan = model();
    nan.weights[0] = f64::NAN;
    assert!(matches!(nan.check("uav", &lin()), Err(ModelError::Corrupt(_))));

    assert!(matches!(
        load(&dir.path().join("none.bin"), "uav", &lin()),
        Err(ModelError::Io { .. })
    ));
}

const TEAM: &str = "[[team]]\nkind = \"uav\"\ncount = 2\n[[team]]\nkind = \"ugv\"\ncount = 1\n";

/// A team's model files are read from where the config resolved them, and checked by kind.
///
/// One for another kind is refused, naming the entry's key.
#[test]
fn team_model_is_loaded_and_checked_against_the_kind() {
    let dir = tempfile::tempdir().expect("tempdir");
    let weights = vec![0.5; FEATURES];
    let m = TdModel::linear("uav", weights.clone(), TrainingMeta::default());
    save(&dir.path().join("models/uav.bin"), &m).expect("save");
    let text = TEAM.replace(
        "kind = \"uav\"\ncount = 2",
        "kind = \"uav\"\ncount = 2\npolicy = \"td\"\nmodel = \"models/uav.bin\"",
    );
    let s = Scenario::from_toml(&text, dir.path(), &["td.value=\"linear\"".into()]).expect("valid");
    let models = load_team(&s).expect("loads");
    assert_eq!(models.len(), 2);
    assert_eq!(models[0].as_ref().map(|m| &m.weights), Some(&weights));
    assert_eq!(models[1], None);
    assert_eq!(load_entry(&s, 0).expect("entry 0"), models[0]);

    let wrong = text.replace(
        "kind = \"ugv\"\ncount = 1",
        "kind = \"ugv\"\ncount = 1\npolicy = \"td\"\nmodel = \"models/uav.bin\"",
    );
    let s = Scenario::from_toml(&wrong, dir.path(), &["td.value=\"linear\"".into()]).expect("the config is valid");
    let err = ConfigError::from(load_team(&s).expect_err("a uav model for ugvs"));
    assert_eq!(err.path, "team[1].model");
    assert!(err.message.contains("kind `uav`, not `ugv`"), "{err}");
}

/// A missing model file is one line naming the key, the file as written and the problem.
///
/// It prints as the config error it is.
#[test]
fn missing_team_model_names_its_key_and_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let text = TEAM.replace(
        "kind = \"uav\"\ncount = 2",
        "kind = \"uav\"\ncount = 2\npolicy = \"td\"\nmodel = \"missing.bin\"",
    );
    let s = Scenario::from_toml(&text, dir.path(), &[]).expect("the config is valid");
    let err = load_team(&s).expect_err("no such file");
    assert!(matches!(err.source, ModelError::Io { .. }), "{err}");
    let line = err.to_string();
    let resolved = dir.path().join("missing.bin");
    assert!(
        line.starts_with(&format!("team[0].model: missing.bin: {}: ", resolved.display())),
        "{line}"
    );
    assert_eq!(line.lines().count(), 1, "{line}");
    let config = ConfigError::from(err);
    assert_eq!(config.path, "team[0].model");
    assert_eq!(config.to_string(), line, "prints as the config error");
}

/// A network model is refused, in one line naming what differs, by a scenario asking for
/// another width, for the linear function, or for another input layout; a model file of
/// another version is named as such.
#[test]
fn a_model_of_another_architecture_or_version_is_refused() {
    let td = TdConfig::default();
    let arch = Architecture::for_config(&td);
    let net = TdModel::new("ugv", arch.clone(), vec![0.1; arch.params()], TrainingMeta::default());
    net.check("ugv", &td).expect("fits the default [td]");
    let narrow = TdConfig {
        hidden: 16,
        ..TdConfig::default()
    };
    let err = net.check("ugv", &narrow).expect_err("another width").to_string();
    assert_eq!(
        err,
        format!("architecture mismatch: the model is network {INPUT_SET} ({INPUTS} inputs, 32 hidden); the scenario's [td] asks for network {INPUT_SET} ({INPUTS} inputs, 16 hidden)")
    );
    let err = net.check("ugv", &lin()).expect_err("linear").to_string();
    assert!(err.contains("asks for linear td-moves-v1 (13 features)"), "{err}");
    let mut inputs = net.clone();
    inputs.arch = Architecture::Network {
        input_set: "td-ego-v0".into(),
        inputs: 40,
        hidden: 32,
    };
    let err = inputs.check("ugv", &td).expect_err("another input set").to_string();
    assert!(err.contains("td-ego-v0 (40 inputs, 32 hidden)"), "{err}");
    let mut short = net.clone();
    short.weights.pop();
    assert!(short
        .check("ugv", &td)
        .expect_err("one short")
        .to_string()
        .contains("parameters"));

    // A version 1 file (the linear weights this build no longer reads).
    let mut v1 = encode_model(&net).expect("encode");
    v1[8] = 1;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("old.bin");
    std::fs::write(&path, &v1).expect("write");
    let err = load(&path, "ugv", &td).expect_err("version 1").to_string();
    assert_eq!(err, "model format version 1; this build reads version 2");
}

#[test]
fn training_seed_overlap_is_detected() {
    let m = model();
    assert!(!m.meta.overlaps(1, 20));
    assert!(m.meta.overlaps(1_000_002, 1_000_010));
    assert!(!TrainingMeta::default().overlaps(0, u64::MAX));
}
