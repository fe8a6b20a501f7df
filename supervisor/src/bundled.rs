//! The bundled scenarios and campaigns, found by name: `sbw run lane-change` from any
//! directory runs `scenarios/lane-change.toml` of the checkout this binary was built from.
//!
//! The files are read where they lie (not embedded), so that what they reference relative to
//! themselves (a campaign's `base`, `{scenario_dir}` in a participant's command) resolves.

use std::fmt;
use std::path::{Path, PathBuf};

/// Which kind of bundled file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `scenarios/*.toml`.
    Scenario,
    /// `campaigns/*.toml`.
    Campaign,
}

impl Kind {
    fn dir_name(self) -> &'static str {
        match self {
            Kind::Scenario => "scenarios",
            Kind::Campaign => "campaigns",
        }
    }

    fn word(self) -> &'static str {
        match self {
            Kind::Scenario => "scenario",
            Kind::Campaign => "campaign",
        }
    }
}

/// The directory of the bundled files of `kind`: in the workspace this binary was compiled
/// from, else beside the executable (a copied binary with its folders), else in the working
/// directory. The workspace comes first: a build with its target directory elsewhere
/// (`CARGO_TARGET_DIR`) must not find some other checkout's files near that directory.
pub fn dir(kind: Kind) -> Option<PathBuf> {
    let name = kind.dir_name();
    let mut cands = vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(name)];
    if let Ok(exe) = std::env::current_exe() {
        // target/<profile>/sbw -> <workspace>/scenarios
        for anc in exe.ancestors().skip(1).take(4) {
            cands.push(anc.join(name));
        }
    }
    cands.push(PathBuf::from(name));
    // Shown to users (`sbw list`, messages): without the `supervisor/..` detour.
    cands
        .into_iter()
        .find(|p| p.is_dir())
        .map(|p| std::fs::canonicalize(&p).unwrap_or(p))
}

/// The bundled files of `kind`, sorted by name.
pub fn files(kind: Kind) -> Vec<PathBuf> {
    let Some(d) = dir(kind) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = std::fs::read_dir(&d)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The names (file stems) of the bundled files of `kind`.
pub fn names(kind: Kind) -> Vec<String> {
    files(kind)
        .iter()
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect()
}

/// A file argument that is neither a file nor the name of a bundled one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct NotFound {
    /// As given.
    pub arg: PathBuf,
    /// What was looked for.
    pub kind: Kind,
    /// The bundled names.
    pub bundled: Vec<String>,
}

impl fmt::Display for NotFound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let w = self.kind.word();
        write!(f, "{}: no such {w} file", self.arg.display())?;
        if self.bundled.is_empty() {
            write!(f, " (and no bundled {w}s found)")
        } else {
            write!(
                f,
                " (bundled {w}s, by name from any directory: {})",
                self.bundled.join(", ")
            )
        }
    }
}

/// The file `arg` stands for: itself when it exists, else the bundled file of that name (with
/// or without `.toml`) when `arg` is a bare name. A path that exists but cannot be read (a
/// directory) is returned as it is, for the reader to say why.
pub fn resolve(arg: &Path, kind: Kind) -> Result<PathBuf, NotFound> {
    if arg.exists() {
        return Ok(arg.to_path_buf());
    }
    let bare = arg.components().count() == 1 && arg.parent() == Some(Path::new(""));
    if bare {
        if let Some(d) = dir(kind) {
            let mut file = d.join(arg);
            if file.extension().is_none_or(|x| x != "toml") {
                file = d.join(format!("{}.toml", arg.display()));
            }
            if file.is_file() {
                return Ok(file);
            }
        }
    }
    Err(NotFound {
        arg: arg.to_path_buf(),
        kind,
        bundled: names(kind),
    })
}
