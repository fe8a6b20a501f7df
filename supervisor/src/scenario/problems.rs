//! Every problem of a scenario file in one pass, each at its line.
//!
//! serde stops at the first error. The checker reads that error, finds the entry it is about in
//! the file's [`KeyMap`], takes the entry out of the text (blanked, so no line moves) and
//! deserialises again, until the text deserialises or an error cannot be taken out (a missing
//! key). A later problem that is only the echo of an entry taken out (`duration_s` missing after
//! `duration_s = "abc"` was taken out) is not reported again.

use super::locate::{KeyMap, Work};
use super::KeyError;
use serde::de::DeserializeOwned;

/// Where a problem is, for the message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Where {
    /// A 1-based line of the file.
    Line(usize),
    /// Caused by a command-line argument, as given (`--set KEY=VALUE`, `--duration 5`).
    Set(String),
    /// The file as a whole (the key is not written anywhere, e.g. a missing top-level key).
    File,
}

/// One problem of a scenario: what (the key and the reason) and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// Where it is.
    pub at: Where,
    /// The key and what is wrong with it.
    pub error: KeyError,
}

impl Problem {
    /// A problem at `at`.
    pub fn new(at: Where, error: KeyError) -> Self {
        Self { at, error }
    }
}

/// What a serde error says, read back from its text: serde's `de::Error` carries only a message,
/// in the fixed forms of `serde::de::Error::{unknown_field, unknown_variant, missing_field}`
/// (a test below pins them).
#[derive(Debug, Clone, PartialEq, Eq)]
enum SerdeSays {
    UnknownKey {
        key: String,
        expected: Vec<String>,
    },
    UnknownValue {
        value: String,
        expected: Vec<String>,
    },
    Missing {
        key: String,
    },
    Other,
}

/// The backtick-quoted words of `s`, in order.
fn quoted(s: &str) -> Vec<String> {
    s.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

fn read_serde(msg: &str) -> SerdeSays {
    let words = quoted(msg);
    let first = || words.first().cloned().unwrap_or_default();
    if msg.starts_with("unknown field `") {
        SerdeSays::UnknownKey {
            key: first(),
            expected: words[1..].to_vec(),
        }
    } else if msg.starts_with("unknown variant `") {
        SerdeSays::UnknownValue {
            value: first(),
            expected: words[1..].to_vec(),
        }
    } else if msg.starts_with("missing field `") {
        SerdeSays::Missing { key: first() }
    } else {
        SerdeSays::Other
    }
}

/// The candidate closest to `word` when it is close enough to be a misspelling: at most a third
/// of the word's letters wrong (at least one), compared without case.
pub fn did_you_mean<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    let w = word.to_lowercase();
    let limit = (w.chars().count() / 3).max(1);
    candidates
        .iter()
        .map(|c| (strsim::damerau_levenshtein(&w, &c.to_lowercase()), *c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

fn join_path(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

/// The result of deserialising a text with its bad entries taken out.
pub struct Deserialised<T> {
    /// The value from the text without the bad entries (None when one could not be taken out).
    pub value: Option<T>,
    /// Each problem, at the byte offset where it was found (None: not in the text).
    pub problems: Vec<(Option<usize>, KeyError)>,
    /// Paths of the entries taken out; problems under them later are echoes.
    pub removed: Vec<String>,
    /// Misspelt keys read under the spelling suggested for them: (suggested path, path as
    /// written), so a later problem with the value is placed at the misspelt key's line.
    pub renamed: Vec<(String, String)>,
}

/// Most rounds of take-out-and-retry: far more than a file has problems; a bound so that an
/// error that does not go away cannot loop.
const MAX_ROUNDS: usize = 200;

/// Deserialises `text` as `T`, reporting every problem serde finds. `keys_at(table_path)` gives
/// the keys valid in a table when they depend on the table's contents (a driver's kind), else
/// serde's list of the type's fields is used for "did you mean".
pub fn deserialise_all<T: DeserializeOwned>(
    text: &str,
    keys_at: &dyn Fn(&str) -> Option<Vec<&'static str>>,
) -> Deserialised<T> {
    let mut out = Deserialised {
        value: None,
        problems: Vec::new(),
        removed: Vec::new(),
        renamed: Vec::new(),
    };
    let Some(map) = KeyMap::parse(text) else {
        // Not TOML to the editor's parser either: one problem, serde's own, without a place.
        if let Err(e) = toml::from_str::<T>(text) {
            out.problems
                .push((None, KeyError::new("top level", e.message().trim())));
        }
        return out;
    };
    let mut work = Work::new(text);
    for _ in 0..MAX_ROUNDS {
        let e = match toml::from_str::<T>(work.text()) {
            Ok(v) => {
                out.value = Some(v);
                return out;
            }
            Err(e) => e,
        };
        let offset = e.span().map(|s| work.to_original(s.start));
        let entry = offset.and_then(|o| map.at(o)).cloned();
        let here = entry.as_ref().map_or("", |en| en.path.as_str());
        let msg = e.message().trim();
        let (key, reason) = match read_serde(msg) {
            SerdeSays::UnknownKey { key, expected } => {
                let table = here.strip_suffix(key.as_str()).unwrap_or(here);
                let table = table.strip_suffix('.').unwrap_or(table);
                let valid: Vec<&str> = match keys_at(table) {
                    Some(k) => k,
                    None => expected.iter().map(String::as_str).collect(),
                };
                let suggestion = did_you_mean(&key, &valid);
                // A misspelling of a key the table lacks is read under that key, so that what
                // follows (its value, the keys after it) is still checked.
                if let (Some(s), Some(en)) = (suggestion, &entry) {
                    let target = join_path(table, s);
                    if map.get(&target).is_none()
                        && !out.renamed.iter().any(|(t, _)| *t == target)
                        && work.rename(en, s)
                    {
                        out.problems.push((
                            offset,
                            KeyError::new(
                                en.path.clone(),
                                format!("unknown key; did you mean `{s}`?"),
                            ),
                        ));
                        out.renamed.push((target, en.path.clone()));
                        continue;
                    }
                }
                let reason = match suggestion {
                    Some(s) => format!("unknown key; did you mean `{s}`?"),
                    None if valid.is_empty() => "unknown key (this table takes none)".to_string(),
                    None => format!("unknown key; this table takes: {}", valid.join(", ")),
                };
                (join_path(table, &key), reason)
            }
            SerdeSays::UnknownValue { value, expected } => {
                let valid: Vec<&str> = expected.iter().map(String::as_str).collect();
                let reason = match did_you_mean(&value, &valid) {
                    Some(s) => format!("unknown value \"{value}\"; did you mean \"{s}\"?"),
                    None => format!("unknown value \"{value}\"; one of: {}", valid.join(", ")),
                };
                (here.to_string(), reason)
            }
            SerdeSays::Missing { key } => {
                // The error's span is the table lacking the key (the whole text for the top).
                let span = e
                    .span()
                    .map(|s| work.to_original(s.start)..work.to_original(s.end));
                let table = span.as_ref().and_then(|s| map.table_at(s));
                let offset = table.map(|_| offset).unwrap_or(None);
                let path = join_path(table.map_or("", |t| t.path.as_str()), &key);
                if !out.removed.iter().any(|r| under(&path, r)) || out.problems.is_empty() {
                    out.problems.push((offset, KeyError::new(path, "missing")));
                }
                // Nothing to take out: the text cannot be read further.
                return out;
            }
            SerdeSays::Other => (
                if here.is_empty() {
                    "top level".to_string()
                } else {
                    here.to_string()
                },
                msg.to_string(),
            ),
        };
        let echo = out.removed.iter().any(|r| under(&key, r));
        match entry {
            Some(en) if !out.removed.contains(&en.path) => {
                if !echo {
                    out.problems.push((offset, KeyError::new(key, reason)));
                }
                work.blank(&en);
                out.removed.push(en.path);
            }
            // Not in the text, or taken out already and still failing: stop, saying so
            // unless this is an echo of what is reported.
            _ => {
                if !echo || out.problems.is_empty() {
                    out.problems.push((offset, KeyError::new(key, reason)));
                }
                return out;
            }
        }
    }
    out
}

/// True when `path` is `root` or inside it (`a.b` is under `a`, `a.bc` is not).
pub fn under(path: &str, root: &str) -> bool {
    path == root
        || path
            .strip_prefix(root)
            .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        amplitude_nm: Option<f64>,
        period_s: Option<f64>,
        shape: Option<Shape>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    enum Shape {
        Sine,
        PulsePair,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        duration_s: f64,
        inner: Inner,
    }

    #[test]
    fn serde_messages_read_back_as_they_are_written() {
        // The forms of serde::de::Error's provided methods, as serde writes them.
        use serde::de::Error as _;
        let m = |e: toml::de::Error| read_serde(e.message());
        assert_eq!(
            m(toml::de::Error::unknown_field("ab", &["a", "b", "c"])),
            SerdeSays::UnknownKey {
                key: "ab".into(),
                expected: vec!["a".into(), "b".into(), "c".into()]
            }
        );
        assert_eq!(
            m(toml::de::Error::unknown_field("x", &["a", "b"])),
            SerdeSays::UnknownKey {
                key: "x".into(),
                expected: vec!["a".into(), "b".into()]
            }
        );
        assert_eq!(
            m(toml::de::Error::unknown_field("x", &[])),
            SerdeSays::UnknownKey {
                key: "x".into(),
                expected: vec![]
            }
        );
        assert_eq!(
            m(toml::de::Error::unknown_variant("sin", &["sine"])),
            SerdeSays::UnknownValue {
                value: "sin".into(),
                expected: vec!["sine".into()]
            }
        );
        assert_eq!(
            m(toml::de::Error::missing_field("duration_s")),
            SerdeSays::Missing {
                key: "duration_s".into()
            }
        );
    }

    #[test]
    fn suggestions_are_close_spellings_only() {
        let keys = ["amplitude_nm", "period_s", "start_s", "shape", "ramp_s"];
        assert_eq!(did_you_mean("amplitud_nm", &keys), Some("amplitude_nm"));
        assert_eq!(did_you_mean("Period_S", &keys), Some("period_s"));
        assert_eq!(did_you_mean("strat_s", &keys), Some("start_s"));
        assert_eq!(did_you_mean("frequency_hz", &keys), None);
        assert_eq!(did_you_mean("x", &keys), None);
    }

    fn none(_: &str) -> Option<Vec<&'static str>> {
        None
    }

    #[test]
    fn every_problem_is_found_at_its_own_offset_and_echoes_are_dropped() {
        let text = "duration_s = \"long\"\n\n[inner]\namplitud_nm = 1.0\nperiod_s = 3.0\nshape = \"sin\"\nperiodd_s = 2\n";
        let d = deserialise_all::<Outer>(text, &none);
        let lines: Vec<(usize, &str, &str)> = d
            .problems
            .iter()
            .map(|(o, k)| {
                (
                    super::super::locate::line_of(text, o.unwrap()),
                    k.key.as_str(),
                    k.reason.as_str(),
                )
            })
            .collect();
        let mut got: Vec<(usize, &str)> = lines.iter().map(|(l, k, _)| (*l, *k)).collect();
        got.sort();
        assert_eq!(
            got,
            vec![
                (1, "duration_s"),
                (4, "inner.amplitud_nm"),
                (6, "inner.shape"),
                (7, "inner.periodd_s")
            ],
            "{lines:?}"
        );
        let reason = |key: &str| lines.iter().find(|l| l.1 == key).unwrap().2;
        assert!(reason("inner.amplitud_nm").contains("did you mean `amplitude_nm`"));
        assert!(reason("inner.shape").contains("did you mean \"sine\""));
        // duration_s was taken out for its type; its "missing" echo is not a second problem.
        assert_eq!(d.problems.len(), 4);
        assert!(d.value.is_none());
    }

    #[test]
    fn keys_valid_in_a_table_can_come_from_its_contents() {
        let text = "duration_s = 1.0\n[inner]\nperiodd_s = 1\n";
        let only_amplitude = |t: &str| (t == "inner").then(|| vec!["amplitude_nm"]);
        let d = deserialise_all::<Outer>(text, &only_amplitude);
        assert_eq!(d.problems.len(), 1);
        assert_eq!(d.problems[0].1.key, "inner.periodd_s");
        assert_eq!(
            d.problems[0].1.reason,
            "unknown key; this table takes: amplitude_nm"
        );
        assert!(d.value.is_some(), "the rest of the text deserialises");
    }

    #[test]
    fn a_missing_key_is_placed_in_its_table_or_at_the_top() {
        #[derive(Debug, Deserialize)]
        #[allow(dead_code)]
        struct V {
            a: f64,
        }
        #[derive(Debug, Deserialize)]
        #[allow(dead_code)]
        struct R {
            top: f64,
            vehicle: V,
        }
        let cases = [
            ("top = 1\n[vehicle]\nb = 1\n\n# c\n", "vehicle.a", Some(2)),
            ("[vehicle]\nb = 1\n", "vehicle.a", Some(1)),
            ("top = 1\nvehicle = { b = 1 }\n", "vehicle.a", Some(2)),
            ("[vehicle]\na = 1\n", "top", None),
            ("name = 1\n[vehicle]\na = 1\n", "top", None),
        ];
        for (text, key, line) in cases {
            let d = deserialise_all::<R>(text, &none);
            assert_eq!(d.problems.len(), 1, "{text:?}: {:?}", d.problems);
            let (offset, e) = &d.problems[0];
            assert_eq!(e.key, key, "{text:?}");
            assert_eq!(
                offset.map(|o| super::super::locate::line_of(text, o)),
                line,
                "{text:?}"
            );
        }
    }
}
