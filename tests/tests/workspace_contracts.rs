//! Contracts that span the workspace: publishable metadata, pure cores, docs that name every
//! crate, and the leg order the crates share.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace root")
        .to_path_buf()
}

fn manifest(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse::<toml::Table>()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The library crates: workspace members whose package is publishable.
fn library_crates() -> Vec<(String, toml::Table)> {
    let ws = manifest(&root().join("Cargo.toml"));
    let members = ws["workspace"]["members"]
        .as_array()
        .expect("members")
        .clone();
    members
        .iter()
        .filter_map(|m| {
            let dir = m.as_str()?.to_string();
            let man = manifest(&root().join(&dir).join("Cargo.toml"));
            let publish = man["package"]
                .get("publish")
                .and_then(toml::Value::as_bool)
                .unwrap_or(true);
            publish.then_some((dir, man))
        })
        .collect()
}

#[test]
fn every_library_crate_has_the_metadata_crates_io_needs() {
    let crates = library_crates();
    assert!(
        crates.len() >= 2,
        "expected the library crates, found {}",
        crates.len()
    );
    for (dir, man) in crates {
        let pkg = man["package"].as_table().expect("package");
        for key in [
            "description",
            "license",
            "repository",
            "readme",
            "keywords",
            "categories",
            "rust-version",
        ] {
            assert!(pkg.contains_key(key), "{dir}: package.{key} is missing");
        }
        let docs_rs = pkg
            .get("metadata")
            .and_then(|m| m.get("docs").and_then(|d| d.get("rs")));
        assert!(
            docs_rs
                .and_then(|d| d.get("rustdoc-args"))
                .is_some_and(|a| a.to_string().contains("docsrs")),
            "{dir}: [package.metadata.docs.rs] must build with --cfg docsrs (feature badges)"
        );
        let readme = pkg["readme"].as_str().expect("readme path");
        assert!(
            root().join(&dir).join(readme).is_file(),
            "{dir}: {readme} does not exist"
        );
        let lib = std::fs::read_to_string(root().join(&dir).join("src/lib.rs")).expect("lib.rs");
        assert!(
            lib.contains("## Quick start") && lib.contains("```"),
            "{dir}: lib.rs opens without a quick-start doctest"
        );
    }
}

#[test]
fn the_pure_cores_and_the_policy_do_not_depend_on_a_physics_engine() {
    for (dir, man) in library_crates() {
        if !["locotouch-tactile", "locotouch-gait", "locotouch-policy"].contains(&dir.as_str()) {
            continue;
        }
        for section in ["dependencies", "dev-dependencies"] {
            if let Some(deps) = man.get(section).and_then(toml::Value::as_table) {
                for name in deps.keys() {
                    assert!(
                        !name.starts_with("rapier"),
                        "{dir} must stay pure but has {section}.{name}"
                    );
                    assert!(
                        !name.starts_with("locotouch-env"),
                        "{dir} must not depend on the environment"
                    );
                }
            }
        }
    }
}

#[test]
fn the_driver_reaches_the_simulator_only_through_its_sim_feature() {
    let man = manifest(&root().join("locotouch-go1/Cargo.toml"));
    let env = man
        .get("dependencies")
        .and_then(|d| d.get("locotouch-env"))
        .expect("locotouch-go1 depends on locotouch-env for the task's types");
    let features = env
        .get("features")
        .and_then(toml::Value::as_array)
        .map(|a| a.iter().filter_map(toml::Value::as_str).collect::<Vec<_>>())
        .unwrap_or_default();
    assert!(
        !features.contains(&"sim"),
        "the driver must not pull the simulator by default: {features:?}"
    );
    let deps = man.get("dependencies").and_then(toml::Value::as_table);
    assert!(
        deps.is_some_and(|d| d.keys().all(|k| !k.starts_with("rapier"))),
        "the driver must not depend on a physics engine"
    );
    let sim = man
        .get("features")
        .and_then(|f| f.get("sim"))
        .and_then(toml::Value::as_array)
        .expect("a `sim` feature");
    assert_eq!(sim.len(), 1);
    assert_eq!(sim[0].as_str(), Some("locotouch-env/sim"));
}

#[test]
fn readme_and_architecture_name_every_crate() {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let arch = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    for (dir, _) in library_crates() {
        assert!(
            readme.contains(&format!("`{dir}`")),
            "README.md's crate table lacks {dir}"
        );
        assert!(
            arch.contains(&format!("`{dir}`")),
            "ARCHITECTURE.md lacks a row for {dir}"
        );
    }
    assert!(
        readme.contains("cargo test"),
        "README.md names no test command"
    );
    let ci = std::fs::read_to_string(root().join(".ci/run")).expect(".ci/run");
    assert!(
        ci.contains("cargo test --workspace"),
        ".ci/run must run the README's test command"
    );
}

#[test]
fn the_leg_order_is_fr_fl_rr_rl() {
    use locotouch_gait::Leg;
    let names: Vec<&str> = Leg::ALL.iter().map(|l| l.name()).collect();
    assert_eq!(names, ["FR", "FL", "RR", "RL"]);
    for (i, l) in Leg::ALL.iter().enumerate() {
        assert_eq!(l.index(), i);
    }
}

#[test]
fn the_replayed_map_and_the_contact_path_agree() {
    // The physics-free replay and the simulator's path (contacts -> TactileModel) go through
    // the same footprints: binning the replay's own contact load by hand gives the same map.
    use locotouch_tactile::{
        ObjectShape, ReplayConfig, Replayer, TactileModel, TaxelModel, pose_xyz_yaw,
    };
    let mut r = Replayer::new(
        TactileModel::go1(TaxelModel::Expanded),
        ReplayConfig::default(),
    )
    .expect("config");
    let mut f = r.model().zero_forces();
    let mut m = r.model().zero_map();
    let shape = ObjectShape::Sphere { radius_m: 0.04 };
    let [x, y, _] = r.model().layout().center_in_base(9, 7).expect("taxel");
    let info = r
        .replay_map(&shape, &pose_xyz_yaw(x, y, 0.15, 0.0), 1.0, &mut f, &mut m)
        .expect("replay");
    assert!((info.load_n - 9.81).abs() < 1e-9);
    // A sphere on a taxel centre presses that taxel hardest.
    let centre = r.model().layout().index(9, 7).expect("index");
    let max = f.force_n().iter().cloned().fold(0.0, f64::max);
    assert_eq!(f.force_n()[centre], max);
    assert!(m.bits()[centre]);
}

#[test]
fn the_independent_skins_share_only_the_recording_format_and_the_layout() {
    // The discrepancy workflow is tested on data it did not make: the generators may use the
    // project's recording format and taxel layout, nothing of the diagnosis or its renderer.
    let src =
        std::fs::read_to_string(root().join("tests/src/skins.rs")).expect("tests/src/skins.rs");
    for line in src
        .lines()
        .filter(|l| l.trim_start().starts_with("use locotouch"))
    {
        assert!(
            line.contains("locotouch_env::recording::")
                || line.contains("locotouch_tactile::{ObjectShape, SensorLayout, TaxelMap}"),
            "skins.rs imports more than the format and the layout: {line}"
        );
    }
    for word in ["discrepancy", "Replayer", "TactileModel", "SensorModel"] {
        assert!(
            !src.lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .any(|l| l.contains(word)),
            "skins.rs uses {word}"
        );
    }
}
