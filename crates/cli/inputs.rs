//! The `simulate` inputs CSV: `t_s, rpm_1..rpm_N, torque_nm_1..torque_nm_N` and
//! optionally `i_payload_a`, `i_fcs_a`, on a uniform time grid.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use csv::StringRecord;
use sortie_energy::{LoadsConfig, RotorInputs};

/// Relative tolerance on the time step: rows whose step differs from the first by more
/// than this are refused (the model runs on a fixed Δt).
const DT_TOLERANCE: f64 = 1e-6;

/// Reads an inputs file for a vehicle with `rotors` rotors. An auxiliary-current column
/// present in the file replaces the vehicle's constant of the same name; an absent one
/// keeps it.
pub fn read(path: &Path, rotors: usize, loads: &LoadsConfig) -> Result<RotorInputs> {
    let file = path.display();
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .flexible(true)
        .from_path(path)
        .with_context(|| format!("{file}: cannot open"))?;
    let header = rdr
        .headers()
        .with_context(|| format!("{file}:1: cannot read the header"))?
        .clone();
    let columns = Columns::locate(&header, path, rotors)?;
    let mut grid = TimeGrid::default();
    let (mut omega, mut torque, mut aux) = (Vec::new(), Vec::new(), Vec::new());
    let mut rec = StringRecord::new();
    while rdr
        .read_record(&mut rec)
        .map_err(|e| anyhow!("{file}: {e}"))?
    {
        let row = Row::new(&rec, &header, path)?;
        grid.push(row.number(columns.t)?, &row)?;
        for &j in &columns.rpm {
            omega.push(row.non_negative(j, "rotor speed")? * std::f64::consts::PI / 30.0);
        }
        for &j in &columns.torque {
            torque.push(row.non_negative(j, "torque")?);
        }
        if columns.has_aux() {
            aux.push(aux_current_a(&row, &columns, loads)?);
        }
    }
    if omega.is_empty() {
        bail!("{file}: no data rows after the header");
    }
    if grid.dt.is_nan() {
        bail!("{file}: at least two rows are needed to know the time step");
    }
    let aux = columns.has_aux().then_some(aux);
    RotorInputs::new(grid.dt, rotors, omega, torque, aux).map_err(|e| anyhow!("{file}: {e}"))
}

/// Where each known column is in the header.
struct Columns {
    t: usize,
    rpm: Vec<usize>,
    torque: Vec<usize>,
    payload: Option<usize>,
    fcs: Option<usize>,
}

impl Columns {
    /// Finds the columns of a vehicle with `rotors` rotors in `header`; a missing
    /// required column or a column of no known name is refused (`path`:1).
    fn locate(header: &StringRecord, path: &Path, rotors: usize) -> Result<Columns> {
        let file = path.display();
        let find = |name: &str| header.iter().position(|h| h == name);
        let need = |name: String| {
            find(&name).ok_or_else(|| {
                anyhow!(
                    "{file}:1: missing column `{name}` (expected t_s, rpm_1..rpm_{rotors}, \
                     torque_nm_1..torque_nm_{rotors}, optional i_payload_a, i_fcs_a)"
                )
            })
        };
        let columns = Columns {
            t: need("t_s".into())?,
            rpm: (1..=rotors)
                .map(|i| need(format!("rpm_{i}")))
                .collect::<Result<_>>()?,
            torque: (1..=rotors)
                .map(|i| need(format!("torque_nm_{i}")))
                .collect::<Result<_>>()?,
            payload: find("i_payload_a"),
            fcs: find("i_fcs_a"),
        };
        let known = 1
            + 2 * rotors
            + usize::from(columns.payload.is_some())
            + usize::from(columns.fcs.is_some());
        if header.len() != known {
            let extra: Vec<&str> = header
                .iter()
                .enumerate()
                .filter(|(j, _)| !columns.contains(*j))
                .map(|(_, h)| h)
                .collect();
            bail!(
                "{file}:1: unknown column(s) {extra:?}: the vehicle has {rotors} rotors, so the \
                 columns are t_s, rpm_1..rpm_{rotors}, torque_nm_1..torque_nm_{rotors}, i_payload_a, i_fcs_a"
            );
        }
        Ok(columns)
    }

    /// Column `j` is one of the known ones.
    fn contains(&self, j: usize) -> bool {
        j == self.t
            || self.rpm.contains(&j)
            || self.torque.contains(&j)
            || Some(j) == self.payload
            || Some(j) == self.fcs
    }

    /// The file gives at least one auxiliary current.
    fn has_aux(&self) -> bool {
        self.payload.is_some() || self.fcs.is_some()
    }
}

/// One data row with what its messages name: the file, the line and the column names.
struct Row<'a> {
    rec: &'a StringRecord,
    header: &'a StringRecord,
    path: &'a Path,
    line: u64,
}

impl<'a> Row<'a> {
    /// The row `rec`, refused unless it has as many fields as `header`.
    fn new(rec: &'a StringRecord, header: &'a StringRecord, path: &'a Path) -> Result<Row<'a>> {
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != header.len() {
            bail!(
                "{}:{line}: expected {} fields, found {}",
                path.display(),
                header.len(),
                rec.len()
            );
        }
        Ok(Row {
            rec,
            header,
            path,
            line,
        })
    }

    /// The finite number in column `j`.
    fn number(&self, j: usize) -> Result<f64> {
        let (file, line) = (self.path.display(), self.line);
        let s = &self.rec[j];
        let v: f64 = s.parse().map_err(|_| {
            anyhow!(
                "{file}:{line}: column `{}`: expected a number, got {s:?}",
                &self.header[j]
            )
        })?;
        if !v.is_finite() {
            bail!(
                "{file}:{line}: column `{}`: value must be finite, got {s}",
                &self.header[j]
            );
        }
        Ok(v)
    }

    /// The number ≥ 0 in column `j`, a `what` (in the message).
    fn non_negative(&self, j: usize, what: &str) -> Result<f64> {
        let v = self.number(j)?;
        if v < 0.0 {
            bail!(
                "{}:{}: column `{}`: {what} must be ≥ 0, got {v}",
                self.path.display(),
                self.line,
                &self.header[j]
            );
        }
        Ok(v)
    }
}

/// The auxiliary current of `row` \[A\]: the file's `i_payload_a` and `i_fcs_a` where
/// present, the vehicle's constants in `loads` where not.
fn aux_current_a(row: &Row, columns: &Columns, loads: &LoadsConfig) -> Result<f64> {
    let mut a = 0.0;
    if columns.payload.is_none() {
        a += loads.i_payload_a;
    }
    if columns.fcs.is_none() {
        a += loads.i_fcs_a;
    }
    for j in [columns.payload, columns.fcs].into_iter().flatten() {
        a += row.non_negative(j, "current")?;
    }
    Ok(a)
}

/// The time column's uniform step: learnt from the first two rows, checked on every
/// later one.
struct TimeGrid {
    t_prev: f64,
    /// The step \[s\]; NaN until two rows have been seen.
    dt: f64,
}

impl Default for TimeGrid {
    fn default() -> Self {
        TimeGrid {
            t_prev: f64::NAN,
            dt: f64::NAN,
        }
    }
}

impl TimeGrid {
    /// Takes the time `t` of `row`: refused if it does not increase or breaks the step.
    fn push(&mut self, t: f64, row: &Row) -> Result<()> {
        let (file, line) = (row.path.display(), row.line);
        if !self.t_prev.is_nan() {
            let (t_prev, step) = (self.t_prev, t - self.t_prev);
            if self.dt.is_nan() {
                if step <= 0.0 {
                    bail!("{file}:{line}: time must increase, got t_s = {t} after {t_prev}");
                }
                self.dt = step;
            } else if (step - self.dt).abs() > DT_TOLERANCE * self.dt {
                bail!(
                    "{file}:{line}: time steps must be uniform: this step is {step} s, the first was {} s",
                    self.dt
                );
            }
        }
        self.t_prev = t;
        Ok(())
    }
}
