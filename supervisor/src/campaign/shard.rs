//! `--shard K/N`: the K-th of N deterministic slices of a campaign.
//!
//! Every shard expands the same campaign file, so each can compute the whole assignment on
//! its own: variants sorted by simulated time (longest first) and then by stable id, each
//! given to the shard with the least simulated time so far (lowest index on a tie). The
//! result depends only on the set of variants, not on the order of the file's tables, and the
//! shards' simulated times differ by at most one variant's duration.

use std::fmt;
use std::str::FromStr;

/// One slice of a campaign: `index` of `count`, 1-based as on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// K in `K/N` (1..=N).
    pub index: usize,
    /// N in `K/N`.
    pub count: usize,
}

/// Why a `--shard` value is not `K/N`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardParseError {
    /// Not two numbers around a slash.
    #[error("--shard {0:?} is not K/N with whole numbers (e.g. 2/3)")]
    Syntax(String),
    /// K outside 1..=N.
    #[error("--shard {index}/{count}: K must be between 1 and N (N at least 1)")]
    Range {
        /// K.
        index: usize,
        /// N.
        count: usize,
    },
}

impl FromStr for Shard {
    type Err = ShardParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let syntax = || ShardParseError::Syntax(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(syntax)?;
        let index: usize = k.trim().parse().map_err(|_| syntax())?;
        let count: usize = n.trim().parse().map_err(|_| syntax())?;
        if count == 0 || index == 0 || index > count {
            return Err(ShardParseError::Range { index, count });
        }
        Ok(Shard { index, count })
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard (1-based) of every variant, given each one's stable id and simulated duration
/// \[s\], in the order given.
pub fn assign(variants: &[(&str, f64)], count: usize) -> Vec<usize> {
    let count = count.max(1);
    let mut order: Vec<usize> = (0..variants.len()).collect();
    order.sort_by(|&a, &b| {
        let (ia, da) = variants[a];
        let (ib, db) = variants[b];
        db.total_cmp(&da).then_with(|| ia.cmp(ib))
    });
    // Simulated time per shard in whole microseconds: integer sums, so the assignment does not
    // depend on the order of float additions.
    let mut load_us = vec![0u64; count];
    let mut out = vec![0; variants.len()];
    for i in order {
        let k = (0..count)
            .min_by_key(|&k| (load_us[k], k))
            .expect("count >= 1");
        load_us[k] += (variants[i].1.max(0.0) * 1e6).round() as u64;
        out[i] = k + 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_of_n_parses_and_refuses_nonsense() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        assert!(matches!(
            "0/3".parse::<Shard>(),
            Err(ShardParseError::Range { .. })
        ));
        assert!(matches!(
            "4/3".parse::<Shard>(),
            Err(ShardParseError::Range { .. })
        ));
        assert!(matches!(
            "2-3".parse::<Shard>(),
            Err(ShardParseError::Syntax(_))
        ));
        assert!(matches!(
            "a/3".parse::<Shard>(),
            Err(ShardParseError::Syntax(_))
        ));
    }

    #[test]
    fn shards_are_balanced_by_simulated_time_and_independent_of_order() {
        let ids: Vec<String> = (0..23).map(|i| format!("{:012x}", i * 7919)).collect();
        let durations: Vec<f64> = (0..23)
            .map(|i| if i % 5 == 0 { 6.0 } else { 2.5 })
            .collect();
        let v: Vec<(&str, f64)> = ids.iter().map(|s| s.as_str()).zip(durations).collect();
        let a = assign(&v, 3);
        let mut per = [0.0f64; 3];
        for (k, (_, d)) in a.iter().zip(&v) {
            per[k - 1] += d;
        }
        let max = per.iter().cloned().fold(f64::MIN, f64::max);
        let min = per.iter().cloned().fold(f64::MAX, f64::min);
        assert!(max - min <= 6.0, "{per:?}");
        // the same variants in another order land in the same shards
        let mut rev = v.clone();
        rev.reverse();
        let mut b = assign(&rev, 3);
        b.reverse();
        assert_eq!(a, b);
    }
}
