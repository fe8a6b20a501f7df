//! The Python interpreter of the tests that run Python participants: one virtual environment
//! under the workspace's target directory, made once from the requirement files in
//! [`REQUIREMENTS`] and reused while they are unchanged.
//!
//! Why a venv of our own: the tests must not depend on what happens to be installed, and a
//! fresh CI machine must be able to make it (PyPI is reachable, nothing else is). Why a lock:
//! the tests of one binary run in parallel threads and test binaries may run in parallel
//! processes; an advisory `flock` on a file beside the venv makes exactly one of them provision
//! while the others wait and then reuse its result. A provisioning failure panics with the
//! command's output: a test that needs Python never passes by skipping.

use std::fmt::Write as _;
use std::fs::{self, File, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// Requirement files (relative to the workspace root) installed into the test venv. Add a file
/// here, not a second venv, when a test needs more packages.
pub const REQUIREMENTS: &[&str] = &[
    "examples/python-ecu/requirements.txt",
    "tests/python/requirements-fmu.txt",
    "tests/python/requirements-thirdparty.txt",
];

/// The base interpreter the venv is made from (`SBW_TEST_PYTHON3` overrides it).
const BASE_PYTHON_DEFAULT: &str = "python3";

/// The workspace root (the parent of this package).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// The directory of the Python ECU example (`examples/python-ecu`).
pub fn python_ecu_dir() -> PathBuf {
    workspace_root().join("examples").join("python-ecu")
}

/// Cargo's target directory: `CARGO_TARGET_DIR` (relative to the workspace root if relative)
/// or `<workspace>/target`.
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(d) if !d.is_empty() => {
            let d = PathBuf::from(d);
            if d.is_absolute() {
                d
            } else {
                workspace_root().join(d)
            }
        }
        _ => workspace_root().join("target"),
    }
}

/// The interpreter of the test venv (`<target>/python-venv/bin/python`), provisioned on first
/// use. Panics with a clear message if it cannot be made.
pub fn python() -> PathBuf {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            let files: Vec<PathBuf> = REQUIREMENTS
                .iter()
                .map(|r| workspace_root().join(r))
                .collect();
            provision(&target_dir().join("python-venv"), &files)
        })
        .clone()
}

/// Makes (or reuses) the venv `dir` with every file of `requirements` installed; returns its
/// interpreter. Reuse needs a stamp file whose content equals the requirements' (path and text
/// of each, and the base interpreter), written only after a complete install.
pub fn provision(dir: &Path, requirements: &[PathBuf]) -> PathBuf {
    let interpreter = dir.join("bin").join("python");
    let stamp_path = dir.join(".sbw-requirements-stamp");
    let base = std::env::var("SBW_TEST_PYTHON3").unwrap_or_else(|_| BASE_PYTHON_DEFAULT.into());
    let mut wanted = format!("base: {base}\n");
    for r in requirements {
        let text = fs::read_to_string(r).unwrap_or_else(|e| {
            panic!("python venv: cannot read requirements {}: {e}", r.display())
        });
        let _ = write!(wanted, "== {}\n{text}\n", r.display());
    }
    let parent = dir.parent().expect("venv dir has a parent");
    fs::create_dir_all(parent)
        .unwrap_or_else(|e| panic!("python venv: cannot create {}: {e}", parent.display()));
    // The lock file sits beside the venv, so removing a stale venv does not remove the lock.
    let lock_path = parent.join("python-venv.lock");
    let lock: File = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .unwrap_or_else(|e| panic!("python venv: cannot open {}: {e}", lock_path.display()));
    lock.lock()
        .unwrap_or_else(|e| panic!("python venv: cannot lock {}: {e}", lock_path.display()));

    if interpreter.exists() && fs::read_to_string(&stamp_path).ok().as_deref() == Some(&wanted) {
        eprintln!("python venv: reusing {}", dir.display());
        return interpreter;
    }
    if dir.exists() {
        eprintln!(
            "python venv: {} is stale or incomplete, making it again",
            dir.display()
        );
        fs::remove_dir_all(dir)
            .unwrap_or_else(|e| panic!("python venv: cannot remove {}: {e}", dir.display()));
    }
    eprintln!(
        "python venv: creating {} with {base} -m venv",
        dir.display()
    );
    run(
        Command::new(&base).arg("-m").arg("venv").arg(dir),
        "create the venv",
    );
    let mut pip = Command::new(&interpreter);
    pip.args(["-m", "pip", "install", "--disable-pip-version-check", "-q"]);
    for r in requirements {
        pip.arg("-r").arg(r);
    }
    eprintln!(
        "python venv: pip install -r {}",
        requirements
            .iter()
            .map(|r| r.display().to_string())
            .collect::<Vec<_>>()
            .join(" -r ")
    );
    run(&mut pip, "install the requirements");
    fs::write(&stamp_path, &wanted)
        .unwrap_or_else(|e| panic!("python venv: cannot write {}: {e}", stamp_path.display()));
    eprintln!("python venv: ready");
    // The lock is released when `lock` is dropped here.
    interpreter
}

fn run(cmd: &mut Command, what: &str) {
    let out = cmd.output().unwrap_or_else(|e| {
        panic!(
            "python venv: cannot {what}: {cmd:?} did not start: {e} (is python3 with the venv \
             module installed? SBW_TEST_PYTHON3 names another interpreter)"
        )
    });
    if !out.status.success() {
        panic!(
            "python venv: cannot {what}: {cmd:?} exited with {}\n--- stdout\n{}\n--- stderr\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
