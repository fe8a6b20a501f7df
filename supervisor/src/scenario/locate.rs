//! Where each key of a scenario file is: dotted paths (`driver.amplitude_nm`, `faults[2].kind`)
//! mapped to the bytes they occupy, so a problem can name its line and the checker can take a
//! bad entry out of the text and look for the next problem.
//!
//! Taking an entry out overwrites its bytes with spaces (newlines kept): every other entry keeps
//! its offset and line, so the lines reported after several rounds are the user's lines.

use std::ops::Range;
use toml_edit::{ImDocument, Item, Table, Value};

/// One key of the file: its dotted path and the byte ranges it occupies (a key-value pair is one
/// range; a table is its header plus everything in it).
#[derive(Debug, Clone)]
pub struct Entry {
    /// Dotted path, arrays of tables indexed: `faults[0].start_s`.
    pub path: String,
    /// Where the key's own name is written (its last component), when it is.
    pub key_span: Option<Range<usize>>,
    /// A table (with a header, inline, or an element of an array of tables).
    pub table: bool,
    ranges: Vec<Range<usize>>,
}

impl Entry {
    fn start(&self) -> usize {
        self.ranges.iter().map(|r| r.start).min().unwrap_or(0)
    }

    fn contains(&self, offset: usize) -> bool {
        self.ranges.iter().any(|r| r.contains(&offset))
    }

    fn extent(&self) -> usize {
        self.ranges.iter().map(|r| r.len()).sum()
    }
}

/// The keys of one TOML text.
#[derive(Debug, Clone, Default)]
pub struct KeyMap {
    entries: Vec<Entry>,
}

impl KeyMap {
    /// Maps `text`; None when it is not TOML (the syntax error is reported elsewhere).
    pub fn parse(text: &str) -> Option<KeyMap> {
        let doc = ImDocument::parse(text).ok()?;
        let mut entries = Vec::new();
        walk_table(doc.as_table(), "", &mut entries);
        Some(KeyMap { entries })
    }

    /// The innermost entry at byte `offset`.
    pub fn at(&self, offset: usize) -> Option<&Entry> {
        self.entries
            .iter()
            .filter(|e| e.contains(offset))
            .min_by_key(|e| e.extent())
    }

    /// The table a "missing key" error is about, from the error's span: toml gives a table's
    /// span from its header (an inline table: its braces) to the end of its last entry, and an
    /// empty span or the first top-level entries for the document itself (None here).
    pub fn table_at(&self, span: &Range<usize>) -> Option<&Entry> {
        let bounds = |e: &Entry| {
            let start = e.ranges.iter().map(|r| r.start).min().unwrap_or(0);
            let end = e.ranges.iter().map(|r| r.end).max().unwrap_or(0);
            (start, end)
        };
        let tables = || self.entries.iter().filter(|e| e.table);
        tables()
            .filter(|e| {
                let (start, end) = bounds(e);
                start <= span.start && end == span.end
            })
            .min_by_key(|e| e.extent())
            .or_else(|| {
                tables()
                    .filter(|e| !span.is_empty() && bounds(e).0 == span.start)
                    .min_by_key(|e| e.extent())
            })
    }

    /// The entry of `path`, if the file has that key.
    pub fn get(&self, path: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.path == path)
    }

    /// The 1-based line where `path` is written: the key itself, else the nearest enclosing
    /// table the file has (a missing key is reported at its table).
    pub fn line_of(&self, text: &str, path: &str) -> Option<usize> {
        let mut p = path;
        loop {
            if let Some(e) = self.get(p) {
                return Some(line_of(text, e.start()));
            }
            p = parent(p)?;
        }
    }
}

/// The path one level up: `a.b[2].c` -> `a.b[2]` -> `a.b` -> `a`; None at the top.
fn parent(path: &str) -> Option<&str> {
    let cut = path.rfind(['.', '['])?;
    Some(&path[..cut])
}

/// 1-based line of byte `offset`.
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = floor_char_boundary(text, offset.min(text.len()));
    text[..end].matches('\n').count() + 1
}

fn floor_char_boundary(text: &str, mut i: usize) -> usize {
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// The text being checked, with entries taken out (blanked) or renamed. Blanking keeps every
/// offset; a rename shifts what follows, so offsets are translated between the file as written
/// and the text as it is now.
#[derive(Debug, Clone)]
pub struct Work {
    text: String,
    /// (end of the renamed key in the original text, change in length).
    edits: Vec<(usize, isize)>,
}

impl Work {
    /// The file as written.
    pub fn new(text: &str) -> Self {
        Self {
            text: text.to_string(),
            edits: Vec::new(),
        }
    }

    /// The text as it is now.
    pub fn text(&self) -> &str {
        &self.text
    }

    fn shift_before(&self, original: usize) -> isize {
        self.edits
            .iter()
            .filter(|(end, _)| *end <= original)
            .map(|(_, d)| d)
            .sum()
    }

    fn to_now(&self, original: usize) -> usize {
        original.saturating_add_signed(self.shift_before(original))
    }

    /// The offset in the file as written of an offset in the text now.
    pub fn to_original(&self, now: usize) -> usize {
        let shift: isize = self
            .edits
            .iter()
            .filter(|(end, _)| self.to_now(*end) <= now)
            .map(|(_, d)| d)
            .sum();
        now.saturating_add_signed(-shift)
    }

    /// Overwrites the entry's bytes with spaces, keeping newlines. A dotted key's prefix on the
    /// same line (`reference.` before `gain = 1`) goes with it.
    pub fn blank(&mut self, entry: &Entry) {
        let mut bytes = std::mem::take(&mut self.text).into_bytes();
        for r in &entry.ranges {
            let end = self.to_now(r.end).min(bytes.len());
            let mut start = self.to_now(r.start).min(end);
            // Back to the line start when only a dotted prefix or indentation precedes the key.
            let line_start = bytes[..start]
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
            if bytes[line_start..start].iter().all(|&b| {
                b.is_ascii_alphanumeric()
                    || matches!(b, b'_' | b'-' | b'.' | b' ' | b'\t' | b'"' | b'\'')
            }) {
                start = line_start;
            }
            for b in &mut bytes[start..end] {
                if *b != b'\n' && *b != b'\r' {
                    *b = b' ';
                }
            }
        }
        // Spans end on character boundaries and the bytes before a key that are blanked are
        // ASCII, so this stays UTF-8; a lossy copy would only cost the rest of the check.
        self.text = String::from_utf8(bytes)
            .unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned());
    }

    /// Writes `name` in place of the entry's key (a bare key: letters, digits, `_`, `-`).
    /// False when the entry has no key of its own in the text.
    pub fn rename(&mut self, entry: &Entry, name: &str) -> bool {
        let Some(k) = &entry.key_span else {
            return false;
        };
        let (start, end) = (self.to_now(k.start), self.to_now(k.end));
        if end > self.text.len()
            || !self.text.is_char_boundary(start)
            || !self.text.is_char_boundary(end)
        {
            return false;
        }
        self.text.replace_range(start..end, name);
        self.edits
            .push((k.end, name.len() as isize - (k.end - k.start) as isize));
        true
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Pushes an entry per key of `t` (recursively) and returns every range `t`'s contents occupy.
fn walk_table(t: &Table, prefix: &str, out: &mut Vec<Entry>) -> Vec<Range<usize>> {
    let mut all = Vec::new();
    for (k, item) in t.iter() {
        let path = join(prefix, k);
        let key_span = t.key(k).and_then(|key| key.span());
        let ranges = walk_item(item, key_span.clone(), &path, out);
        all.extend(ranges.iter().cloned());
        out.push(Entry {
            path,
            key_span,
            table: item.is_table_like(),
            ranges,
        });
    }
    all
}

fn walk_item(
    item: &Item,
    key_span: Option<Range<usize>>,
    path: &str,
    out: &mut Vec<Entry>,
) -> Vec<Range<usize>> {
    match item {
        Item::None => Vec::new(),
        Item::Value(v) => {
            if let Value::InlineTable(it) = v {
                for (k, member) in it.iter() {
                    let ks = it.key(k).and_then(|key| key.span());
                    let p = join(path, k);
                    let ranges = walk_item(&Item::Value(member.clone()), ks.clone(), &p, out);
                    out.push(Entry {
                        path: p,
                        key_span: ks,
                        table: member.is_inline_table(),
                        ranges,
                    });
                }
            }
            match (key_span, v.span()) {
                (Some(k), Some(val)) => std::iter::once(k.start..val.end.max(k.end)).collect(),
                (k, val) => k.into_iter().chain(val).collect(),
            }
        }
        Item::Table(sub) => {
            let mut ranges: Vec<Range<usize>> = Vec::new();
            if !sub.is_dotted() && !sub.is_implicit() {
                ranges.extend(sub.span());
            }
            ranges.extend(walk_table(sub, path, out));
            ranges
        }
        Item::ArrayOfTables(arr) => {
            let mut ranges = Vec::new();
            for (i, sub) in arr.iter().enumerate() {
                let p = format!("{path}[{i}]");
                let mut r: Vec<Range<usize>> = sub.span().into_iter().collect();
                r.extend(walk_table(sub, &p, out));
                ranges.extend(r.iter().cloned());
                out.push(Entry {
                    path: p,
                    key_span: None,
                    table: true,
                    ranges: r,
                });
            }
            ranges
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "name = \"x\"\n\n[vehicle]\nspeed_kmh = 80.0\nmu = 0.9\n\n[ecu]\nreference.gain = 2\n\n[[faults]]\nkind = \"a\"\n\n[[faults]]\nkind = \"b\"\npoints = [\n  1,\n  2,\n]\n";

    #[test]
    fn paths_and_lines_are_those_of_the_file() {
        let m = KeyMap::parse(TEXT).unwrap();
        assert_eq!(m.line_of(TEXT, "name"), Some(1));
        assert_eq!(m.line_of(TEXT, "vehicle"), Some(3));
        assert_eq!(m.line_of(TEXT, "vehicle.mu"), Some(5));
        assert_eq!(m.line_of(TEXT, "ecu.reference.gain"), Some(8));
        assert_eq!(m.line_of(TEXT, "faults[1].kind"), Some(14));
        assert_eq!(m.line_of(TEXT, "faults[1].points"), Some(15));
        // A missing key is found at its table.
        assert_eq!(m.line_of(TEXT, "vehicle.params"), Some(3));
        assert_eq!(m.line_of(TEXT, "nothing.here"), None);
        let mu = TEXT.find("mu =").unwrap();
        assert_eq!(m.at(mu + 1).unwrap().path, "vehicle.mu");
    }

    #[test]
    fn blanking_keeps_every_other_line_and_the_text_parses() {
        let m = KeyMap::parse(TEXT).unwrap();
        for path in [
            "vehicle.mu",
            "ecu.reference.gain",
            "faults[1].points",
            "vehicle",
            "faults[0]",
        ] {
            let mut w = Work::new(TEXT);
            w.blank(m.get(path).unwrap());
            let t = w.text().to_string();
            assert_eq!(t.len(), TEXT.len(), "{path}");
            assert_eq!(t.lines().count(), TEXT.lines().count(), "{path}");
            let after = KeyMap::parse(&t).unwrap_or_else(|| panic!("{path}: {t}"));
            // Taking out an array element renumbers the ones after it.
            let gone = if path == "faults[0]" {
                "faults[1]"
            } else {
                path
            };
            assert!(after.get(gone).is_none(), "{path} still there: {t}");
            assert_eq!(after.line_of(&t, "name"), Some(1));
            if path != "vehicle" {
                assert_eq!(after.line_of(&t, "vehicle.speed_kmh"), Some(4), "{path}");
            }
        }
    }

    #[test]
    fn a_rename_moves_later_offsets_and_they_translate_back() {
        let m = KeyMap::parse(TEXT).unwrap();
        let mut w = Work::new(TEXT);
        assert!(w.rename(m.get("vehicle.mu").unwrap(), "mu_road"));
        let now = w.text().to_string();
        let kind_now = now.find("kind = \"a\"").unwrap();
        assert_eq!(w.to_original(kind_now), TEXT.find("kind = \"a\"").unwrap());
        let speed = TEXT.find("speed_kmh").unwrap();
        assert_eq!(w.to_original(now.find("speed_kmh").unwrap()), speed);
        // Blanking after a rename hits the entry's bytes as they are now.
        w.blank(m.get("faults[0]").unwrap());
        let after = KeyMap::parse(w.text()).unwrap();
        assert!(after.get("vehicle.mu_road").is_some());
        assert!(after.get("faults[1]").is_none(), "one array element left");
        assert_eq!(after.line_of(w.text(), "faults[0].kind"), Some(14));
    }
}
