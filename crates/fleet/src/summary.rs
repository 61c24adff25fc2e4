//! What a study's result folder records, independent of how it is written: the header
//! that identifies a study (`shard.json`, `summary.json`), the column layout of
//! `samples.csv` / `samples.parquet`, and the statistics of `summary.json` (percentiles,
//! the Wilson interval, Spearman rank correlations). The writers live in the CLI
//! (`crates/cli/fleet_output.rs`); this module does no I/O.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::eval::Evaluator;
use super::shard::Shard;
use super::study::{Param, Study};

/// Format tag of `shard.json`.
pub const SHARD_FORMAT: &str = "sortie-fleet-shard/1";

/// Most rows kept for rank correlations and scatter plots.
pub const SUBSAMPLE_MAX: u64 = 2000;

/// Result columns after the parameters.
/// Result columns after the parameters (`mission` names the mission flown, or the
/// workload; `laps` is the flight time in laps of the mission or workload; `failed` is
/// the first constraint that failed, `none` when feasible).
pub const RESULT_COLUMNS: [&str; 9] = [
    "mission",
    "feasible",
    "flight_time_s",
    "charge_ah",
    "v_b_min_v",
    "soc_end",
    "laps",
    "end_reason",
    "failed",
];

/// One declared parameter as recorded in `shard.json` and `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamInfo {
    /// Column name.
    pub name: String,
    /// The distribution as declared (e.g. `{"dist":"uniform","min":0,"max":0.3}`).
    pub distribution: serde_json::Value,
    /// Whether it takes more than one value.
    pub varied: bool,
    /// `None` if applied; else why the evaluator does not apply it.
    pub not_applied: Option<String>,
}

/// What identifies a study's outputs: identical for all its shards and the merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyHeader {
    /// Study name.
    pub name: String,
    /// Study file name (without folder).
    pub study_file: String,
    /// FNV-1a-64 of the study, vehicle and inputs files (hex).
    pub study_hash: String,
    /// Seed.
    pub seed: u64,
    /// Number of samples of the whole study.
    pub samples: u64,
    /// The evaluator: `check`, `endurance` or `electrical`.
    pub evaluate: String,
    /// `check` (one pass) or `endurance` (laps until a battery stop).
    pub compute: String,
    /// The mission files flown (sample i flies `missions[i % len]`), by file name.
    pub missions: Vec<String>,
    /// Vehicle name.
    pub vehicle: String,
    /// The evaluator's description.
    pub evaluator: String,
    /// `cycle` or `grid`.
    pub sweep: String,
    /// The declared parameters, in column order.
    pub parameters: Vec<ParamInfo>,
}

impl StudyHeader {
    /// The header of `study` evaluated by `eval`.
    pub fn new(study: &Study, eval: &(impl Evaluator + ?Sized)) -> Self {
        let not_applied = eval.not_applied();
        let parameters = study
            .parameters
            .iter()
            .map(|p| ParamInfo {
                name: p.param.name().to_string(),
                distribution: serde_json::to_value(&p.dist).unwrap_or(serde_json::Value::Null),
                varied: p.dist.is_varied(),
                not_applied: not_applied
                    .iter()
                    .find(|(q, _)| *q == p.param)
                    .map(|(_, why)| why.clone()),
            })
            .collect();
        Self {
            name: study.name.clone(),
            study_file: study
                .path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            study_hash: study.hash.clone(),
            seed: study.seed,
            samples: study.samples,
            evaluate: study.evaluate.name().to_string(),
            compute: study.compute.name().to_string(),
            missions: study
                .missions
                .iter()
                .map(|m| {
                    m.file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
                })
                .collect(),
            vehicle: study.vehicle.file.name.clone(),
            evaluator: eval.describe(),
            sweep: match study.sweep {
                super::study::Sweep::Cycle => "cycle".into(),
                super::study::Sweep::Grid => "grid".into(),
            },
            parameters,
        }
    }

    /// All column names of `samples.csv`.
    pub fn columns(&self) -> Vec<String> {
        let mut c = vec!["sample".to_string()];
        c.extend(self.parameters.iter().map(|p| p.name.clone()));
        c.extend(RESULT_COLUMNS.iter().map(|s| s.to_string()));
        c
    }

    /// The declared parameters, parsed back from their names.
    pub fn params(&self) -> Result<Vec<Param>, UnknownParam> {
        self.parameters
            .iter()
            .map(|p| Param::from_name(&p.name).ok_or_else(|| UnknownParam(p.name.clone())))
            .collect()
    }
}

/// A study header names a parameter this version does not know.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown parameter `{0}`")]
pub struct UnknownParam(pub String);

/// `shard.json`: which share of which study a folder holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// [`SHARD_FORMAT`].
    pub format: String,
    /// The shard.
    pub shard: Shard,
    /// Rows in `samples.csv`.
    pub rows: u64,
    /// The study.
    pub study: StudyHeader,
}

/// Order statistics of one result column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Smallest value.
    pub min: f64,
    /// 1st percentile (linear interpolation between order statistics, type 7).
    pub p01: f64,
    /// 5th percentile.
    pub p05: f64,
    /// 10th percentile.
    pub p10: f64,
    /// 25th percentile.
    pub p25: f64,
    /// Median.
    pub p50: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 95th percentile.
    pub p95: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest value.
    pub max: f64,
    /// Mean (summed in sample order).
    pub mean: f64,
}

impl Percentiles {
    /// Of `values` (any order; at least one).
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let h = p * (v.len() - 1) as f64;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(v.len() - 1);
            v[lo] + (h - lo as f64) * (v[hi] - v[lo])
        };
        Some(Self {
            min: v[0],
            p01: q(0.01),
            p05: q(0.05),
            p10: q(0.10),
            p25: q(0.25),
            p50: q(0.50),
            p75: q(0.75),
            p90: q(0.90),
            p95: q(0.95),
            p99: q(0.99),
            max: v[v.len() - 1],
            mean,
        })
    }
}

/// A binomial proportion with its Wilson score interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Proportion {
    /// Successes.
    pub count: u64,
    /// Trials.
    pub of: u64,
    /// count / of.
    pub fraction: f64,
    /// Lower end of the 95 % Wilson score interval.
    pub ci95_lo: f64,
    /// Upper end of the 95 % Wilson score interval.
    pub ci95_hi: f64,
}

/// z of a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

impl Proportion {
    /// `count` of `of` with the Wilson score interval (Wilson 1927):
    /// `(p + z²/2n ± z·√(p(1−p)/n + z²/4n²)) / (1 + z²/n)`, z = 1.96.
    pub fn wilson(count: u64, of: u64) -> Self {
        if of == 0 {
            return Self {
                count,
                of,
                fraction: 0.0,
                ci95_lo: 0.0,
                ci95_hi: 1.0,
            };
        }
        let n = of as f64;
        let p = count as f64 / n;
        let z2 = Z95 * Z95;
        let denom = 1.0 + z2 / n;
        let centre = p + z2 / (2.0 * n);
        let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
        Self {
            count,
            of,
            fraction: p,
            ci95_lo: ((centre - half) / denom).max(0.0),
            ci95_hi: ((centre + half) / denom).min(1.0),
        }
    }
}

/// How strongly a parameter drives the results (on the subsample).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Influence {
    /// Parameter.
    pub parameter: String,
    /// Spearman rank correlation with the flight time.
    pub spearman_flight_time: f64,
    /// Spearman rank correlation with feasibility (0/1).
    pub spearman_feasible: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The study.
    pub study: StudyHeader,
    /// The shard these rows are (`1/1` for a whole run or a merge).
    pub shard: Shard,
    /// Rows summarised.
    pub rows: u64,
    /// Feasible samples, with the Wilson 95 % interval.
    pub feasible: Proportion,
    /// Flight time \[s\].
    pub flight_time_s: Option<Percentiles>,
    /// Lowest terminal voltage \[V\].
    pub v_b_min_v: Option<Percentiles>,
    /// Rows by end reason.
    pub end_reasons: BTreeMap<String, u64>,
    /// Infeasible rows by the first constraint that failed.
    pub failed: BTreeMap<String, u64>,
    /// Feasible fraction of each mission (or the workload), with its Wilson interval.
    pub by_mission: BTreeMap<String, Proportion>,
    /// Rows in the subsample used for `influence` and the scatter plots (every
    /// `subsample_stride`-th sample index).
    pub subsample_rows: u64,
    /// Sample-index stride of the subsample.
    pub subsample_stride: u64,
    /// Varied parameters by decreasing |Spearman ρ| with the flight time (ties: with
    /// feasibility, then by name).
    pub influence: Vec<Influence>,
    /// Plot stems written (each as .png and .svg).
    pub plots: Vec<String>,
}

/// Feasible fraction in `bins` equal-width bins of `xs` (empty bins left out).
pub fn binned_fraction(xs: &[f64], ys: &[f64], bins: usize) -> (Vec<f64>, Vec<f64>) {
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return (Vec::new(), Vec::new());
    }
    let width = (hi - lo) / bins as f64;
    let mut sum = vec![0.0; bins];
    let mut count = vec![0u64; bins];
    for (x, y) in xs.iter().zip(ys) {
        let b = if width > 0.0 {
            (((x - lo) / width) as usize).min(bins - 1)
        } else {
            0
        };
        sum[b] += y;
        count[b] += 1;
    }
    let mut c = Vec::new();
    let mut f = Vec::new();
    for b in 0..bins {
        if count[b] > 0 {
            c.push(lo + (b as f64 + 0.5) * width);
            f.push(sum[b] / count[b] as f64);
        }
    }
    (c, f)
}

/// Ranks with ties averaged (1-based).
pub fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's ρ: the Pearson correlation of the ranks (0 when either side is constant).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    if n < 2 {
        return 0.0;
    }
    let rx = ranks(&x[..n]);
    let ry = ranks(&y[..n]);
    let m = (n as f64 + 1.0) / 2.0;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - m) * (b - m);
        sxx += (a - m) * (a - m);
        syy += (b - m) * (b - m);
    }
    if sxx == 0.0 || syy == 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}
