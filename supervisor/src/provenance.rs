//! Where a result came from: sbw's version, the git commit and dirty flag of the checkout it
//! was built from (by `build.rs`; absent outside a checkout), and the host's kernel and CPU
//! model. `summary.json` and every campaign row carry it, so results from several machines
//! (the shards of a cluster campaign) can be told apart.

use std::sync::OnceLock;

/// The provenance of this process's results.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Provenance {
    /// `CARGO_PKG_VERSION` of the supervisor.
    pub sbw_version: String,
    /// The commit the binary was built from (None outside a git checkout).
    pub git_commit: Option<String>,
    /// The checkout had changes not in that commit (None outside a git checkout).
    pub git_dirty: Option<bool>,
    /// `uname` release and version.
    pub kernel: String,
    /// `/proc/cpuinfo`'s model name (empty if it has none).
    pub cpu_model: String,
}

/// This binary on this host (computed once).
pub fn this() -> &'static Provenance {
    static P: OnceLock<Provenance> = OnceLock::new();
    P.get_or_init(|| {
        let commit = env!("SBW_GIT_COMMIT");
        Provenance {
            sbw_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: (!commit.is_empty()).then(|| commit.to_string()),
            git_dirty: match env!("SBW_GIT_DIRTY") {
                "true" => Some(true),
                "false" => Some(false),
                _ => None,
            },
            kernel: kernel_version(),
            cpu_model: cpu_model(),
        }
    })
}

/// `uname -rv`: kernel release and version (empty if uname fails).
pub fn kernel_version() -> String {
    // SAFETY: utsname is plain data, zeroed and then filled by uname; its fields are
    // NUL-terminated C strings within their arrays.
    unsafe {
        let mut u: libc::utsname = std::mem::zeroed();
        if libc::uname(&mut u) != 0 {
            return String::new();
        }
        let f = |a: &[libc::c_char]| {
            std::ffi::CStr::from_ptr(a.as_ptr())
                .to_string_lossy()
                .into_owned()
        };
        format!("{} {}", f(&u.release), f(&u.version))
    }
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("model name"))
                .and_then(|rest| rest.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_commit_is_that_of_the_checkout_the_binary_was_built_in() {
        let p = this();
        assert_eq!(p.sbw_version, env!("CARGO_PKG_VERSION"));
        assert!(!p.kernel.is_empty());
        // An independent reading of the same checkout: git itself, now.
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let head = std::process::Command::new("git")
            .arg("-C")
            .arg(&root)
            .args(["rev-parse", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
        assert_eq!(p.git_commit, head, "built from this checkout");
        assert_eq!(p.git_dirty.is_some(), head.is_some());
        // `sbw --version` says the same.
        let line = env!("SBW_VERSION_LINE");
        assert!(line.starts_with(env!("CARGO_PKG_VERSION")), "{line}");
        if let Some(h) = &head {
            assert!(line.contains(&format!("(commit {}", &h[..12])), "{line}");
            assert_eq!(
                line.contains("uncommitted changes"),
                p.git_dirty == Some(true),
                "{line}"
            );
        }
    }
}
