//! The study's result folder: `samples.csv`, `samples.parquet`, `summary.json`, plots
//! and `shard.json`, written as rows stream in; and the merge of shard folders.
//!
//! Everything written is a function of the rows in sample order and of the
//! [`StudyHeader`], so a merge of shards — which replays the shards' rows in sample
//! order into the same writer — produces the same bytes as the unsharded run.
//!
//! Memory: rows are written as they come; only the flight times, minimum voltages and
//! missions (18 bytes a sample, for the percentiles and the per-mission histogram) and a
//! subsample of at most
//! [`SUBSAMPLE_MAX`] rows (for the rank correlations and the scatter plots) are kept.
//!
//! The planner yields the rows ([`sortie_fleet::run`]); this module, in the CLI,
//! owns every byte written (the planner does not depend on sortie-report).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use sortie_fleet::study::{Param, SampleParams};
use sortie_fleet::summary::{
    binned_fraction, spearman, Influence, Percentiles, Proportion, ShardFile, RESULT_COLUMNS,
    SHARD_FORMAT, SUBSAMPLE_MAX,
};
use sortie_fleet::{FleetError, SampleOutcome, SampleRow, Shard, Sink, StudyHeader, Summary};
use sortie_report::{
    format_f64, write_json, CdfFigure, HistogramFigure, MarkerShape, OutputDir, ParquetColumn,
    ParquetType, ParquetWriter, ReportError, Rgb, Series, XyFigure, DEFAULT_ROW_GROUP_ROWS,
    PALETTE,
};

/// What can go wrong while writing or merging a study's results.
#[derive(Debug)]
pub enum OutputError {
    /// Writing an output failed.
    Report(ReportError),
    /// A result that is not a finite number.
    NonFinite {
        /// Sample index.
        sample: u64,
        /// Column.
        column: String,
        /// Value.
        value: f64,
    },
    /// Rows handed to a writer out of sample order.
    Order {
        /// Last index written.
        previous: u64,
        /// Offending index.
        next: u64,
    },
    /// A writer finished with a number of rows other than its shard's.
    Count {
        /// Rows of the shard.
        expected: u64,
        /// Rows written.
        found: u64,
    },
    /// Shard folders that cannot be merged.
    Merge {
        /// The folder at fault.
        dir: PathBuf,
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OutputError::Report(e) => write!(f, "{e}"),
            OutputError::NonFinite {
                sample,
                column,
                value,
            } => write!(
                f,
                "sample {sample}: column `{column}` is not finite ({value})"
            ),
            OutputError::Order { previous, next } => {
                write!(f, "rows out of order: sample {next} after {previous}")
            }
            OutputError::Count { expected, found } => {
                write!(f, "{found} rows written, the shard has {expected}")
            }
            OutputError::Merge { dir, reason } => write!(f, "{}: {reason}", dir.display()),
        }
    }
}

impl std::error::Error for OutputError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            OutputError::Report(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ReportError> for OutputError {
    fn from(e: ReportError) -> Self {
        OutputError::Report(e)
    }
}

/// Streams rows into a results folder (see the module docs). Also a [`Sink`].
pub struct FleetWriter {
    dir: OutputDir,
    header: StudyHeader,
    params: Vec<Param>,
    shard: Shard,
    expected_rows: u64,
    csv: BufWriter<File>,
    csv_path: PathBuf,
    parquet: Option<ParquetWriter>,
    rows: u64,
    last_index: Option<u64>,
    feasible: u64,
    flight: Vec<f64>,
    vmin: Vec<f64>,
    reasons: BTreeMap<String, u64>,
    failed: BTreeMap<String, u64>,
    by_mission: BTreeMap<String, (u64, u64)>,
    stride: u64,
    sub_params: Vec<Vec<f64>>,
    sub_flight: Vec<f64>,
    sub_feasible: Vec<f64>,
    /// Mission names in the order first met (sample order: the same for every shard
    /// split), for the per-mission plots.
    missions: Vec<String>,
    /// Index into `missions` of each sample (parallel to `flight`).
    flight_mission: Vec<u16>,
    /// Index into `missions` of each subsampled row.
    sub_mission: Vec<u16>,
}

impl std::fmt::Debug for FleetWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FleetWriter")
            .field("out", &self.dir.final_path())
            .field("shard", &self.shard)
            .field("rows", &self.rows)
            .finish()
    }
}

fn io(path: &Path, e: std::io::Error) -> OutputError {
    OutputError::Report(ReportError::Io {
        action: "writing",
        path: path.to_path_buf(),
        source: e,
    })
}

/// Adds one to `map[key]`.
fn count(map: &mut BTreeMap<String, u64>, key: &str) {
    if let Some(c) = map.get_mut(key) {
        *c += 1;
    } else {
        map.insert(key.to_string(), 1);
    }
}

/// A CSV-safe end reason (the evaluators emit snake_case tokens; anything that CSV would
/// need to quote is replaced by `_`).
fn clean_reason(r: &str) -> Cow<'_, str> {
    if r.contains([',', '"', '\n', '\r']) {
        Cow::Owned(r.replace([',', '"', '\n', '\r'], "_"))
    } else {
        Cow::Borrowed(r)
    }
}

impl FleetWriter {
    /// Starts the results folder `out` (atomic: it appears on [`FleetWriter::finish`])
    /// for `shard` of the study described by `header`.
    pub fn create(out: &Path, header: StudyHeader, shard: Shard) -> Result<Self, OutputError> {
        let params = header.params().map_err(|e| OutputError::Merge {
            dir: out.to_path_buf(),
            reason: e.to_string(),
        })?;
        let dir = OutputDir::create(out)?;
        let csv_path = dir.join("samples.csv");
        let file = File::create(&csv_path).map_err(|e| io(&csv_path, e))?;
        let mut csv = BufWriter::new(file);
        let columns = header.columns();
        writeln!(csv, "{}", columns.join(",")).map_err(|e| io(&csv_path, e))?;
        let types: Vec<(String, ParquetType)> = columns
            .iter()
            .map(|c| {
                let t = match c.as_str() {
                    "sample" => ParquetType::I64,
                    "feasible" => ParquetType::Bool,
                    "mission" | "end_reason" | "failed" => ParquetType::Str,
                    _ => ParquetType::F64,
                };
                (c.clone(), t)
            })
            .collect();
        let parquet =
            ParquetWriter::create(dir.join("samples.parquet"), &types, DEFAULT_ROW_GROUP_ROWS)?;
        let stride = header.samples.div_ceil(SUBSAMPLE_MAX).max(1);
        let n_params = params.len();
        Ok(Self {
            dir,
            expected_rows: shard.count(header.samples),
            header,
            params,
            shard,
            csv,
            csv_path,
            parquet: Some(parquet),
            rows: 0,
            last_index: None,
            feasible: 0,
            flight: Vec::new(),
            vmin: Vec::new(),
            reasons: BTreeMap::new(),
            failed: BTreeMap::new(),
            by_mission: BTreeMap::new(),
            stride,
            sub_params: vec![Vec::new(); n_params],
            sub_flight: Vec::new(),
            sub_feasible: Vec::new(),
            missions: Vec::new(),
            flight_mission: Vec::new(),
            sub_mission: Vec::new(),
        })
    }

    /// Writes a chunk of rows (in increasing sample order).
    pub fn push(&mut self, rows: &[SampleRow]) -> Result<(), OutputError> {
        let n_cols = self.params.len();
        let mut sample = Vec::with_capacity(rows.len());
        let mut pcols: Vec<Vec<f64>> = vec![Vec::with_capacity(rows.len()); n_cols];
        let mut feas = Vec::with_capacity(rows.len());
        let mut res: [Vec<f64>; 5] = Default::default();
        let mut mission = Vec::with_capacity(rows.len());
        let mut reason = Vec::with_capacity(rows.len());
        let mut failed = Vec::with_capacity(rows.len());
        let mut line = String::new();
        for r in rows {
            if self.last_index.is_some_and(|l| r.index <= l) {
                return Err(OutputError::Order {
                    previous: self.last_index.unwrap_or(0),
                    next: r.index,
                });
            }
            self.last_index = Some(r.index);
            let o = &r.outcome;
            let values = [o.flight_time_s, o.charge_ah, o.v_b_min_v, o.soc_end, o.laps];
            let names = ["flight_time_s", "charge_ah", "v_b_min_v", "soc_end", "laps"];
            for (v, name) in values.iter().zip(names) {
                if !v.is_finite() {
                    return Err(OutputError::NonFinite {
                        sample: r.index,
                        column: name.to_string(),
                        value: *v,
                    });
                }
            }
            line.clear();
            line.push_str(&r.index.to_string());
            for (j, p) in self.params.iter().enumerate() {
                let v = r.params.get(*p).unwrap_or(f64::NAN);
                if !v.is_finite() {
                    return Err(OutputError::NonFinite {
                        sample: r.index,
                        column: p.name().to_string(),
                        value: v,
                    });
                }
                line.push(',');
                line.push_str(&format_f64(v));
                pcols[j].push(v);
            }
            let name = clean_reason(&o.mission);
            line.push(',');
            line.push_str(&name);
            line.push_str(if o.feasible { ",true" } else { ",false" });
            for (k, v) in values.iter().enumerate() {
                line.push(',');
                line.push_str(&format_f64(*v));
                res[k].push(*v);
            }
            let why = clean_reason(&o.end_reason);
            line.push(',');
            line.push_str(&why);
            let fail = clean_reason(&o.failed);
            line.push(',');
            line.push_str(&fail);
            line.push('\n');
            self.csv
                .write_all(line.as_bytes())
                .map_err(|e| io(&self.csv_path, e))?;
            sample.push(r.index as i64);
            feas.push(o.feasible);
            self.feasible += u64::from(o.feasible);
            self.flight.push(o.flight_time_s);
            self.vmin.push(o.v_b_min_v);
            let m = self.mission_index(&name);
            self.flight_mission.push(m);
            count(&mut self.reasons, &why);
            if !o.feasible {
                count(&mut self.failed, &fail);
            }
            if let Some(c) = self.by_mission.get_mut(name.as_ref()) {
                c.0 += u64::from(o.feasible);
                c.1 += 1;
            } else {
                self.by_mission
                    .insert(name.to_string(), (u64::from(o.feasible), 1));
            }
            if r.index % self.stride == 0 {
                for (j, p) in self.params.iter().enumerate() {
                    self.sub_params[j].push(r.params.get(*p).unwrap_or(0.0));
                }
                self.sub_flight.push(o.flight_time_s);
                self.sub_feasible.push(f64::from(u8::from(o.feasible)));
                self.sub_mission.push(m);
            }
            mission.push(name.into_owned());
            reason.push(why.into_owned());
            failed.push(fail.into_owned());
        }
        let mut cols = Vec::with_capacity(n_cols + 10);
        cols.push(ParquetColumn::I64(sample));
        cols.extend(pcols.into_iter().map(ParquetColumn::F64));
        cols.push(ParquetColumn::Str(mission));
        cols.push(ParquetColumn::Bool(feas));
        let [a, b, c, d, e] = res;
        cols.extend([a, b, c, d].into_iter().map(ParquetColumn::F64));
        cols.push(ParquetColumn::F64(e));
        cols.push(ParquetColumn::Str(reason));
        cols.push(ParquetColumn::Str(failed));
        if let Some(p) = self.parquet.as_mut() {
            p.push(&cols)?;
        }
        self.rows += rows.len() as u64;
        Ok(())
    }

    /// Writes the summary, the plots and `shard.json`, and moves the folder into
    /// place. Refuses if the rows written are not exactly the shard's samples.
    pub fn finish(mut self) -> Result<(PathBuf, Summary), OutputError> {
        if self.rows != self.expected_rows {
            return Err(OutputError::Count {
                expected: self.expected_rows,
                found: self.rows,
            });
        }
        self.csv.flush().map_err(|e| io(&self.csv_path, e))?;
        if let Some(p) = self.parquet.take() {
            p.finish()?;
        }
        let mut influence: Vec<Influence> = self
            .params
            .iter()
            .zip(&self.header.parameters)
            .zip(&self.sub_params)
            .filter(|((_, info), _)| info.varied)
            .map(|((p, _), xs)| Influence {
                parameter: p.name().to_string(),
                spearman_flight_time: spearman(xs, &self.sub_flight),
                spearman_feasible: spearman(xs, &self.sub_feasible),
            })
            .collect();
        influence.sort_by(|a, b| {
            b.spearman_flight_time
                .abs()
                .total_cmp(&a.spearman_flight_time.abs())
                .then_with(|| {
                    b.spearman_feasible
                        .abs()
                        .total_cmp(&a.spearman_feasible.abs())
                })
                .then_with(|| a.parameter.cmp(&b.parameter))
        });
        let plots = self.plots(&influence)?;
        let summary = Summary {
            study: self.header.clone(),
            shard: self.shard,
            rows: self.rows,
            feasible: Proportion::wilson(self.feasible, self.rows),
            flight_time_s: Percentiles::of(&self.flight),
            v_b_min_v: Percentiles::of(&self.vmin),
            end_reasons: std::mem::take(&mut self.reasons),
            failed: std::mem::take(&mut self.failed),
            by_mission: self
                .by_mission
                .iter()
                .map(|(k, &(f, n))| (k.clone(), Proportion::wilson(f, n)))
                .collect(),
            subsample_rows: self.sub_flight.len() as u64,
            subsample_stride: self.stride,
            influence,
            plots,
        };
        write_json(self.dir.join("summary.json"), &summary)?;
        write_json(
            self.dir.join("shard.json"),
            &ShardFile {
                format: SHARD_FORMAT.into(),
                shard: self.shard,
                rows: self.rows,
                study: self.header.clone(),
            },
        )?;
        let path = self.dir.commit()?;
        Ok((path, summary))
    }

    /// The index of mission `name` in `self.missions` (added when first met).
    fn mission_index(&mut self, name: &str) -> u16 {
        if let Some(k) = self.missions.iter().position(|m| m == name) {
            return k as u16;
        }
        self.missions.push(name.to_string());
        (self.missions.len() - 1) as u16
    }

    /// The values of `v` whose mission (parallel `of`) is mission `m`.
    fn of_mission(v: &[f64], of: &[u16], m: usize) -> Vec<f64> {
        v.iter()
            .zip(of)
            .filter(|(_, &k)| usize::from(k) == m)
            .map(|(&x, _)| x)
            .collect()
    }

    /// The missions in name order, with their indices (plots list them sorted).
    fn missions_sorted(&self) -> Vec<(usize, &str)> {
        let mut v: Vec<(usize, &str)> = self
            .missions
            .iter()
            .enumerate()
            .map(|(k, m)| (k, m.as_str()))
            .collect();
        v.sort_by(|a, b| a.1.cmp(b.1));
        v
    }

    /// Flight-time histogram and CDF per mission; feasibility and flight time against
    /// the three most influential parameters, one series per mission (feasible and
    /// infeasible samples in two colours). When no parameter changes flight time or
    /// feasibility (every Spearman ρ is 0), no parameter is named and the histogram
    /// says so.
    fn plots(&self, influence: &[Influence]) -> Result<Vec<String>, OutputError> {
        let mut stems = Vec::new();
        if self.flight.is_empty() {
            return Ok(stems);
        }
        let dir = self.dir.path();
        let title = |what: &str| format!("{what} — {}", self.header.name);
        let missions = self.missions_sorted();
        let ranked: Vec<&Influence> = influence
            .iter()
            .filter(|i| i.spearman_flight_time != 0.0 || i.spearman_feasible != 0.0)
            .collect();
        let mut hist =
            HistogramFigure::grouped(title("Flight time per mission"), "flight time [s]");
        for &(k, name) in &missions {
            hist = hist.group(
                name,
                Self::of_mission(&self.flight, &self.flight_mission, k),
            );
        }
        if ranked.is_empty() {
            hist = hist.note(if influence.is_empty() {
                "no sampled parameter varies: none is ranked"
            } else {
                "no sampled parameter changes flight time or feasibility (every Spearman ρ = 0)"
            });
        }
        hist.write(dir, "flight_time_hist")?;
        stems.push("flight_time_hist".to_string());
        let mut cdf = CdfFigure::new(title("Flight time CDF per mission"), "flight time [s]");
        for &(k, name) in &missions {
            let mut sorted = Self::of_mission(&self.flight, &self.flight_mission, k);
            sorted.sort_by(f64::total_cmp);
            // At most SUBSAMPLE_MAX points in all, shared out by mission size.
            let cap = (SUBSAMPLE_MAX as usize * sorted.len()).div_ceil(self.flight.len());
            let m = sorted.len().min(cap.max(2));
            let picked: Vec<f64> = if m < 2 || sorted.len() < 2 {
                sorted.clone()
            } else {
                (0..m)
                    .map(|j| sorted[j * (sorted.len() - 1) / (m - 1)])
                    .collect()
            };
            cdf = cdf.sample(name, &picked);
        }
        cdf.write(dir, "flight_time_cdf")?;
        stems.push("flight_time_cdf".to_string());
        const FEASIBLE: Rgb = Rgb(44, 160, 44);
        const INFEASIBLE: Rgb = Rgb(214, 39, 40);
        const SHAPES: [MarkerShape; 4] = [
            MarkerShape::Circle,
            MarkerShape::Triangle,
            MarkerShape::Square,
            MarkerShape::Cross,
        ];
        for inf in ranked.iter().take(3) {
            let Some(j) = self.params.iter().position(|p| p.name() == inf.parameter) else {
                continue;
            };
            let p = self.params[j];
            let readable = p.label().split(" [").next().unwrap_or(p.label());
            let xs = &self.sub_params[j];
            let stem = format!("feasibility_vs_{}", p.name());
            let mut fig = XyFigure::new(
                title(&format!("Feasible fraction against {readable}")),
                p.label(),
                "feasible fraction [-]",
            )
            .y_range(0.0, 1.0);
            for (n, &(k, name)) in missions.iter().enumerate() {
                let x = Self::of_mission(xs, &self.sub_mission, k);
                let f = Self::of_mission(&self.sub_feasible, &self.sub_mission, k);
                let (centres, fractions) = binned_fraction(&x, &f, 10);
                let c = PALETTE[n % PALETTE.len()];
                fig = fig
                    .series(Series::line(name, centres.clone(), fractions.clone()).color(c))
                    .series(
                        Series::markers("", centres, fractions)
                            .color(c)
                            .shape(SHAPES[n % SHAPES.len()]),
                    );
            }
            fig.write(dir, &stem)?;
            stems.push(stem);
            let stem = format!("flight_time_vs_{}", p.name());
            let mut fig = XyFigure::new(
                title(&format!("Flight time against {readable}")),
                p.label(),
                "flight time [s]",
            );
            for (n, &(k, name)) in missions.iter().enumerate() {
                for (ok, what, c) in [(1.0, "feasible", FEASIBLE), (0.0, "infeasible", INFEASIBLE)]
                {
                    let (x, y): (Vec<f64>, Vec<f64>) = xs
                        .iter()
                        .zip(&self.sub_flight)
                        .zip(self.sub_mission.iter().zip(&self.sub_feasible))
                        .filter(|(_, (&mk, &f))| usize::from(mk) == k && f == ok)
                        .map(|((&a, &b), _)| (a, b))
                        .unzip();
                    if x.is_empty() {
                        continue;
                    }
                    fig = fig.series(
                        Series::markers(format!("{name}, {what}"), x, y)
                            .color(c)
                            .shape(SHAPES[n % SHAPES.len()]),
                    );
                }
            }
            fig.write(dir, &stem)?;
            stems.push(stem);
        }
        Ok(stems)
    }
}

impl Sink for FleetWriter {
    fn rows(&mut self, rows: &[SampleRow]) -> Result<(), FleetError> {
        self.push(rows).map_err(|e| FleetError::Sink(Box::new(e)))
    }
}

fn merge_err(dir: &Path, reason: impl Into<String>) -> OutputError {
    OutputError::Merge {
        dir: dir.to_path_buf(),
        reason: reason.into(),
    }
}

/// Reads a shard folder's `shard.json`.
pub fn read_shard_file(dir: &Path) -> Result<ShardFile, OutputError> {
    let path = dir.join("shard.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| merge_err(dir, format!("cannot read shard.json: {e}")))?;
    let f: ShardFile =
        serde_json::from_str(&text).map_err(|e| merge_err(dir, format!("shard.json: {e}")))?;
    if f.format != SHARD_FORMAT {
        return Err(merge_err(
            dir,
            format!(
                "shard.json: format {:?}, expected {SHARD_FORMAT:?}",
                f.format
            ),
        ));
    }
    Ok(f)
}

struct ShardReader {
    dir: PathBuf,
    lines: std::io::Lines<BufReader<File>>,
    line_no: usize,
}

impl ShardReader {
    fn next_row(&mut self, params: &[Param]) -> Result<Option<SampleRow>, OutputError> {
        let Some(line) = self.lines.next() else {
            return Ok(None);
        };
        self.line_no += 1;
        let at = |reason: String| {
            merge_err(&self.dir, format!("samples.csv:{}: {reason}", self.line_no))
        };
        let line = line.map_err(|e| at(e.to_string()))?;
        let cells: Vec<&str> = line.split(',').collect();
        let expected = 1 + params.len() + RESULT_COLUMNS.len();
        if cells.len() != expected {
            return Err(at(format!(
                "expected {expected} fields, found {}",
                cells.len()
            )));
        }
        let num = |j: usize| -> Result<f64, OutputError> {
            cells[j]
                .parse::<f64>()
                .map_err(|_| at(format!("field {}: not a number: {:?}", j + 1, cells[j])))
        };
        let index: u64 = cells[0]
            .parse()
            .map_err(|_| at(format!("sample: not an index: {:?}", cells[0])))?;
        let mut values = Vec::with_capacity(params.len());
        for (j, p) in params.iter().enumerate() {
            values.push((*p, num(1 + j)?));
        }
        let b = 1 + params.len();
        let feasible = match cells[b + 1] {
            "true" => true,
            "false" => false,
            other => {
                return Err(at(format!(
                    "feasible: expected true or false, got {other:?}"
                )))
            }
        };
        Ok(Some(SampleRow {
            index,
            params: SampleParams::from_values(index, &values),
            outcome: SampleOutcome {
                mission: Cow::Owned(cells[b].to_string()),
                feasible,
                flight_time_s: num(b + 2)?,
                charge_ah: num(b + 3)?,
                v_b_min_v: num(b + 4)?,
                soc_end: num(b + 5)?,
                laps: num(b + 6)?,
                end_reason: Cow::Owned(cells[b + 7].to_string()),
                failed: Cow::Owned(cells[b + 8].to_string()),
                steps: 0,
            },
        }))
    }
}

/// Merges shard folders into `out`: exactly what the unsharded run writes. Refuses
/// folders of different studies (hash, seed, samples, parameters), a shard count that
/// disagrees, a missing or repeated shard, and rows out of place.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(PathBuf, Summary), OutputError> {
    let Some(first_dir) = dirs.first() else {
        return Err(merge_err(Path::new("."), "no shard folders given"));
    };
    let files: Vec<ShardFile> = dirs
        .iter()
        .map(|d| read_shard_file(d))
        .collect::<Result<_, _>>()?;
    let first = &files[0];
    let n = first.shard.n;
    let mut by_k: Vec<Option<usize>> = vec![None; n as usize];
    for (i, (f, d)) in files.iter().zip(dirs).enumerate() {
        if f.study != first.study {
            return Err(merge_err(
                d,
                format!(
                    "a different study from {} (study hash {} vs {}, or other settings)",
                    first_dir.display(),
                    f.study.study_hash,
                    first.study.study_hash
                ),
            ));
        }
        if f.shard.n != n {
            return Err(merge_err(
                d,
                format!(
                    "shard {} but {} is of {n} shards",
                    f.shard,
                    first_dir.display()
                ),
            ));
        }
        let slot = &mut by_k[(f.shard.k - 1) as usize];
        if let Some(j) = slot {
            return Err(merge_err(
                d,
                format!(
                    "shard {} given twice (also {})",
                    f.shard,
                    dirs[*j].display()
                ),
            ));
        }
        *slot = Some(i);
        let want = f.shard.count(f.study.samples);
        if f.rows != want {
            return Err(merge_err(
                d,
                format!("holds {} rows, shard {} has {want}", f.rows, f.shard),
            ));
        }
    }
    if let Some(k) = by_k.iter().position(Option::is_none) {
        return Err(merge_err(
            first_dir,
            format!("shard {}/{n} is missing", k + 1),
        ));
    }
    let header = first.study.clone();
    let params = header
        .params()
        .map_err(|e| merge_err(first_dir, e.to_string()))?;
    let columns = header.columns().join(",");
    let mut readers = Vec::with_capacity(n as usize);
    for slot in &by_k {
        let d = &dirs[slot.unwrap_or(0)];
        let path = d.join("samples.csv");
        let file = File::open(&path).map_err(|e| merge_err(d, format!("samples.csv: {e}")))?;
        let mut lines = BufReader::new(file).lines();
        let head = lines
            .next()
            .transpose()
            .map_err(|e| merge_err(d, format!("samples.csv: {e}")))?
            .unwrap_or_default();
        if head != columns {
            return Err(merge_err(
                d,
                format!("samples.csv:1: header {head:?}, expected {columns:?}"),
            ));
        }
        readers.push(ShardReader {
            dir: d.clone(),
            lines,
            line_no: 1,
        });
    }
    let mut writer = FleetWriter::create(out, header.clone(), Shard::WHOLE)?;
    let mut chunk = Vec::with_capacity(sortie_fleet::CHUNK);
    for i in 0..header.samples {
        let r = &mut readers[(i % n) as usize];
        let row = r
            .next_row(&params)?
            .ok_or_else(|| merge_err(&r.dir, format!("samples.csv ends before sample {i}")))?;
        if row.index != i {
            return Err(merge_err(
                &r.dir,
                format!(
                    "samples.csv:{}: sample {} where {i} was expected",
                    r.line_no, row.index
                ),
            ));
        }
        chunk.push(row);
        if chunk.len() == sortie_fleet::CHUNK {
            writer.push(&chunk)?;
            chunk.clear();
        }
    }
    writer.push(&chunk)?;
    for r in &mut readers {
        if r.next_row(&params)?.is_some() {
            return Err(merge_err(&r.dir, "samples.csv has rows beyond its shard"));
        }
    }
    writer.finish()
}
