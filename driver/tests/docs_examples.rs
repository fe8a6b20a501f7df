//! Every ```toml example in docs/driver.md must parse as a scenario's `[driver]` section and build
//! a driver, so the documented shapes (which the bundled scenarios copy) cannot drift from the code.

use driver::{Driver, DriverConfig, DriverKind};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Scenario {
    driver: DriverConfig,
}

#[test]
fn every_documented_driver_example_builds() {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/driver.md")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut kinds = Vec::new();
    for block in doc.split("```toml\n").skip(1) {
        let text = block.split("```").next().unwrap();
        let mut cfg = toml::from_str::<Scenario>(text)
            .unwrap_or_else(|e| panic!("{e}\n{text}"))
            .driver;
        if cfg.kind == Some(DriverKind::Csv) {
            // The example's file is relative to a scenario folder: provide one.
            let rel = cfg.file.clone().unwrap();
            std::fs::create_dir_all(dir.path().join(rel.parent().unwrap())).unwrap();
            std::fs::write(dir.path().join(&rel), "t,torque\n0,0\n1,2\n").unwrap();
            cfg.resolve_paths(dir.path());
        }
        Driver::new(&cfg, 27.0, 0).unwrap_or_else(|e| panic!("{e}\n{text}"));
        kinds.push(cfg.kind.unwrap());
    }
    // One example at least for each kind.
    for k in [
        DriverKind::HandsOff,
        DriverKind::TorqueStep,
        DriverKind::TorqueRamp,
        DriverKind::TorqueSine,
        DriverKind::TorqueLaneChange,
        DriverKind::AngleStep,
        DriverKind::AngleRamp,
        DriverKind::AngleSine,
        DriverKind::SineWithDwell,
        DriverKind::Table,
        DriverKind::Csv,
        DriverKind::PathFollow,
    ] {
        assert!(
            kinds.contains(&k),
            "docs/driver.md has no example of {}",
            k.name()
        );
    }
}
