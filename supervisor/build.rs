//! Provenance of the `sbw` binary: the git commit it was built from and whether the checkout
//! had uncommitted changes (`SBW_GIT_COMMIT`, `SBW_GIT_DIRTY`; both empty outside a git
//! checkout, e.g. a crate tarball). Written by hand rather than with a build-info crate: the
//! dirty flag must follow edits of any workspace crate, so the script names the source folders
//! for cargo to watch, and that is three `git` calls and a list of paths.

use std::path::Path;
use std::process::Command;

fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(root)
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Re-run when `path` changes; only existing files (cargo re-runs the script on every build
/// for a path that does not exist).
fn watch(path: &str) {
    if Path::new(path).exists() {
        println!("cargo:rerun-if-changed={path}");
    }
}

fn main() {
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default();
    let root = Path::new(&manifest).parent().unwrap_or(Path::new("."));
    let commit = git(root, &["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty = if commit.is_empty() {
        String::new()
    } else {
        // Untracked files count too: a new source file changes the build.
        git(root, &["status", "--porcelain", "--untracked-files=normal"])
            .map(|s| (!s.is_empty()).to_string())
            .unwrap_or_default()
    };
    println!("cargo:rustc-env=SBW_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=SBW_GIT_DIRTY={dirty}");
    // `sbw --version`: the package version, then the commit (12 digits) and the dirty flag.
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let line = match (commit.get(..12), dirty.as_str()) {
        (Some(c), "true") => format!("{version} (commit {c}, uncommitted changes)"),
        (Some(c), _) => format!("{version} (commit {c})"),
        (None, _) => version,
    };
    println!("cargo:rustc-env=SBW_VERSION_LINE={line}");
    // A commit changes the branch's ref (not HEAD, which names the branch); in a worktree the
    // refs live in the common directory.
    if let Some(git_dir) = git(root, &["rev-parse", "--absolute-git-dir"]) {
        for f in ["HEAD", "index"] {
            watch(&format!("{git_dir}/{f}"));
        }
    }
    let common = git(
        root,
        &["rev-parse", "--path-format=absolute", "--git-common-dir"],
    );
    if let Some(common) = common {
        if let Some(r) = git(root, &["rev-parse", "--symbolic-full-name", "HEAD"]) {
            watch(&format!("{common}/{r}"));
        }
        watch(&format!("{common}/packed-refs"));
    }
    // Any edit of the workspace's sources re-runs this script (cargo watches every file below
    // a directory it is given), so the dirty flag is that of the tree the binary was built from.
    for dir in [
        "bus-types",
        "transport",
        "plant",
        "ecu",
        "driver",
        "fmu",
        "supervisor/src",
        "scenarios",
        "campaigns",
    ] {
        let p = root.join(dir);
        if p.exists() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
