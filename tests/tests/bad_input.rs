//! Bad input never gets past the front door as a crash (issue 7, item 7): scenario and
//! parameter files with syntax errors, wrong types, NaN, negative or absurd physical values,
//! unknown keys, missing files, binary garbage, an unwritable output directory and a full disk
//! all end with exit status 2 and one line per problem naming the file and the key, never a
//! panic backtrace; a bad scenario is refused before anything is started (no run directory).
//!
//! Also here: the sample checksum against a million seeded random corruptions, and the
//! properties of the cargo-fuzz targets (`fuzz/src/lib.rs`, included below) over seeded random
//! inputs, so they are checked by `cargo test` where no fuzzer is installed.

mod common_rel;

#[path = "../../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod fuzz_props;

use common_rel::SBW;
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use supervisor::scenario::{Overrides, Scenario};

/// A valid short scenario; cases below replace parts of it.
const BASE: &str = r#"# bad-input base
duration_s = 0.2
seed = 1

[timing]
mode = "lockstep"

[vehicle]
params = "laden"
speed_kmh = 100.0
mu = 0.9

[driver]
kind = "torque-step"
amplitude_nm = 2.0
start_s = 0.05
"#;

fn sbw(args: &[&str]) -> Output {
    Command::new(SBW)
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("start sbw-test")
}

fn all_text(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}--- stderr\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Exit 2, no backtrace, every stderr line names `file`, and `key` appears.
fn assert_refused(o: &Output, file: &str, key: &str, what: &str) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: {}", all_text(o));
    assert!(
        !e.contains("panicked") && !e.contains("stack backtrace") && !e.contains("RUST_BACKTRACE"),
        "{what}: a panic: {e}"
    );
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(!lines.is_empty(), "{what}: no message");
    for l in &lines {
        assert!(
            l.contains(file),
            "{what}: a message line without the file {file}: {l:?}\n{e}"
        );
    }
    assert!(e.contains(key), "{what}: the key {key:?} is not named: {e}");
}

/// `check` and `run` of `text` (with `args`): both refused naming `key`; `run` creates no run
/// directory (refused before anything started).
fn refused_both_ways(dir: &Path, name: &str, text: &[u8], args: &[&str], key: &str) {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    let f = file.to_str().unwrap();
    let mut check = vec!["check", f];
    check.extend_from_slice(args);
    assert_refused(&sbw(&check), f, key, &format!("check {name}"));
    let out = dir.join(format!("{name}-run"));
    let mut run = vec!["run", f, "--out", out.to_str().unwrap(), "-q", "--no-plots"];
    run.extend_from_slice(args);
    assert_refused(&sbw(&run), f, key, &format!("run {name}"));
    assert!(
        !out.exists(),
        "run {name}: a run directory was created for bad input"
    );
}

#[test]
fn base_scenario_is_valid() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("base.toml");
    std::fs::write(&f, BASE).unwrap();
    let o = sbw(&["check", f.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", all_text(&o));
}

/// Wrong types, NaN, infinities, negative and absurd physical values, unknown keys and
/// sections, missing required keys, bad overrides: exit 2, file and key named.
#[test]
fn bad_values_and_keys_exit_2_naming_file_and_key() {
    let d = tempfile::tempdir().unwrap();
    let cases: &[(&str, String, &[&str], &str)] = &[
        ("wrong-type", BASE.replace("speed_kmh = 100.0", "speed_kmh = \"fast\""), &[], "speed_kmh"),
        ("nan-speed", BASE.replace("speed_kmh = 100.0", "speed_kmh = nan"), &[], "vehicle.speed_kmh"),
        ("nan-mu-set", BASE.to_string(), &["--set", "vehicle.mu=nan"], "vehicle.mu"),
        ("inf-duration", BASE.replace("duration_s = 0.2", "duration_s = inf"), &[], "duration_s"),
        ("negative-speed", BASE.replace("speed_kmh = 100.0", "speed_kmh = -10.0"), &[], "vehicle.speed_kmh"),
        ("negative-duration", BASE.replace("duration_s = 0.2", "duration_s = -1.0"), &[], "duration_s"),
        ("absurd-speed", BASE.replace("speed_kmh = 100.0", "speed_kmh = 1e9"), &[], "vehicle.speed_kmh"),
        ("absurd-mu", BASE.replace("mu = 0.9", "mu = 50.0"), &[], "vehicle.mu"),
        ("zero-mu", BASE.replace("mu = 0.9", "mu = 0.0"), &[], "vehicle.mu"),
        ("absurd-duration", BASE.replace("duration_s = 0.2", "duration_s = 1e12"), &[], "duration_s"),
        ("zero-period", BASE.to_string(), &["--set", "timing.period_us=0"], "timing.period_us"),
        ("absurd-priority", BASE.to_string(), &["--set", "timing.priority=1000"], "priority"),
        ("nan-torque", BASE.replace("amplitude_nm = 2.0", "amplitude_nm = nan"), &[], "amplitude_nm"),
        ("unknown-key", BASE.replace("speed_kmh", "sped_kmh"), &[], "sped_kmh"),
        ("unknown-section", format!("{BASE}\n[vehicel]\nmu = 1.0\n"), &[], "vehicel"),
        ("unknown-set-key", BASE.to_string(), &["--set", "timing.perod_us=1000"], "perod_us"),
        ("set-without-value", BASE.to_string(), &["--set", "novalue"], "novalue"),
        ("missing-duration", BASE.replace("duration_s = 0.2", ""), &[], "duration_s"),
        ("empty-file", String::new(), &[], "duration_s"),
        ("unknown-mode", BASE.replace("mode = \"lockstep\"", "mode = \"fast\""), &[], "mode"),
        ("unknown-driver", BASE.replace("torque-step", "torque-stepp"), &[], "kind"),
        (
            "bad-fault-target",
            format!("{BASE}\n[[faults]]\nkind = \"sensor-bias\"\ntarget = \"nope\"\nvalue = 1.0\nstart_s = 0.1\n"),
            &[],
            "faults[0].target",
        ),
        (
            "missing-params-file",
            BASE.replace("params = \"laden\"", "params = \"/nonexistent/params.toml\""),
            &[],
            "vehicle.params",
        ),
    ];
    for (name, text, args, key) in cases {
        refused_both_ways(d.path(), name, text.as_bytes(), args, key);
    }
}

/// A TOML syntax error is one line naming file, line and key (the parser's own message
/// spans two lines; it must be joined).
#[test]
fn syntax_error_is_one_line_naming_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    for (name, text, key) in [
        (
            "bad-header",
            BASE.replace("[vehicle]", "[vehicle"),
            ".toml:8: ",
        ),
        ("bad-value", BASE.replace("mu = 0.9", "mu = 0.9.1"), "mu"),
        (
            "unterminated-string",
            BASE.replace("\"laden\"", "\"laden"),
            "params",
        ),
    ] {
        refused_both_ways(d.path(), name, text.as_bytes(), &[], key);
    }
}

/// `sbw check` reports every problem of a file at once, each at the line where it is written
/// (counted here from the text, independently of the checker), with a "did you mean" drawn
/// from the keys valid in that table only (the driver kind's, not every driver key), and
/// nothing said twice: a misspelt required key is not also "missing", and a command-line
/// override is named as the cause only of what it changed (issue 15, item 4).
#[test]
fn check_reports_every_problem_at_its_line_once() {
    let d = tempfile::tempdir().unwrap();
    let text = BASE
        .replace("speed_kmh = 100.0", "sped_kmh = 100.0")
        .replace("amplitude_nm = 2.0", "amplitud_nm = 2.0")
        .replace("mode = \"lockstep\"", "mode = \"lockstepp\"");
    let line_of = |needle: &str| text.lines().position(|l| l.starts_with(needle)).unwrap() + 1;
    let f = d.path().join("typos.toml");
    std::fs::write(&f, &text).unwrap();
    let f = f.to_str().unwrap();
    let o = sbw(&["check", f]);
    assert_refused(&o, f, "driver.amplitud_nm", "typos");
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    let lines: Vec<&str> = e.lines().collect();
    let expect = [
        (
            line_of("mode ="),
            "timing.mode",
            "did you mean \"lockstep\"",
        ),
        (
            line_of("sped_kmh"),
            "vehicle.sped_kmh",
            "did you mean `speed_kmh`",
        ),
        (
            line_of("amplitud_nm"),
            "driver.amplitud_nm",
            "did you mean `amplitude_nm`",
        ),
    ];
    assert_eq!(
        lines.len(),
        expect.len(),
        "one line per problem, none twice:\n{e}"
    );
    for (l, (line, key, hint)) in lines.iter().zip(expect) {
        assert!(
            l.starts_with(&format!("{f}:{line}: {key}: ")) && l.contains(hint),
            "expected {key} at line {line} with {hint:?}: {l}\n{e}"
        );
        assert!(!l.contains("--set"), "no override was given: {l}");
    }
    // The suggestion comes from the kind's keys: a torque step takes no `amplitude_deg` (the
    // closest of all driver keys), so the misspelling is matched to its `amplitude_nm`.
    let deg = BASE.replace("amplitude_nm = 2.0", "amplitude_dge = 2.0");
    let f2 = d.path().join("deg.toml");
    std::fs::write(&f2, &deg).unwrap();
    let o = sbw(&["check", f2.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("driver.amplitude_dge: unknown key; did you mean `amplitude_nm`?")
            && !e.contains("amplitude_deg"),
        "{e}"
    );
    // An override's own problem names it; the file's problems keep their lines.
    let o = sbw(&[
        "check",
        f,
        "--set",
        "driver.start_ss=0.1",
        "--set",
        "vehicle.mu=0.5",
    ]);
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    let from_set: Vec<&str> = e.lines().filter(|l| l.contains("(from --set")).collect();
    assert_eq!(from_set.len(), 1, "{e}");
    assert!(
        from_set[0].contains("driver.start_ss: unknown key; did you mean `start_s`?")
            && from_set[0].ends_with("(from --set driver.start_ss=0.1)"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 4, "{e}");
    // Fixing one problem leaves the others where they were.
    let fixed = text.replace("sped_kmh", "speed_kmh");
    std::fs::write(d.path().join("typos.toml"), &fixed).unwrap();
    let e = String::from_utf8_lossy(&sbw(&["check", f]).stderr).into_owned();
    assert_eq!(e.lines().count(), 2, "{e}");
    assert!(
        e.contains(&format!(
            "{f}:{}: driver.amplitud_nm",
            line_of("amplitud_nm")
        )),
        "{e}"
    );
}

/// Missing files, a directory, binary garbage (as the scenario and as its parameter file):
/// exit 2 naming the file.
#[test]
fn missing_and_garbage_files_exit_2_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut garbage = vec![0u8; 4096];
    rng.fill_bytes(&mut garbage);
    refused_both_ways(d.path(), "garbage", &garbage, &[], "garbage.toml");
    // Valid UTF-8 but nonsense.
    let words: String = (0..500)
        .map(|_| char::from(rng.gen_range(b' '..=b'~')))
        .collect();
    refused_both_ways(
        d.path(),
        "ascii-garbage",
        words.as_bytes(),
        &[],
        "ascii-garbage.toml",
    );
    // A parameter file of garbage.
    let pfile = d.path().join("params-garbage.toml");
    std::fs::write(&pfile, &garbage).unwrap();
    let text = BASE.replace("\"laden\"", &format!("{:?}", pfile.to_str().unwrap()));
    refused_both_ways(
        d.path(),
        "with-garbage-params",
        text.as_bytes(),
        &[],
        "vehicle.params",
    );
    // Missing scenario and a directory given as the scenario.
    for (path, key) in [
        ("/nonexistent/nothing.toml", "no such scenario file"),
        ("/tmp", "cannot read"),
    ] {
        for cmd in ["check", "run"] {
            let o = sbw(&[cmd, path]);
            assert_refused(&o, path, key, &format!("{cmd} {path}"));
            assert_eq!(String::from_utf8_lossy(&o.stderr).trim().lines().count(), 1);
        }
    }
}

fn base_file(dir: &Path) -> PathBuf {
    let f = dir.join("base.toml");
    std::fs::write(&f, BASE).unwrap();
    f
}

/// An output directory that cannot be created (under a regular file): exit 2, the
/// directory named.
#[test]
fn unwritable_output_directory_exits_2_naming_it() {
    let d = tempfile::tempdir().unwrap();
    let f = base_file(d.path());
    let blocker = d.path().join("a-file");
    std::fs::write(&blocker, "x").unwrap();
    let out = blocker.join("run");
    for mode in ["inprocess", "lockstep"] {
        let o = sbw(&[
            "run",
            f.to_str().unwrap(),
            "--mode",
            mode,
            "--out",
            out.to_str().unwrap(),
            "-q",
            "--no-plots",
        ]);
        assert_refused(&o, out.to_str().unwrap(), "run directory", mode);
    }
}

/// Mounts a tmpfs of `size` at `dir` (root only); None where mounting is not possible.
fn tiny_tmpfs(dir: &Path, size: &str) -> Option<Mount> {
    std::fs::create_dir_all(dir).ok()?;
    let ok = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(dir)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    ok.then(|| Mount(dir.to_path_buf()))
}

struct Mount(PathBuf);
impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).output();
    }
}

/// A full disk before the run (no room for the files): exit 2, the file and the reason
/// named. A run directory whose signals.csv is a symlink to /dev/full (works for any user),
/// and, as root, an 8 kB tmpfs.
#[test]
fn full_disk_at_start_exits_2_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let f = base_file(d.path());
    let f = f.to_str().unwrap();
    let out = d.path().join("devfull");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink("/dev/full", out.join("signals.csv")).unwrap();
    let o = sbw(&[
        "run",
        f,
        "--mode",
        "inprocess",
        "--out",
        out.to_str().unwrap(),
        "-q",
        "--no-plots",
    ]);
    assert_refused(&o, "signals.csv", "No space left", "/dev/full");
    full_tmpfs_run(d.path(), "8k", "0.2");
}

/// A long run (over 60 s simulated) whose files cannot fit is refused before it starts: one
/// sentence with the free and the needed megabytes, exit 2, no per-cycle file created.
#[test]
fn a_long_run_larger_than_the_disk_is_refused_before_it_starts() {
    let d = tempfile::tempdir().unwrap();
    let f = base_file(d.path());
    let mnt = d.path().join("tmpfs-4m");
    let Some(_m) = tiny_tmpfs(&mnt, "4m") else {
        assert!(
            std::env::var_os("CI").is_none(),
            "under CI the tmpfs must be mountable"
        );
        eprintln!("note: cannot mount a tmpfs here (not root?); the case is skipped");
        return;
    };
    let out = mnt.join("run");
    let o = sbw(&[
        "run",
        f.to_str().unwrap(),
        "--mode",
        "inprocess",
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "120",
        "-q",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("MB free") && err.contains("--record"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.join("signals.csv").exists());
}

/// A disk that fills up during the run (a 256 kB tmpfs, room for a few hundred rows): exit 2
/// naming the file and the reason, and the rows written before are whole.
#[test]
fn full_disk_mid_run_exits_2_keeping_whole_rows() {
    let d = tempfile::tempdir().unwrap();
    full_tmpfs_run(d.path(), "256k", "20");
}

/// Runs the base scenario into a tmpfs of `size` for `duration` s (skipped with a note where
/// mounting is not possible): exit 2 naming the file and "No space left"; whole rows.
fn full_tmpfs_run(dir: &Path, size: &str, duration: &str) {
    let f = base_file(dir);
    let mnt = dir.join(format!("tmpfs-{size}"));
    let Some(_m) = tiny_tmpfs(&mnt, size) else {
        eprintln!(
            "note: cannot mount a tmpfs here (not root?); the {size} full-disk case is skipped"
        );
        return;
    };
    let out = mnt.join("run");
    let o = sbw(&[
        "run",
        f.to_str().unwrap(),
        "--mode",
        "inprocess",
        "--out",
        out.to_str().unwrap(),
        "--duration",
        duration,
        "-q",
        "--no-plots",
    ]);
    assert_refused(
        &o,
        out.to_str().unwrap(),
        "No space left",
        &format!("tmpfs {size}"),
    );
    for csv in ["signals.csv", "timing.csv"] {
        let p = out.join(csv);
        if p.exists() {
            common_rel::whole_csv(&p);
        }
    }
}

/// The checksum detects every one of a million seeded random corruptions of sealed samples
/// of every bus type: 1 to 8 flipped bits anywhere in the protected bytes, or a random burst
/// of overwritten bytes.
#[test]
fn checksum_detects_a_million_random_corruptions() {
    use bus_types::*;
    fn corrupt<T: Payload>(rng: &mut ChaCha8Rng) -> bool {
        let mut p = T::default();
        rng.fill_bytes(p.as_bytes_mut());
        let mut s = Sample::new(p);
        s.seal(
            ParticipantId::Plant,
            rng.next_u64(),
            rng.next_u64(),
            rng.next_u64(),
        );
        assert!(s.checksum_ok());
        // Protected bytes: stamp cycle, sequence, source, checksum, payload.
        let n_bits = (24 + core::mem::size_of::<T>()) * 8;
        let mut c = s;
        if rng.gen_bool(0.8) {
            let flips = rng.gen_range(1..=8);
            let mut bits: Vec<usize> = Vec::with_capacity(flips);
            while bits.len() < flips {
                let b = rng.gen_range(0..n_bits);
                if !bits.contains(&b) {
                    bits.push(b);
                }
            }
            for b in bits {
                c = flipped(c, b);
            }
        } else {
            // A burst: overwrite up to 16 consecutive payload bytes with different ones.
            let bytes = c.payload.as_bytes_mut();
            let len = rng.gen_range(1..=16.min(bytes.len()));
            let at = rng.gen_range(0..=bytes.len() - len);
            for b in &mut bytes[at..at + len] {
                *b ^= rng.gen_range(1..=255u8);
            }
        }
        let changed = c.stamp != s.stamp || c.payload.as_bytes() != s.payload.as_bytes();
        assert!(changed, "the corruption changed nothing");
        !c.checksum_ok()
    }
    fn flipped<T: Payload>(mut s: Sample<T>, bit: usize) -> Sample<T> {
        let (byte, mask) = (bit / 8, 1u8 << (bit % 8));
        match byte {
            0..=7 => s.stamp.cycle ^= u64::from(mask) << (8 * byte),
            8..=15 => s.stamp.sequence ^= u64::from(mask) << (8 * (byte - 8)),
            16..=19 => s.stamp.source ^= u32::from(mask) << (8 * (byte - 16)),
            20..=23 => s.stamp.checksum ^= u32::from(mask) << (8 * (byte - 20)),
            b => s.payload.as_bytes_mut()[b - 24] ^= mask,
        }
        s
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0x5B_C0DE);
    let mut undetected = 0u64;
    let n = 1_000_000u64;
    for i in 0..n {
        let ok = match i % 6 {
            0 => corrupt::<Tick>(&mut rng),
            1 => corrupt::<DriverCommand>(&mut rng),
            2 => corrupt::<SensorFrame>(&mut rng),
            3 => corrupt::<ActuatorCommand>(&mut rng),
            4 => corrupt::<PlantTruth>(&mut rng),
            _ => corrupt::<TimingRecord>(&mut rng),
        };
        if !ok {
            undetected += 1;
        }
    }
    eprintln!("checksum: {undetected} of {n} random corruptions undetected");
    assert_eq!(undetected, 0);
}

/// The sample-decoding fuzz properties over 20 000 seeded random buffers: no panic, enum
/// codes, E2E verdicts, single-bit corruptions, recorder rows; the consumers on 1 000 of them.
#[test]
fn sample_decoding_properties_hold_on_random_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for i in 0..20_000usize {
        let len = match i % 4 {
            0 => rng.gen_range(0..64),
            _ => rng.gen_range(400..600),
        };
        let mut buf = vec![0u8; len];
        rng.fill_bytes(&mut buf);
        if i % 3 == 0 {
            // Small integers where the enums sit, so decoding succeeds sometimes too.
            for b in buf.iter_mut().step_by(4) {
                *b %= 8;
            }
        }
        // The consumers (models built per input) on every 20th: they dominate the cost.
        fuzz_props::sample_bytes_with(&buf, i % 20 == 0);
    }
}

/// The bytes of a sealed sample (plain data without padding, the `Payload` contract).
fn sample_as_bytes<T: bus_types::Payload>(s: &bus_types::Sample<T>) -> Vec<u8> {
    let n = std::mem::size_of::<bus_types::Sample<T>>();
    // SAFETY: repr(C) plain data without padding; the slice covers exactly `*s`.
    unsafe { std::slice::from_raw_parts((s as *const bus_types::Sample<T>).cast::<u8>(), n) }
        .to_vec()
}

/// The tick checksum covers the header and the *active* fault slots only (issue 14, item 1):
/// for a tick as the supervisor seals it with 0..=8 active faults, every bit that the
/// sample-decoding property can flip is caught exactly when it is covered. The property used
/// to claim that every bit of the 424-byte payload is caught, which is false for the empty
/// slots, and its random inputs almost never had fewer than 8 active faults to show it.
#[test]
fn sample_decoding_property_holds_for_ticks_with_0_to_8_active_faults() {
    use bus_types::{ParticipantId, Sample, Tick};
    let stamp_and_tick = std::mem::size_of::<Sample<Tick>>();
    for active in 0..=bus_types::MAX_ACTIVE_FAULTS {
        let mut t = Tick::step(4321, 1_000_000);
        t.active_faults = active as u32;
        for (i, slot) in t.faults[..active].iter_mut().enumerate() {
            slot.kind = 3; // sensor-bias
            slot.target = 1;
            slot.schedule_index = i as u32;
            slot.start_cycle = 4000;
            slot.param0 = 0.1;
        }
        let mut s = Sample::new(t);
        s.seal(ParticipantId::Supervisor, 4321, 4322, 7);
        let mut buf = sample_as_bytes(&s);
        assert_eq!(buf.len(), stamp_and_tick);
        buf.extend_from_slice(&4321u64.to_le_bytes());
        buf.extend_from_slice(&[0, 0]);
        // Every bit of the stamp's protected fields and of the payload (the property's
        // numbering: cycle, sequence, source, checksum, then the payload).
        for bit in 0..(24 + std::mem::size_of::<Tick>()) * 8 {
            let b = bit as u16;
            buf[stamp_and_tick + 8..].copy_from_slice(&b.to_le_bytes());
            fuzz_props::sample_bytes_with(&buf, false);
        }
    }
}

/// The sample-decoding properties on realistic samples: ticks at real cycle and sequence
/// values with 0..=8 active faults (each count reached), a bit anywhere, covered or not.
#[test]
fn sample_decoding_properties_hold_on_realistic_ticks() {
    use bus_types::TickCommand;
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let mut by_active = [(0usize, 0usize); bus_types::MAX_ACTIVE_FAULTS + 1];
    for i in 0..5_000usize {
        let cycle = rng.gen_range(0..3_600_000u64);
        let active = rng.gen_range(0..=bus_types::MAX_ACTIVE_FAULTS);
        let cmd = if i % 50 == 0 {
            TickCommand::Stop
        } else {
            TickCommand::Step
        };
        let t = fuzz_props::realistic_tick(cycle, active, cmd);
        let bit = rng.gen_range(0..fuzz_props::flippable_bits::<bus_types::Tick>());
        let c = fuzz_props::corruption_detected(&t, bit);
        by_active[active].0 += usize::from(c.covered);
        by_active[active].1 += usize::from(!c.covered);
        let expected = cycle.saturating_sub(rng.gen_range(0..2));
        let buf = fuzz_props::sample_input(&t, expected, bit as u16);
        fuzz_props::sample_bytes_with(&buf, i % 100 == 0);
    }
    // Both outcomes seen where both exist (8 active slots cover the whole payload).
    for (n, (covered, uncovered)) in by_active.iter().enumerate() {
        assert!(*covered > 0, "{n} active faults: no covered flip tried");
        if n < bus_types::MAX_ACTIVE_FAULTS {
            assert!(*uncovered > 0, "{n} active faults: no uncovered flip tried");
        } else {
            assert_eq!(
                *uncovered, 0,
                "8 active faults: the whole payload is covered"
            );
        }
    }
}

/// The fuzz targets' seed corpora are current: `fuzz/corpus/scenario_parser` holds exactly
/// the bundled scenarios (`seed-<name>.toml`, byte for byte, each loading as a valid
/// scenario) and `fuzz/corpus/sample_decode` exactly `sample_seeds()`, each passing its
/// property. `SBW_WRITE_FUZZ_CORPUS=1` rewrites both instead of comparing.
#[test]
fn fuzz_seed_corpora_are_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let write = std::env::var_os("SBW_WRITE_FUZZ_CORPUS").is_some_and(|v| v == "1");
    let mut want: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let sc_dir = root.join("fuzz/corpus/scenario_parser");
    for e in std::fs::read_dir(root.join("scenarios")).unwrap().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "toml") {
            let name = format!("seed-{}", p.file_name().unwrap().to_string_lossy());
            want.push((sc_dir.join(name), std::fs::read(&p).unwrap()));
        }
    }
    let sd_dir = root.join("fuzz/corpus/sample_decode");
    for (name, bytes) in fuzz_props::sample_seeds() {
        want.push((sd_dir.join(name), bytes));
    }
    want.sort();
    if write {
        for dir in [&sc_dir, &sd_dir] {
            let _ = std::fs::remove_dir_all(dir);
            std::fs::create_dir_all(dir).unwrap();
        }
        for (p, b) in &want {
            std::fs::write(p, b).unwrap();
        }
    }
    let mut have: Vec<PathBuf> = [&sc_dir, &sd_dir]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).unwrap().flatten().map(|e| e.path()))
        .collect();
    have.sort();
    let want_paths: Vec<PathBuf> = want.iter().map(|(p, _)| p.clone()).collect();
    assert_eq!(
        have, want_paths,
        "the seed corpora do not match the bundled scenarios and sample_seeds(); \
         rerun with SBW_WRITE_FUZZ_CORPUS=1"
    );
    for (p, b) in &want {
        assert_eq!(
            &std::fs::read(p).unwrap(),
            b,
            "{} is stale; rerun with SBW_WRITE_FUZZ_CORPUS=1",
            p.display()
        );
        if p.starts_with(&sc_dir) {
            fuzz_props::scenario_text(b);
            let text = String::from_utf8(b.clone()).unwrap();
            // As the bundled file it copies, so that its participants' paths resolve.
            let name = p.file_name().unwrap().to_string_lossy();
            let orig = root.join("scenarios").join(&name["seed-".len()..]);
            if let Err(e) = Scenario::from_text(&text, &orig, &Overrides::default()) {
                panic!("seed {} does not load as a scenario: {e}", p.display());
            }
        } else {
            fuzz_props::sample_bytes(b);
        }
    }
}

/// The scenario-parser fuzz properties over mutations of every bundled scenario and of the
/// base scenario: random byte edits, truncations, and random `--set` overrides.
#[test]
fn scenario_parser_properties_hold_on_mutated_scenarios() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut seeds: Vec<Vec<u8>> = vec![BASE.as_bytes().to_vec()];
    if let Ok(rd) = std::fs::read_dir(&dir) {
        for e in rd.flatten() {
            if e.path().extension().is_some_and(|x| x == "toml") {
                seeds.push(std::fs::read(e.path()).unwrap());
            }
        }
    }
    let keys = [
        "duration_s",
        "seed",
        "timing.period_us",
        "timing.mode",
        "timing.priority",
        "vehicle.mu",
        "vehicle.speed_kmh",
        "vehicle.params",
        "ecu.mode",
        "driver.kind",
        "driver.amplitude_nm",
        "timing.cycle_timeout_s",
        "faults",
        "criteria.x",
        "a.b.c",
    ];
    let values = [
        "1", "-1", "0", "nan", "inf", "1e308", "\"x\"", "[1,2]", "{a=1}", "true", "", "=", "1.5",
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for i in 0..1000usize {
        let mut text = seeds[i % seeds.len()].clone();
        for _ in 0..rng.gen_range(0..4) {
            if text.is_empty() {
                break;
            }
            let at = rng.gen_range(0..text.len());
            match rng.gen_range(0..4) {
                0 => text[at] = rng.gen_range(b' '..=b'~'),
                1 => {
                    text.remove(at);
                }
                2 => {
                    let pool = b"=[]\".#\n0-e";
                    text.insert(at, pool[rng.gen_range(0..pool.len())]);
                }
                _ => text.truncate(at),
            }
        }
        for _ in 0..rng.gen_range(0..3) {
            text.push(0);
            let kv = format!(
                "{}={}",
                keys[rng.gen_range(0..keys.len())],
                values[rng.gen_range(0..values.len())]
            );
            text.extend_from_slice(kv.as_bytes());
        }
        fuzz_props::scenario_text(&text);
    }
}

/// Numeric options at their extremes (issue 14, item 7): `sbw tyre-curve` with 0, huge, NaN and
/// infinite values exits 2 with one sentence naming the option, never a panic or an allocation
/// abort (`--points 18446744073709551615` used to panic with a capacity overflow).
#[test]
fn tyre_curve_options_at_their_extremes_exit_2_naming_the_option() {
    let cases: &[(&[&str], &str)] = &[
        (&["--points", "18446744073709551615"], "--points"),
        (&["--points", "100000000000"], "--points"),
        (&["--points", "0"], "--points"),
        (&["--fz-n", "NaN"], "--fz-n"),
        (&["--fz-n", "1e300"], "--fz-n"),
        (&["--fz-n=-1"], "--fz-n"),
        (&["--mu", "inf"], "--mu"),
        (&["--mu", "0"], "--mu"),
        (&["--min", "-1e308"], "--min"),
        (&["--max", "NaN"], "--max"),
        (&["--min", "5", "--max", "-5"], "--max"),
    ];
    for (args, key) in cases {
        let mut a = vec!["tyre-curve"];
        a.extend_from_slice(args);
        let o = sbw(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.starts_with(&format!("sbw tyre-curve: {key}: ")),
            "{args:?}: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // And the largest sweep it takes still works.
    let o = sbw(&["tyre-curve", "--points", "100000"]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 100_001);
}
