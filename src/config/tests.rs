//! Tests of parsing, validation and overrides.

use super::*;

const BASE: &str = r#"
seed = 3
[world]
width = 32
height = 24
[[team]]
kind = "uav"
count = 2
[[team]]
kind = "ugv"
count = 1
"#;

fn parse(extra: &[&str]) -> Result<Scenario, ConfigError> {
    let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(BASE, Path::new("/nonexistent"), &o)
}

#[test]
fn base_parses_and_expands_team() {
    let s = parse(&[]).expect("valid");
    assert_eq!(s.team_size(), 3);
    assert_eq!(s.kinds.len(), 2);
    assert_eq!(s.kind_of(2).name, "ugv");
    assert!(s.agents.iter().all(|a| a.start.x < 32 && a.start.y < 24));
}

#[test]
fn default_scenario_is_valid() {
    let s = Scenario::default_with(&[]).expect("default");
    assert!(s.team_size() >= 4);
}

/// Every bad config names its key path.
#[test]
fn bad_configs_name_their_key_path() {
    let cases: &[(&[&str], &str)] = &[
        (&["world.baseline=1.5"], "world.baseline"),
        (&["world.width=2"], "world.width"),
        (&["world.gaussians=[5, 2]"], "world.gaussians"),
        (&["world.sigma=[0.1, 0.05]"], "world.sigma"),
        (&["world.correlation=1.2"], "world.correlation"),
        (&["world.targets=0"], "world.targets"),
        (&["world.prior=\"maybe\""], "world.prior"),
        (&["world.colour=3"], "world.colour"),
        (&["team[1].count=0"], "team[1].count"),
        (&["team[0].kind=\"hovercraft\""], "team[0].kind"),
        (&["team[0].policy=\"psychic\""], "team[0].policy"),
        (&["comms.loss=-0.1"], "comms.loss"),
        (&["comms.loss=\"lots\""], "comms.loss"),
        (
            &["comms.burst={ enter = 0.1, leave = 2.0, loss = 0.5 }"],
            "comms.burst.leave",
        ),
        (&["runtime.mode=\"threads\""], "runtime.mode"),
        (&["belief.confirm=1.0"], "belief.confirm"),
        (&["decompose.tile=0"], "decompose.tile"),
        (&["ergodic.coefficients=1"], "ergodic.coefficients"),
        (&["ergodic.bands=\"some\""], "ergodic.bands"),
        (&["ergodic.leak=1.5"], "ergodic.leak"),
        (&["ergodic.modes=3"], "ergodic.modes"),
        (&["hedac.alpha=0"], "hedac.alpha"),
        (&["hedac.iterations=0"], "hedac.iterations"),
        (&["hedac.resolution=4"], "hedac.resolution"),
        (&["hedac.target=\"truth\""], "hedac.target"),
        (&["max_ticks=0"], "max_ticks"),
        (&["speed=3"], "speed"),
        (
            &["faults=[{ kind = \"kill\", agent = 9, tick = 3 }]"],
            "faults[0].agent",
        ),
        (&["td.alpha=0"], "td.alpha"),
        (&["td.gamma=1.0"], "td.gamma"),
        (&["td.lambda=1.5"], "td.lambda"),
        (&["td.epsilon=0.05", "td.epsilon_min=0.1"], "td.epsilon_min"),
        (&["td.epsilon_decay=0"], "td.epsilon_decay"),
        (&["td.trace=\"dutch\""], "td.trace"),
        (&["td.reward.step=-1"], "td.reward.step"),
        (&["td.reward.bonus=1"], "td.reward.bonus"),
        (&["td.beta=1"], "td.beta"),
        (&["team[0].model=\"uav.bin\""], "team[0].model"),
    ];
    for (overrides, path) in cases {
        let err = parse(overrides).expect_err(&format!("{overrides:?} should fail"));
        assert!(
            err.path.starts_with(path),
            "{overrides:?}: expected path {path}, got `{err}`"
        );
    }
}

/// An unknown key is named once, whatever table holds it.
///
/// A regression test for paths that repeated the key's last segment (`comms.los.los`,
/// `world.foo.foo`).
#[test]
fn unknown_keys_are_named_once() {
    let team = "[[team]]\nkind = \"uav\"\ncount = 2\n[[team]]\nkind = \"ugv\"\ncount = 1\n";
    let cases = [
        (format!("[comms]\nlos = 0.1\n{team}"), "comms.los"),
        (format!("[world.foo]\nx = 1\n{team}"), "world.foo"),
        (format!("speed = 3\n{team}"), "speed"),
        (format!("[td.reward]\nbonus = 1\n{team}"), "td.reward.bonus"),
        (
            "[[team]]\nkind = \"uav\"\ncount = 2\n[[team]]\nkind = \"ugv\"\ncuont = 1\n".to_string(),
            "team[1].cuont",
        ),
        (
            format!("{team}[[faults]]\nkind = \"kill\"\nagent = 0\ntick = 1\nwhen = 2\n"),
            "faults[0].when",
        ),
        (format!("[comms]\ncomms = 1\n{team}"), "comms.comms"),
    ];
    for (text, path) in &cases {
        let err = Scenario::from_toml(text, Path::new("/nonexistent"), &[]).expect_err(path);
        assert_eq!(err.path, *path, "{err}");
        assert!(err.message.starts_with("unknown key, expected "), "{err}");
    }
    let exact = [
        (
            format!("[comms]\nlos = 0.1\n{team}"),
            "comms.los: unknown key, expected one of `loss`, `delay`, `jitter`, `range`, `bandwidth`, `burst` in `comms`",
        ),
        (
            format!("[world.foo]\nx = 1\n{team}"),
            "world.foo: unknown key, expected one of `width`, `height`, `gaussians`, `sigma`, `correlation`, \
             `baseline`, `targets`, `prior`, `prior_noise`, `start`, `canopy`, `decoys` in `world`",
        ),
        (
            "[[team]]\nkind = \"uav\"\ncount = 2\n[[team]]\nkind = \"ugv\"\ncuont = 1\n".to_string(),
            "team[1].cuont: unknown key, expected one of `kind`, `count`, `policy`, `model` in `team`",
        ),
    ];
    for (text, message) in &exact {
        let err = Scenario::from_toml(text, Path::new("/nonexistent"), &[]).expect_err(message);
        assert_eq!(err.to_string(), *message);
    }
    let kind =
        "name = \"x\"\nspeed = 1\n[sensor]\nradius = 1\nspread = 1.0\nnoise = 0.1\ndetect = 0.5\nfalse_alarm = 0.0\n";
    let err = parse_kind(&format!("{kind}lens = 2\n")).expect_err("unknown sensor key");
    assert_eq!(err.path, "sensor.lens", "{err}");
}

/// `world.start = "spread"` puts every agent on its own cell of a lattice over the whole map.
///
/// Here 1,000 agents on 256×128; the default deploys them along the bottom edge.
#[test]
fn spread_start_puts_agents_on_distinct_cells_over_the_map() {
    let s = Scenario::default_with(&[
        "world.width=256".into(),
        "world.height=128".into(),
        "team[0].count=500".into(),
        "team[1].count=500".into(),
        "world.start=\"spread\"".into(),
    ])
    .expect("scenario");
    let cells: std::collections::BTreeSet<(i32, i32)> = s.agents.iter().map(|a| (a.start.x, a.start.y)).collect();
    assert_eq!(cells.len(), 1000, "distinct cells");
    assert!(s
        .agents
        .iter()
        .all(|a| (0..256).contains(&a.start.x) && (0..128).contains(&a.start.y)));
    let ys: std::collections::BTreeSet<i32> = s.agents.iter().map(|a| a.start.y).collect();
    assert!(
        ys.len() > 10 && *ys.iter().next_back().unwrap_or(&0) > 100,
        "rows over the map: {ys:?}"
    );
    let edge = Scenario::default_with(&[]).expect("scenario");
    assert!(edge.agents.iter().all(|a| a.start.y == 0));
}

/// The coverage policies are available, with their sections' defaults.
///
/// An unavailable policy (if this build lacks any) gets an error that lists the available ones.
#[test]
fn coverage_policies_are_available() {
    let s = parse(&[
        "team[0].policy=\"ergodic\"",
        "team[1].policy=\"hedac\"",
        "ergodic.coefficients=12",
    ])
    .expect("ergodic and hedac are available");
    assert_eq!(s.agents[0].policy, PolicyKind::Ergodic);
    assert_eq!(s.config.ergodic.coefficients, 12);
    assert_eq!(s.config.hedac, HedacConfig::default());
    if let Some(missing) = PolicyKind::ALL.iter().find(|p| !p.is_available()) {
        let err = parse(&[&format!("team[0].policy=\"{}\"", missing.name())]).expect_err("unavailable");
        assert_eq!(err.path, "team[0].policy");
        assert!(err.message.contains("ergodic, hedac, greedy"), "{err}");
    }
}

/// Serde and strum derive the same name for each policy, and messages list them from the registry.
///
/// Serde reads and writes configs and reports; strum gives the names, parsing and the list.
#[test]
fn policy_names_derive_from_the_variants() {
    for &p in PolicyKind::ALL {
        assert_eq!(serde_json::to_string(&p).expect("json"), format!("\"{}\"", p.name()));
        assert_eq!(PolicyKind::parse(p.name()), Some(p));
    }
    assert_eq!(PolicyKind::names(), "td, ergodic, hedac, greedy, lawnmower, random");
    assert_eq!(
        PolicyKind::available_names(),
        PolicyKind::names(),
        "every policy is built in"
    );
    assert_eq!(PolicyKind::parse("psychic"), None);
    assert_eq!(PolicyKind::parse("TD"), None, "names are exact");
    let err = parse(&["team[0].policy=\"psychic\""]).expect_err("unknown policy");
    assert_eq!(
        err.to_string(),
        "team[0].policy: unknown variant `psychic`, expected one of `td`, `ergodic`, `hedac`, `greedy`, \
         `lawnmower`, `random` in `team.policy`"
    );
}

#[test]
fn range_errors_state_the_allowed_range() {
    let err = parse(&["comms.loss=2"]).expect_err("out of range");
    assert_eq!(err.path, "comms.loss");
    assert!(err.message.contains("0..=1"), "{err}");
}

#[test]
fn bad_kind_file_names_kind_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir_all(dir.path().join("agents")).expect("mkdir");
    std::fs::write(
        dir.path().join("agents/blimp.toml"),
        "name = \"blimp\"\nspeed = 0\n[sensor]\nradius = 2\nspread = 1.0\nnoise = 0.1\ndetect = 0.9\nfalse_alarm = 0.01\n",
    )
    .expect("write");
    let text = BASE.replace("kind = \"ugv\"", "kind = \"blimp\"");
    let err = Scenario::from_toml(&text, dir.path(), &[]).expect_err("speed 0");
    assert!(err.path.starts_with("team[1].kind"), "{err}");
    assert!(err.path.contains("speed"), "{err}");
}

/// A model file is resolved against the config's folder and not read.
///
/// A file that does not exist is no config error: reading and checking it is
/// `model::load_team`'s, tested in `model`.
#[test]
fn team_model_path_is_resolved_against_the_config_folder() {
    let text = BASE.replace(
        "kind = \"uav\"\ncount = 2",
        "kind = \"uav\"\ncount = 2\npolicy = \"td\"\nmodel = \"models/missing.bin\"",
    );
    let s = Scenario::from_toml(&text, Path::new("/configs"), &[]).expect("valid");
    assert_eq!(
        s.model_files,
        vec![Some(PathBuf::from("/configs/models/missing.bin")), None]
    );
    assert_eq!(
        s.config.team[0].model,
        Some(PathBuf::from("models/missing.bin")),
        "as written"
    );
    let json = serde_json::to_string(&s).expect("json");
    let back: Scenario = serde_json::from_str(&json).expect("back");
    assert_eq!(back, s, "the model files travel with the scenario");
}

#[test]
fn overrides_apply_to_nested_keys() {
    let s = parse(&["comms.loss=0.25", "team[0].count=5", "runtime.mode=processes"]).expect("ok");
    assert_eq!(s.config.comms.loss, 0.25);
    assert_eq!(s.team_size(), 6);
    assert_eq!(s.config.runtime.mode, RuntimeMode::Processes);
}

/// The canopy's and decoys' keys, and a sensor's occlusion and discrimination, name their path
/// and range; without them the config is today's, and is written without them.
#[test]
fn canopy_decoy_and_sensor_cover_keys_are_checked() {
    let path_of = |sets: &[&str]| parse(sets).expect_err("out of range").path;
    assert_eq!(path_of(&["world.canopy.cover=0.95"]), "world.canopy.cover");
    assert_eq!(path_of(&["world.canopy.patches=[0, 3]"]), "world.canopy.patches");
    assert_eq!(path_of(&["world.canopy.patches=[5, 3]"]), "world.canopy.patches");
    let err = parse(&["world.width=4", "world.height=4", "world.targets=6", "world.decoys=11"]).expect_err("too many");
    assert_eq!(err.path, "world.decoys");
    assert!(err.message.contains("0..=width*height-targets"), "{err}");
    let ok = parse(&["world.canopy.cover=0.35", "world.decoys=6"]).expect("in range");
    assert_eq!((ok.config.world.canopy.cover, ok.config.world.decoys), (0.35, 6));
    let plain = parse(&["world.canopy.cover=0", "world.decoys=0"]).expect("the world without");
    let json = serde_json::to_string(&plain.config.world).expect("json");
    assert!(!json.contains("canopy") && !json.contains("decoys"), "{json}");
    let bare = crate::config::parse_kind(
        "name = \"k\"\nspeed = 1\n[sensor]\nradius = 1\nspread = 1.0\nnoise = 0.1\ndetect = 0.9\nfalse_alarm = 0.01\n",
    )
    .expect("a kind without the keys");
    assert_eq!((bare.sensor.occlusion, bare.sensor.discrimination), (0.0, 1.0));
    let json = serde_json::to_string(&bare).expect("json");
    assert!(
        !json.contains("occlusion") && !json.contains("discrimination"),
        "{json}"
    );
}

#[test]
fn a_kind_file_with_occlusion_out_of_range_names_the_kind_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir_all(dir.path().join("agents")).expect("mkdir");
    for (key, value) in [("occlusion", "1.5"), ("discrimination", "-0.1")] {
        std::fs::write(
            dir.path().join("agents/mast.toml"),
            format!(
                "name = \"mast\"\nspeed = 1\n[sensor]\nradius = 2\nspread = 1.0\nnoise = 0.1\ndetect = 0.9\nfalse_alarm = 0.01\n{key} = {value}\n"
            ),
        )
        .expect("write");
        let text = BASE.replace("kind = \"ugv\"", "kind = \"mast\"");
        let err = Scenario::from_toml(&text, dir.path(), &[]).expect_err("out of range");
        assert!(err.path.starts_with("team[1].kind"), "{err}");
        assert!(err.path.ends_with(&format!("sensor.{key}")), "{err}");
        assert!(err.message.contains("0..=1"), "{err}");
    }
}
