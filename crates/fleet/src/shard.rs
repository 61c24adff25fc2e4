//! Sharding: which samples a shard `K/N` runs.
//!
//! Samples are dealt round-robin: shard K of N (K = 1..N) runs the sample indices
//! `i` with `i % N == K − 1`, in increasing order. Round-robin keeps shards balanced
//! even when the cost of a sample depends on its index (sweeps); the merge puts rows
//! back in sample order, so the merged output equals the unsharded one exactly.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A share of a study: shard `k` of `n` (1 ≤ k ≤ n).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based shard number.
    pub k: u64,
    /// Number of shards.
    pub n: u64,
}

/// A `--shard` value that is not `K/N` with 1 ≤ K ≤ N.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("shard `{given}`: {reason}")]
pub struct ShardError {
    /// The text given.
    pub given: String,
    /// What is wrong.
    pub reason: String,
}

impl Shard {
    /// The whole study: shard 1 of 1.
    pub const WHOLE: Shard = Shard { k: 1, n: 1 };

    /// Shard `k` of `n`, checked.
    pub fn new(k: u64, n: u64) -> Result<Self, ShardError> {
        if n == 0 || k == 0 || k > n {
            return Err(ShardError {
                given: format!("{k}/{n}"),
                reason: "expected K/N with 1 ≤ K ≤ N".into(),
            });
        }
        Ok(Shard { k, n })
    }

    /// Whether this is the whole study.
    pub fn is_whole(self) -> bool {
        self.n == 1
    }

    /// Number of samples of a `samples`-sample study that fall in this shard.
    pub fn count(self, samples: u64) -> u64 {
        let first = self.k - 1;
        if first >= samples {
            0
        } else {
            (samples - 1 - first) / self.n + 1
        }
    }

    /// The `j`-th sample index of this shard (0-based `j`).
    pub fn index(self, j: u64) -> u64 {
        self.k - 1 + j * self.n
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl FromStr for Shard {
    type Err = ShardError;
    fn from_str(s: &str) -> Result<Self, ShardError> {
        let bad = || ShardError {
            given: s.to_string(),
            reason: "expected K/N with 1 ≤ K ≤ N, e.g. 3/8".into(),
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: u64 = k.trim().parse().map_err(|_| bad())?;
        let n: u64 = n.trim().parse().map_err(|_| bad())?;
        Shard::new(k, n).map_err(|_| bad())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_samples() {
        for samples in [0u64, 1, 2, 7, 10, 11] {
            for n in 1..5u64 {
                let mut all: Vec<u64> = (1..=n)
                    .flat_map(|k| {
                        let s = Shard::new(k, n).unwrap();
                        (0..s.count(samples)).map(move |j| s.index(j))
                    })
                    .collect();
                all.sort_unstable();
                assert_eq!(all, (0..samples).collect::<Vec<_>>());
            }
        }
    }

    #[test]
    fn parses() {
        assert_eq!("2/3".parse::<Shard>().unwrap(), Shard { k: 2, n: 3 });
        for bad in ["0/3", "4/3", "1/0", "x", "1/2/3", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
