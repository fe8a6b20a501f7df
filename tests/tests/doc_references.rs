//! Every reference to a repository file points at a file that exists (issue 12 item 6, issue 14
//! item 12).
//!
//! The test walks the text files that git knows about (`git ls-files --cached --others
//! --exclude-standard`: tracked files plus new files not yet committed, never ignored ones such
//! as `target/` or `runs/`) from the workspace root and looks for three kinds of reference:
//!
//! * (a) relative markdown links `](path)` in `*.md` files, outside fenced code blocks,
//!   resolved against the directory of the file (a leading `/` against the workspace root);
//! * (b) mentions of repository paths in any file: `docs/<name>.md`, `ARCHITECTURE.md`,
//!   `README.md`, `scenarios/<name>.toml`, `campaigns/<name>.toml`, `plant/params/<name>.toml`,
//!   `bus-types/include/<name>.h`, resolved against the workspace root (leading `/`, `./` and
//!   `../` are dropped, so `concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/driver.md")` is
//!   checked as `docs/driver.md`);
//! * (c) references to files outside the repository: the project's shared notes ([`NOTES`])
//!   without the `docs/` in front, and any `shared/notes`, `../shared` or absolute path of the
//!   development machine ([`MACHINE_ROOT`]). A reader of the repository does not have those.
//!
//! * (d) any other file name ending in `.md` (`model.md` in prose, `fuzz/NOTES.md`), resolved
//!   beside the file that names it or at the workspace root; and (b) also covers the images
//!   under `docs/` (`docs/img/<name>.png`).
//!
//! Also, every `docs/physics.md <item>` (a resolution ID such as `V11`, `S4`, `F2`, `G3`, or a
//! section number such as `1.3` or `5.2`) must name an item that docs/physics.md defines, as a
//! table row `| V11 | ...` or a heading `### 5.2 ...`.
//!
//! A target counts as present when git lists it (or a file under it, for a directory) and it is
//! on disk, so a reference to an ignored or deleted file fails too. The failure lists every
//! problem as `file:line: reference -> what is missing`.
//!
//! Git is required: without it the test fails rather than skips, because a skipped check would
//! look like a passed one.

use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};
use std::process::Command;

/// The shared notes' file names. Spelled in pieces so that this file, which must name them to
/// find them, does not itself show up when someone searches the tree for them.
const NOTES: [&str; 3] = [
    concat!("physics", ".md"),
    concat!("interface", ".md"),
    concat!("runtime", ".md"),
];

/// The root of the development machine's checkouts (an absolute path no reader has), spelled
/// in pieces for the same reason.
const MACHINE_ROOT: &str = concat!("/", "work", "/");

/// This file: it spells out the patterns it looks for.
const SELF: &str = "tests/tests/doc_references.rs";

/// A reference that is allowed although its target is not in the repository, with the reason.
struct Allowed {
    /// The file that contains the reference.
    file: &'static str,
    /// The reference exactly as the check reports it.
    reference: &'static str,
    /// Why it is allowed.
    reason: &'static str,
}

/// Planned files named by docs/interface.md's "Planned" section. The issue that adds each file
/// removes its entry; the test fails on an entry whose file exists, so none outlives its use.
const ALLOWED: &[Allowed] = &[];

/// One problem found.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Problem {
    file: String,
    line: usize,
    reference: String,
    missing: String,
}

/// The workspace root: the parent of this crate's manifest directory.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate lives inside the workspace")
        .to_path_buf()
}

/// The files git lists, relative to the root, with `/` separators.
fn listed_files(root: &Path) -> Vec<String> {
    let out = Command::new("git")
        .args([
            "ls-files",
            "-z",
            "--cached",
            "--others",
            "--exclude-standard",
        ])
        .current_dir(root)
        .output()
        .unwrap_or_else(|e| {
            panic!("this test needs git to list the repository's files, and `git` failed to start: {e}")
        });
    assert!(
        out.status.success(),
        "`git ls-files` failed in {} ({}): {}",
        root.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let mut files: Vec<String> = out
        .stdout
        .split(|b| *b == 0)
        .filter(|s| !s.is_empty())
        .map(|s| String::from_utf8_lossy(s).into_owned())
        .collect();
    files.sort();
    files.dedup();
    assert!(
        files.iter().any(|f| f == "Cargo.toml"),
        "`git ls-files` in {} does not list Cargo.toml: not the workspace root?",
        root.display()
    );
    files
}

/// What exists: every listed file that is on disk, and every directory above one.
struct Tree {
    root: PathBuf,
    files: BTreeSet<String>,
    dirs: BTreeSet<String>,
}

impl Tree {
    fn new(root: &Path, listed: &[String]) -> Self {
        let mut files = BTreeSet::new();
        let mut dirs = BTreeSet::new();
        for f in listed {
            if !root.join(f).is_file() {
                continue; // listed but deleted in the work tree
            }
            let mut p = f.as_str();
            while let Some(i) = p.rfind('/') {
                p = &p[..i];
                dirs.insert(p.to_string());
            }
            files.insert(f.clone());
        }
        Self {
            root: root.to_path_buf(),
            files,
            dirs,
        }
    }

    /// True if `rel` (normalised, relative to the root) is a listed file or a directory of one.
    fn has(&self, rel: &str) -> bool {
        let rel = rel.trim_end_matches('/');
        rel.is_empty() || self.files.contains(rel) || self.dirs.contains(rel)
    }

    /// True if `rel` exists on disk at all (used only for allow-list staleness).
    fn on_disk(&self, rel: &str) -> bool {
        self.root.join(rel).exists()
    }
}

/// `base/target` with `.` and `..` resolved lexically; `None` if it leaves the root.
fn normalise(base: &str, target: &str) -> Option<String> {
    let mut parts: Vec<String> = if target.starts_with('/') {
        Vec::new()
    } else {
        base.split('/')
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect()
    };
    for c in Path::new(target.trim_start_matches('/')).components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                parts.pop()?;
            }
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            Component::RootDir | Component::Prefix(_) => {}
        }
    }
    Some(parts.join("/"))
}

/// The directory of a listed file ("" at the root).
fn dir_of(file: &str) -> &str {
    file.rfind('/').map_or("", |i| &file[..i])
}

/// Characters a path token is made of.
fn is_path_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-' | '/')
}

/// The byte range of the path token around `line[at..at + len]`.
fn token_around(line: &str, at: usize, len: usize) -> (usize, usize) {
    let start = line[..at]
        .char_indices()
        .rev()
        .take_while(|(_, c)| is_path_char(*c))
        .last()
        .map_or(at, |(i, _)| i);
    let end = line[at + len..]
        .char_indices()
        .find(|(_, c)| !is_path_char(*c))
        .map_or(line.len(), |(i, _)| at + len + i);
    (start, end)
}

/// (a): markdown link targets `](target)` of one line.
fn markdown_links(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let Some(close) = after.find(')') else { break };
        let mut target = after[..close].trim();
        target = target.split_whitespace().next().unwrap_or(""); // drop a "title"
        target = target.trim_start_matches('<').trim_end_matches('>');
        rest = &after[close..];
        if target.is_empty()
            || target.starts_with('#')
            || target.contains("://")
            || target.starts_with("mailto:")
        {
            continue;
        }
        let path = target.split(['#', '?']).next().unwrap_or("");
        if !path.is_empty() {
            out.push(path.to_string());
        }
    }
    out
}

/// (b): repository paths mentioned in one line, as written (token) and as resolved.
fn repo_paths(line: &str) -> Vec<(String, String)> {
    // (needle, the ending a token through that needle must have to count as a file path)
    const NEEDLES: [(&str, &str); 8] = [
        ("docs/", ".md"),
        ("docs/", ".png"),
        ("scenarios/", ".toml"),
        ("campaigns/", ".toml"),
        ("plant/params/", ".toml"),
        ("bus-types/include/", ".h"),
        ("ARCHITECTURE.md", ".md"),
        ("README.md", ".md"),
    ];
    let mut spans: BTreeSet<(usize, usize)> = BTreeSet::new();
    for (needle, ending) in NEEDLES {
        for (at, _) in line.match_indices(needle) {
            // The needle must start a path component: "mydocs/" is not "docs/".
            if at > 0
                && line[..at]
                    .chars()
                    .next_back()
                    .is_some_and(|c| c != '/' && is_path_char(c))
            {
                continue;
            }
            let (s, mut e) = token_around(line, at, needle.len());
            while e > s && line[..e].ends_with('.') {
                e -= 1; // a full stop after the path
            }
            if !line[s..e].ends_with(ending) {
                continue; // a directory or a pattern (`scenarios/<name>.toml`, `docs/*.md`)
            }
            if s > 0 && line[..s].ends_with(':') {
                continue; // part of a URL
            }
            spans.insert((s, e));
        }
    }
    let mut out = Vec::new();
    for (s, e) in spans {
        let token = &line[s..e];
        if token.starts_with(MACHINE_ROOT) {
            continue; // reported by (c)
        }
        let mut rel = token;
        loop {
            let t = rel
                .trim_start_matches('/')
                .trim_start_matches("./")
                .trim_start_matches("../");
            if t == rel {
                break;
            }
            rel = t;
        }
        if let Some(n) = normalise("", rel) {
            out.push((token.to_string(), n));
        }
    }
    out
}

/// (d): any other `*.md` file named in one line (`model.md`, `fuzz/NOTES.md`): tokens that
/// end in `.md` and that (b) and (c) do not already check. Each must exist beside the file that
/// names it or at the workspace root.
fn other_md_mentions(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (at, _) in line.match_indices(".md") {
        if line[at + 3..].starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_') {
            continue; // `.mdx`, `.md_file`
        }
        let (s, _) = token_around(line, at, 3);
        let token = &line[s..at + 3];
        let stem = token.trim_start_matches(['.', '/']);
        if stem.len() <= 3
            || token.starts_with(MACHINE_ROOT)
            || (s > 0 && line[..s].ends_with(':'))
            || (s > 0 && line[..s].ends_with(['*', '<', '>', '{', '}']))
            || token.contains("docs/")
            || token.ends_with("ARCHITECTURE.md")
            || token.ends_with("README.md")
            || NOTES
                .iter()
                .any(|n| token.to_ascii_lowercase().ends_with(n))
        {
            continue; // checked by (b) or (c), a URL, a pattern, or not a file name
        }
        out.push(token.to_string());
    }
    out
}

/// (c): references to files outside the repository in one line: (reference, what is wrong),
/// one entry per path token (an absolute path first, then the shared notes, then a note name).
fn outside_refs(line: &str, is_markdown: bool) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let token = |at: usize, len: usize| {
        let (s, mut e) = token_around(line, at, len);
        while e > at + len && line[..e].ends_with('.') {
            e -= 1; // a full stop after the path
        }
        line[s..e].to_string()
    };
    let is_absolute = |t: &str| t.starts_with(MACHINE_ROOT);
    let is_shared = |t: &str| t.contains("shared/notes") || t.contains("../shared");
    // ASCII lower case keeps the byte offsets: "Physics.md" at the start of a sentence counts.
    let lower = line.to_ascii_lowercase();
    for note in NOTES {
        for (at, _) in lower.match_indices(note) {
            let before = &lower[..at];
            if before.ends_with("docs/") {
                continue;
            }
            if is_markdown && (before.ends_with("](") || in_link_text(line, at)) {
                continue; // a link, whose target (a) checks against the linking file's directory
            }
            if before
                .chars()
                .next_back()
                .is_some_and(|c| c != '/' && is_path_char(c))
            {
                continue; // another file name that ends the same way
            }
            let t = token(at, note.len());
            if !is_absolute(&t) && !is_shared(&t) {
                out.push((t, format!("outside the repository (write docs/{note})")));
            }
        }
    }
    for needle in ["shared/notes", "../shared"] {
        for (at, _) in line.match_indices(needle) {
            let t = token(at, needle.len());
            if !is_absolute(&t) {
                out.push((
                    t,
                    "outside the repository (a reader has no shared notes)".into(),
                ));
            }
        }
    }
    for (at, _) in line.match_indices(MACHINE_ROOT) {
        if line[..at].chars().next_back().is_some_and(is_path_char) {
            continue; // preceded by a path character: a relative path that merely contains it
        }
        out.push((
            token(at, MACHINE_ROOT.len()),
            "absolute path of one machine (use a path relative to the repository)".into(),
        ));
    }
    out.sort();
    out.dedup();
    out
}

/// True if `line[at..]` lies inside the text of a markdown link, `[... here ...](target)`.
fn in_link_text(line: &str, at: usize) -> bool {
    let before = &line[..at];
    let Some(open) = before.rfind('[') else {
        return false;
    };
    if before.rfind(']').is_some_and(|c| c > open) {
        return false;
    }
    let after = &line[at..];
    after
        .find("](")
        .is_some_and(|i| !after[..i].contains(['[', ']']))
}

/// Items cited as `docs/physics.md <item>` in one line (also as link text,
/// `[docs/physics.md](physics.md) A4`).
fn physics_items(line: &str) -> Vec<String> {
    const NEEDLE: &str = "docs/physics.md";
    let mut out = Vec::new();
    for (at, _) in line.match_indices(NEEDLE) {
        let mut after = &line[at + NEEDLE.len()..];
        if after.starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(rest) = after.strip_prefix("](") {
            after = rest.find(')').map_or("", |i| &rest[i + 1..]);
        }
        let after = after.trim_start_matches('`');
        let list: String = after
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || matches!(c, ' ' | '.' | ',' | '/' | '-'))
            .collect();
        for word in list.split([' ', ',', '/', '-']).filter(|w| !w.is_empty()) {
            let w = word.trim_end_matches('.');
            if matches!(w, "section" | "sections" | "and") {
                continue;
            }
            if is_item_id(w) || is_section_number(w) {
                out.push(w.to_string());
            } else {
                break;
            }
        }
    }
    out
}

/// `V11`, `S4`, `A2`, `F10`, `G3`.
fn is_item_id(w: &str) -> bool {
    let mut c = w.chars();
    matches!(c.next(), Some('V' | 'A' | 'S' | 'F' | 'G'))
        && (1..=2).contains(&c.clone().count())
        && c.all(|d| d.is_ascii_digit())
}

/// `2`, `1.3`, `5.2`.
fn is_section_number(w: &str) -> bool {
    let b = w.as_bytes();
    match b.len() {
        1 => b[0].is_ascii_digit(),
        3 => b[0].is_ascii_digit() && b[1] == b'.' && b[2].is_ascii_digit(),
        _ => false,
    }
}

/// The items docs/physics.md defines: first cells of table rows that are IDs, and the numbers
/// that start its headings.
fn physics_defined(text: &str) -> BTreeSet<String> {
    let mut set = BTreeSet::new();
    for line in text.lines() {
        let l = line.trim();
        if let Some(row) = l.strip_prefix('|') {
            let cell = row.split('|').next().unwrap_or("").trim().trim_matches('*');
            if is_item_id(cell) {
                set.insert(cell.to_string());
            }
        } else if l.starts_with('#') {
            let head = l.trim_start_matches('#').trim();
            let first = head.split_whitespace().next().unwrap_or("");
            let n = first.trim_end_matches('.');
            if is_section_number(n) {
                set.insert(n.to_string());
            }
        }
    }
    set
}

/// Runs every check over the listed files.
fn check(root: &Path) -> Vec<Problem> {
    let listed = listed_files(root);
    let tree = Tree::new(root, &listed);
    let physics = std::fs::read_to_string(root.join("docs/physics.md"))
        .map(|t| physics_defined(&t))
        .unwrap_or_default();
    let mut problems = Vec::new();
    for file in &listed {
        if file == SELF || !tree.files.contains(file) {
            continue;
        }
        let Ok(bytes) = std::fs::read(root.join(file)) else {
            continue;
        };
        let Ok(text) = String::from_utf8(bytes) else {
            continue; // binary (images)
        };
        if text.contains('\0') {
            continue;
        }
        let is_markdown = file.ends_with(".md");
        let mut in_fence = false;
        for (i, line) in text.lines().enumerate() {
            let mut push = |reference: String, missing: String| {
                problems.push(Problem {
                    file: file.clone(),
                    line: i + 1,
                    reference,
                    missing,
                })
            };
            if is_markdown && line.trim_start().starts_with("```") {
                in_fence = !in_fence;
            }
            if is_markdown && !in_fence {
                for target in markdown_links(line) {
                    match normalise(dir_of(file), &target) {
                        Some(rel) if tree.has(&rel) => {}
                        Some(rel) => push(format!("]({target})"), format!("missing ({rel})")),
                        None => push(
                            format!("]({target})"),
                            "missing (leaves the repository)".into(),
                        ),
                    }
                }
            }
            for (token, rel) in repo_paths(line) {
                if !tree.has(&rel) {
                    push(token, "missing".into());
                }
            }
            for token in other_md_mentions(line) {
                let beside = normalise(dir_of(file), &token);
                let at_root = normalise("", &token);
                if ![beside, at_root].iter().flatten().any(|r| tree.has(r)) {
                    push(
                        token,
                        "missing (neither beside the file nor at the root)".into(),
                    );
                }
            }
            for (token, why) in outside_refs(line, is_markdown) {
                push(token, why);
            }
            for item in physics_items(line) {
                if !physics.contains(&item) {
                    push(
                        format!("docs/physics.md {item}"),
                        "missing (no such item in docs/physics.md)".into(),
                    );
                }
            }
        }
    }
    problems.sort();
    problems.dedup();
    // Allowed references, and allow-list entries that no longer allow anything.
    let mut stale = Vec::new();
    for a in ALLOWED {
        if tree.on_disk(a.reference) {
            stale.push(Problem {
                file: SELF.into(),
                line: 0,
                reference: a.reference.into(),
                missing: format!(
                    "allow-list entry for {} ({}) is stale: the file exists now; remove the entry",
                    a.file, a.reason
                ),
            });
        }
    }
    problems.retain(|p| {
        !ALLOWED
            .iter()
            .any(|a| a.file == p.file && a.reference == p.reference)
    });
    problems.extend(stale);
    problems
}

#[test]
fn every_reference_to_a_repository_file_resolves() {
    let problems = check(&workspace_root());
    if problems.is_empty() {
        return;
    }
    let line = |p: &Problem| format!("  {}:{}: {} -> {}", p.file, p.line, p.reference, p.missing);
    let mut msg = format!(
        "{} reference(s) to files that are not in the repository:\n",
        problems.len()
    );
    for p in &problems {
        msg.push_str(&line(p));
        msg.push('\n');
    }
    panic!("{msg}");
}

#[test]
fn the_scanners_find_what_they_should() {
    // (a)
    assert_eq!(
        markdown_links("see [model](model.md#tyres) and [web](https://x.org/a.md) [t](#top)"),
        vec!["model.md"]
    );
    assert_eq!(
        normalise("docs", "../README.md").as_deref(),
        Some("README.md")
    );
    assert_eq!(normalise("", "../x.md"), None);
    // (b)
    let found =
        repo_paths(r#"concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/driver.md") and docs/ecu.md."#);
    assert_eq!(
        found.iter().map(|(_, r)| r.as_str()).collect::<Vec<_>>(),
        vec!["docs/driver.md", "docs/ecu.md"]
    );
    assert!(repo_paths("scenarios/<name>.toml, the scenarios/ folder, mydocs/x.md").is_empty());
    assert_eq!(repo_paths("fuzz/README.md")[0].1, "fuzz/README.md");
    assert_eq!(
        repo_paths("![yaw](docs/img/yaw.png)")[0].1,
        "docs/img/yaw.png"
    );
    // (d)
    assert_eq!(
        other_md_mentions("see model.md, fuzz/NOTES.md and docs/ecu.md; *.md, x.mdx"),
        vec!["model.md", "fuzz/NOTES.md"]
    );
    assert!(other_md_mentions("README.md and https://x.org/y.md").is_empty());
    // (c)
    let notes = concat!("phys", "ics.md");
    assert_eq!(outside_refs(&format!("see {notes} V11"), false).len(), 1);
    assert!(outside_refs(&format!("see docs/{notes} V11"), false).is_empty());
    assert!(outside_refs(&format!("[x]({notes})"), true).is_empty());
    let links = format!("[{notes}]({notes}) and [the {notes} page](x.md)");
    assert!(outside_refs(&links, true).is_empty());
    assert_eq!(
        outside_refs(&format!("P{} expects", &notes[1..]), false).len(),
        1
    );
    assert_eq!(outside_refs(concat!("in /wo", "rk/main/x"), false).len(), 1);
    assert!(outside_refs(concat!("src/wo", "rk/x"), false).is_empty());
    // items
    assert_eq!(
        physics_items("docs/physics.md V13/F5, both; docs/physics.md section 4 item 10; docs/physics.md 5.1-5.2: x"),
        vec!["V13", "F5", "4", "5.1", "5.2"]
    );
    assert!(physics_items("docs/physics.md expects").is_empty());
    assert_eq!(
        physics_items("([docs/physics.md](physics.md) A4)."),
        vec!["A4"]
    );
    let defined =
        physics_defined("## 2. Analytic\n### 5.3 Steps\n| V11 | T5 | x |\n| **S4** | T1 |\n");
    assert_eq!(
        defined.into_iter().collect::<Vec<_>>(),
        vec!["2", "5.3", "S4", "V11"]
    );
}
