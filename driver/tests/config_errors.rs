//! Bad `[driver]` sections must be refused with the dotted key that is wrong and a reason, never
//! accepted with a silently ignored key and never a panic.

use driver::{ConfigError, Driver, DriverConfig};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Scenario {
    driver: DriverConfig,
}

fn parse(toml_text: &str) -> Result<DriverConfig, String> {
    toml::from_str::<Scenario>(toml_text)
        .map(|s| s.driver)
        .map_err(|e| e.to_string())
}

fn build_err(toml_text: &str) -> ConfigError {
    let cfg = parse(toml_text).expect("parses");
    let e = Driver::new(&cfg, 27.0, 0).expect_err("must be refused");
    assert_eq!(
        cfg.validate().err().as_ref(),
        Some(&e),
        "validate() and new() agree"
    );
    e
}

#[test]
fn unknown_keys_and_kinds_are_parse_errors_naming_them() {
    let e =
        parse("[driver]\nkind = \"torque-step\"\namplitude_nm = 2\nampltude_nm = 3\n").unwrap_err();
    assert!(e.contains("ampltude_nm"), "{e}");
    let e = parse("[driver]\nkind = \"torque-stpe\"\n").unwrap_err();
    assert!(
        e.contains("torque-stpe") && e.contains("torque-step"),
        "{e}"
    );
    let e = parse("[driver]\nkind = \"torque-step\"\namplitude_nm = \"big\"\n").unwrap_err();
    assert!(e.contains("amplitude_nm"), "{e}");
}

#[test]
fn missing_kind_and_missing_required_keys_are_named() {
    assert_eq!(build_err("[driver]\namplitude_nm = 2\n").key, "driver.kind");
    assert_eq!(
        build_err("[driver]\nkind = \"torque-step\"\n").key,
        "driver.amplitude_nm"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"torque-sine\"\namplitude_nm = 1\n").key,
        "driver.frequency_hz"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"table\"\nquantity = \"torque\"\n").key,
        "driver.points"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"csv\"\nquantity = \"angle\"\n").key,
        "driver.file"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"path-follow\"\n").key,
        "driver.path"
    );
}

#[test]
fn a_key_the_kind_does_not_take_is_refused() {
    let e = build_err("[driver]\nkind = \"torque-step\"\namplitude_nm = 2\nfrequency_hz = 1\n");
    assert_eq!(e.key, "driver.frequency_hz");
    assert!(
        e.reason.contains("torque-step") && e.reason.contains("hold_s"),
        "{}",
        e.reason
    );
    // Arm gains are meaningless for a torque profile.
    assert_eq!(build_err("[driver]\nkind = \"torque-sine\"\namplitude_nm = 1\nfrequency_hz = 1\narm_kp_nm_rad = 5\n").key, "driver.arm_kp_nm_rad");
    assert_eq!(
        build_err("[driver]\nkind = \"table\"\nquantity = \"torque\"\npoints = [[0, 1]]\narm_ki_nm_rad_s = 5\n").key,
        "driver.arm_ki_nm_rad_s"
    );
    // Degrees for a torque table, length for the fixed ISO course, edge time for a sine.
    assert_eq!(build_err("[driver]\nkind = \"table\"\nquantity = \"torque\"\npoints = [[0, 1]]\nangle_unit = \"rad\"\n").key, "driver.angle_unit");
    assert_eq!(
        build_err(
            "[driver]\nkind = \"path-follow\"\npath = \"double-lane-change\"\nlength_m = 80\n"
        )
        .key,
        "driver.length_m"
    );
    assert_eq!(build_err("[driver]\nkind = \"torque-lane-change\"\namplitude_nm = 2\nperiod_s = 2\nramp_s = 0.1\n").key, "driver.ramp_s");
}

#[test]
fn non_finite_and_negative_numbers_are_refused() {
    let e = build_err("[driver]\nkind = \"torque-step\"\namplitude_nm = nan\n");
    assert!(
        e.key == "driver.amplitude_nm" && e.reason.contains("finite"),
        "{e}"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"angle-step\"\namplitude_deg = 90\nramp_s = -0.1\n").key,
        "driver.ramp_s"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"angle-step\"\namplitude_deg = 90\nhold_s = inf\n").key,
        "driver.hold_s"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"torque-sine\"\namplitude_nm = 1\nfrequency_hz = 0\n").key,
        "driver.frequency_hz"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"sine-with-dwell\"\namplitude_deg = 0\n").key,
        "driver.amplitude_deg"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"sine-with-dwell\"\namplitude_deg = 50\ndwell_s = -1\n").key,
        "driver.dwell_s"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"hands-off\"\nspeed_kmh = -5\n").key,
        "driver.speed_kmh"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"hands-off\"\ntorque_noise_sigma_nm = -1\n").key,
        "driver.torque_noise_sigma_nm"
    );
    assert_eq!(build_err("[driver]\nkind = \"angle-sine\"\namplitude_deg = 1\nfrequency_hz = 1\narm_torque_limit_nm = 0\n").key, "driver.arm_torque_limit_nm");
    assert_eq!(build_err("[driver]\nkind = \"path-follow\"\npath = \"single-lane-change\"\nwheelbase_m = 2\ncg_to_rear_axle_m = 3\n").key, "driver.cg_to_rear_axle_m");
    // A non-finite initial speed from the vehicle section is named too.
    let cfg = parse("[driver]\nkind = \"hands-off\"\n").unwrap();
    assert_eq!(
        Driver::new(&cfg, f64::NAN, 0).err().unwrap().key,
        "driver.speed_kmh"
    );
}

#[test]
fn inconsistent_profiles_are_refused() {
    // A half-integer number of cycles only, so the sine ends at zero.
    assert_eq!(
        build_err(
            "[driver]\nkind = \"torque-sine\"\namplitude_nm = 1\nfrequency_hz = 1\ncycles = 1.3\n"
        )
        .key,
        "driver.cycles"
    );
    // A ramp final value on the wrong side is never reached.
    assert_eq!(
        build_err("[driver]\nkind = \"torque-ramp\"\nrate_nm_s = 2\namplitude_nm = -3\n").key,
        "driver.amplitude_nm"
    );
    assert_eq!(
        build_err("[driver]\nkind = \"torque-ramp\"\nrate_nm_s = 0\n").key,
        "driver.rate_nm_s"
    );
    // Pulse edges longer than a quarter period do not fit.
    assert_eq!(build_err("[driver]\nkind = \"torque-lane-change\"\nshape = \"pulse-pair\"\namplitude_nm = 2\nperiod_s = 2\nramp_s = 0.6\n").key, "driver.ramp_s");
    // release_s without hold_s would never be used.
    assert_eq!(
        build_err("[driver]\nkind = \"torque-step\"\namplitude_nm = 2\nrelease_s = 0.2\n").key,
        "driver.release_s"
    );
}

#[test]
fn table_times_must_increase_and_the_bad_point_is_named() {
    let e = build_err(
        "[driver]\nkind = \"table\"\nquantity = \"torque\"\npoints = [[0, 0], [1, 2], [1, 3]]\n",
    );
    assert_eq!(e.key, "driver.points[2]");
    assert!(e.reason.contains("increase"), "{}", e.reason);
    assert_eq!(
        build_err("[driver]\nkind = \"table\"\nquantity = \"torque\"\npoints = []\n").key,
        "driver.points[0]"
    );
    assert_eq!(
        build_err(
            "[driver]\nkind = \"table\"\nquantity = \"angle\"\npoints = [[0, 0], [1, nan]]\n"
        )
        .key,
        "driver.points[1]"
    );
}

#[test]
fn csv_errors_name_the_file_and_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.csv");
    let cfg = DriverConfig {
        kind: Some(driver::DriverKind::Csv),
        quantity: Some(driver::Quantity::Torque),
        file: Some(missing.clone()),
        ..Default::default()
    };
    let e = Driver::new(&cfg, 27.0, 0).err().unwrap();
    assert_eq!(e.key, "driver.file");
    assert!(e.reason.contains("nope.csv"), "{}", e.reason);

    let cases = [
        ("t,torque\n0,0\n1,1\n2,x\n", "line 4"),
        ("0,0\n1\n", "line 2"),
        ("0,0\n# comment\n2,1\n1,2\n", "line 4"),
        ("t,v\n", "no points"),
        ("0,0\n1,inf\n", "line 2"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let f = dir.path().join(format!("bad{i}.csv"));
        std::fs::write(&f, text).unwrap();
        let e = Driver::new(
            &DriverConfig {
                file: Some(f),
                ..cfg.clone()
            },
            27.0,
            0,
        )
        .err()
        .unwrap();
        assert_eq!(e.key, "driver.file");
        assert!(
            e.reason.contains(&format!("bad{i}.csv")) && e.reason.contains(want),
            "case {i}: {}",
            e.reason
        );
    }
}
