//! APC propeller performance tables (`PER3_*.dat`), converted to SI.
//!
//! Two layouts are read, told apart by the column header of the first block:
//!
//! - [`ApcFormat::V2020`] (e.g. `PER3_5x37E-3.dat`): 14 columns
//!   `V(mph) J Pe Ct Cp PWR(Hp) Torque(In-Lbf) Thrust(Lbf) PWR(W) Torque(N-m) Thrust(N)
//!   THR/PWR(g/W) Mach Reyn` (a 15th `FOM` column is accepted if present);
//! - [`ApcFormat::Legacy2015`] (e.g. `PER3_13x45MR.dat`): the first 8 of those columns.
//!
//! Each block starts `PROP RPM = N`, then a header line, a units line, then numeric rows,
//! the first of which is the static point (V = 0).
//!
//! # Precision of the derived torque, power and thrust
//!
//! APC prints every quantity with a fixed number of decimals, so the *relative* precision
//! of each printed column varies enormously over the table: `Torque(N-m)` with 3 decimals
//! is `0.020` at 11 000 rpm for the 5x3.7E (2 significant figures), `PWR(W)` is `0.026`
//! at 1000 rpm (2 figures) but `34.6xx` at 11 000 rpm (5 figures), and `Cp` is always
//! printed with 4 decimals (about 3-4 figures). The reader therefore computes, **for every
//! row**, the half-width of the printing rounding of each candidate source and keeps the
//! one with the smallest half-width:
//!
//! - power / torque (always consistent: `power_w = torque_nm · Ω`, Ω = 2π·rpm/60) from
//!   `PWR(W)`, `PWR(Hp)`, `Torque(N-m)·Ω`, `Torque(In-Lbf)·Ω`, or `Cp · cp_scale · n³`;
//! - thrust from `Thrust(N)`, `Thrust(Lbf)`, or `Ct · ct_scale · n²` (n in rev/s).
//!
//! The chosen source and its rounding half-width are kept in each [`PropRow`]
//! ([`PropRow::torque_source`], [`PropRow::torque_hw_nm`], ...).
//!
//! `ct_scale` and `cp_scale` stand for ρ·D⁴ and ρ·D⁵. They are **fitted per file** (median
//! of printed thrust / (Ct·n²) and printed power / (Cp·n³) over rows where both are
//! printed to better than 0.3 % together), falling back to the nominal
//! [`APC_RHO_KG_M3`]·D⁴ and ·D⁵ when fewer than [`MIN_FIT_ROWS`] rows qualify. The fit is
//! needed: on the real files ρ = 1.225 kg/m³ does **not** reproduce the printed power and
//! thrust within their rounding (errors up to ~5 rounding half-widths), whereas
//! ρ = 0.002378 slug/ft³ = 1.225 56 kg/m³ does (ratio fitted on every file: 1.2255–1.2257);
//! and the 13x4.5MR and 13x5.5MR files were computed with D = 12.95 in, not the nominal
//! 13 in (power/Cp and thrust/Ct both imply D = 0.996 × 13 in).
//!
//! Rows containing `NaN` (one in `PER3_9x45MR.dat`, at 26 000 rpm, where APC printed
//! `0.68-NaN -NaN ...`) are not data: they are skipped and listed in
//! [`PropTable::skipped_rows`]. Anything else that is not a well-formed row is an error.

use std::path::{Path, PathBuf};

use super::error::{read_text, DataError};

mod columns;
mod read;

use columns::*;
use read::*;

/// Miles per hour to metres per second.
pub const MPH_TO_MPS: f64 = 0.44704;
/// Pound-force to newton.
pub const LBF_TO_N: f64 = 4.448_221_615_260_5;
/// Inch pound-force to newton metre.
pub const INLBF_TO_NM: f64 = 0.112_984_829_027_616_7;
/// Mechanical horsepower to watt.
pub const HP_TO_W: f64 = 745.699_871_582_27;
/// Inch to metre.
pub const IN_TO_M: f64 = 0.0254;
/// The air density APC's tables are consistent with: 0.002378 slug/ft³ in kg/m³.
pub const APC_RHO_KG_M3: f64 = 0.002378 * 515.378_818_393_2;
/// Minimum number of qualifying rows for fitting `ct_scale` / `cp_scale` from the file.
pub const MIN_FIT_ROWS: usize = 5;

/// Which of APC's two file layouts a table was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ApcFormat {
    /// The v2020 layout: imperial and SI columns, THR/PWR, Mach, Reynolds (14 or 15 columns).
    V2020,
    /// The older (2015) layout: 8 columns, imperial only.
    Legacy2015,
}

/// The printed value a derived quantity was computed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// `PWR(W)` column.
    PowerW,
    /// `PWR(Hp)` column.
    PowerHp,
    /// `Torque(N-m)` column.
    TorqueNm,
    /// `Torque(In-Lbf)` column.
    TorqueInLbf,
    /// `Cp` times the table's `cp_scale`·n³.
    Cp,
    /// `Thrust(N)` column.
    ThrustN,
    /// `Thrust(Lbf)` column.
    ThrustLbf,
    /// `Ct` times the table's `ct_scale`·n².
    Ct,
}

/// The printed columns of one row, each converted to SI, as printed (no re-derivation).
#[derive(Debug, Clone, PartialEq)]
pub struct PrintedColumns {
    /// `PWR(Hp)` × [`HP_TO_W`], W.
    pub power_from_hp_w: f64,
    /// `Torque(In-Lbf)` × [`INLBF_TO_NM`], N·m.
    pub torque_from_inlbf_nm: f64,
    /// `Thrust(Lbf)` × [`LBF_TO_N`], N.
    pub thrust_from_lbf_n: f64,
    /// `PWR(W)`, W (v2020 only).
    pub power_w: Option<f64>,
    /// `Torque(N-m)`, N·m (v2020 only).
    pub torque_nm: Option<f64>,
    /// `Thrust(N)`, N (v2020 only).
    pub thrust_n: Option<f64>,
    /// `THR/PWR(g/W)`, grams-force per watt (v2020 only).
    pub thrust_per_power_g_per_w: Option<f64>,
    /// Tip Mach number (v2020 only).
    pub mach: Option<f64>,
    /// Reynolds number at 75 % span (v2020 only).
    pub reynolds: Option<f64>,
    /// Figure of merit, if the file has a `FOM` column.
    pub fom: Option<f64>,
}

/// One row of an RPM block, in SI.
#[derive(Debug, Clone, PartialEq)]
pub struct PropRow {
    /// 1-based line number in the file.
    pub line: usize,
    /// Airspeed (`V(mph)` × [`MPH_TO_MPS`]), m/s.
    pub airspeed_mps: f64,
    /// Advance ratio J = V/(nD), as printed.
    pub j: f64,
    /// Propeller efficiency Pe = Ct·J/Cp, as printed.
    pub pe: f64,
    /// Thrust coefficient Ct = T/(ρ n² D⁴), as printed.
    pub ct: f64,
    /// Power coefficient Cp = P/(ρ n³ D⁵), as printed.
    pub cp: f64,
    /// Shaft power from the most precise printed source, W (`= torque_nm · Ω`).
    pub power_w: f64,
    /// Shaft torque from the most precise printed source, N·m.
    pub torque_nm: f64,
    /// Thrust from the most precise printed source, N.
    pub thrust_n: f64,
    /// Where `power_w` and `torque_nm` come from.
    pub torque_source: Source,
    /// Rounding half-width of the chosen torque source, N·m.
    pub torque_hw_nm: f64,
    /// Where `thrust_n` comes from.
    pub thrust_source: Source,
    /// Rounding half-width of the chosen thrust source, N.
    pub thrust_hw_n: f64,
    /// Every printed column converted to SI.
    pub printed: PrintedColumns,
}

/// All rows at one rotor speed.
#[derive(Debug, Clone, PartialEq)]
pub struct RpmBlock {
    /// Rotor speed, rev/min.
    pub rpm: f64,
    /// 1-based line of the `PROP RPM =` line.
    pub line: usize,
    /// Rows by strictly increasing airspeed; the first is the static point (V = 0).
    pub rows: Vec<PropRow>,
}

impl RpmBlock {
    /// Rotor speed, rad/s.
    pub fn omega_rad_s(&self) -> f64 {
        rpm_to_rad_s(self.rpm)
    }

    /// Thrust, torque and power at `airspeed_mps`, linear in airspeed between the rows.
    /// `None` outside this block's airspeed range.
    pub fn at_airspeed(&self, airspeed_mps: f64) -> Option<PropPoint> {
        let first = self.rows.first()?;
        let last = self.rows.last()?;
        if !(airspeed_mps >= first.airspeed_mps && airspeed_mps <= last.airspeed_mps) {
            return None;
        }
        let i = self.rows.partition_point(|r| r.airspeed_mps < airspeed_mps);
        let hi = &self.rows[i];
        if hi.airspeed_mps == airspeed_mps {
            return Some(PropPoint::from_row(hi));
        }
        let lo = &self.rows[i - 1];
        let w = (airspeed_mps - lo.airspeed_mps) / (hi.airspeed_mps - lo.airspeed_mps);
        Some(PropPoint::from_row(lo).lerp(&PropPoint::from_row(hi), w))
    }
}

/// A skipped, non-data row (e.g. containing `-NaN`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedRow {
    /// 1-based line number.
    pub line: usize,
    /// The line's text, trimmed.
    pub text: String,
}

/// An interpolated operating point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropPoint {
    /// Thrust, N.
    pub thrust_n: f64,
    /// Shaft torque, N·m.
    pub torque_nm: f64,
    /// Shaft power, W.
    pub power_w: f64,
}

impl PropPoint {
    fn from_row(r: &PropRow) -> Self {
        Self {
            thrust_n: r.thrust_n,
            torque_nm: r.torque_nm,
            power_w: r.power_w,
        }
    }

    fn lerp(&self, other: &Self, w: f64) -> Self {
        Self {
            thrust_n: lerp(self.thrust_n, other.thrust_n, w),
            torque_nm: lerp(self.torque_nm, other.torque_nm, w),
            power_w: lerp(self.power_w, other.power_w, w),
        }
    }
}

/// One static (V = 0) point of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticPoint {
    /// Rotor speed, rev/min.
    pub rpm: f64,
    /// Thrust, N.
    pub thrust_n: f64,
    /// Shaft torque, N·m.
    pub torque_nm: f64,
    /// Shaft power, W.
    pub power_w: f64,
    /// Thrust coefficient, as printed.
    pub ct: f64,
    /// Power coefficient, as printed.
    pub cp: f64,
}

/// The static (hover, V = 0) points of every block, by strictly increasing rpm and thrust.
///
/// Lookups are linear interpolation between the points (torque at thrust is *linear in
/// thrust*). Outside the tabulated range the plain methods extend the nearest end point
/// with **constant Ct and Cp** (thrust and torque ∝ rpm², so torque ∝ thrust and
/// rpm ∝ √thrust), which is exact while the coefficients are constant and goes to zero
/// at zero speed; inputs ≤ 0 give 0. The `checked_*` methods return `None` instead
/// outside the tabulated range.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticCurve {
    points: Vec<StaticPoint>,
}

impl StaticCurve {
    /// The points, by increasing rpm (never empty).
    pub fn points(&self) -> &[StaticPoint] {
        &self.points
    }

    /// The static points as the rotor model's calibration input (rpm, thrust, power).
    pub fn rotor_points(&self) -> Vec<sortie_dynamics::rotor::StaticPoint> {
        self.points
            .iter()
            .map(|p| sortie_dynamics::rotor::StaticPoint {
                rpm: p.rpm,
                thrust_n: p.thrust_n,
                power_w: p.power_w,
            })
            .collect()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a table has at least one block.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Tabulated static thrust range `(min, max)`, N.
    pub fn thrust_range_n(&self) -> (f64, f64) {
        (self.first().thrust_n, self.last().thrust_n)
    }

    /// Tabulated rpm range `(min, max)`.
    pub fn rpm_range(&self) -> (f64, f64) {
        (self.first().rpm, self.last().rpm)
    }

    fn first(&self) -> &StaticPoint {
        &self.points[0]
    }

    fn last(&self) -> &StaticPoint {
        &self.points[self.points.len() - 1]
    }

    fn lookup(
        &self,
        x: f64,
        key: fn(&StaticPoint) -> f64,
        val: fn(&StaticPoint) -> f64,
    ) -> Option<f64> {
        let (lo, hi) = (key(self.first()), key(self.last()));
        if !(x >= lo && x <= hi) {
            return None;
        }
        let i = self.points.partition_point(|p| key(p) < x);
        let b = &self.points[i];
        if key(b) == x {
            return Some(val(b));
        }
        let a = &self.points[i - 1];
        Some(lerp(val(a), val(b), (x - key(a)) / (key(b) - key(a))))
    }

    /// The end point used for constant-coefficient extension of an input beyond the table.
    fn end_for(&self, x: f64, key: fn(&StaticPoint) -> f64) -> &StaticPoint {
        if x < key(self.first()) {
            self.first()
        } else {
            self.last()
        }
    }

    /// Static torque at thrust `thrust_n`, N·m, linear in thrust (see the type's docs for
    /// the behaviour outside the table).
    pub fn torque_at_thrust(&self, thrust_n: f64) -> f64 {
        if thrust_n <= 0.0 {
            return 0.0;
        }
        self.checked_torque_at_thrust(thrust_n).unwrap_or_else(|| {
            let e = self.end_for(thrust_n, |p| p.thrust_n);
            e.torque_nm * thrust_n / e.thrust_n
        })
    }

    /// Static torque at thrust, N·m; `None` outside the tabulated thrust range.
    pub fn checked_torque_at_thrust(&self, thrust_n: f64) -> Option<f64> {
        self.lookup(thrust_n, |p| p.thrust_n, |p| p.torque_nm)
    }

    /// Rotor speed (rev/min) giving static thrust `thrust_n`, linear in thrust.
    pub fn rpm_at_thrust(&self, thrust_n: f64) -> f64 {
        if thrust_n <= 0.0 {
            return 0.0;
        }
        self.checked_rpm_at_thrust(thrust_n).unwrap_or_else(|| {
            let e = self.end_for(thrust_n, |p| p.thrust_n);
            e.rpm * (thrust_n / e.thrust_n).sqrt()
        })
    }

    /// Rotor speed at static thrust; `None` outside the tabulated thrust range.
    pub fn checked_rpm_at_thrust(&self, thrust_n: f64) -> Option<f64> {
        self.lookup(thrust_n, |p| p.thrust_n, |p| p.rpm)
    }

    /// Static thrust (N) at `rpm`, linear in rpm.
    pub fn thrust_at_rpm(&self, rpm: f64) -> f64 {
        if rpm <= 0.0 {
            return 0.0;
        }
        self.checked_thrust_at_rpm(rpm).unwrap_or_else(|| {
            let e = self.end_for(rpm, |p| p.rpm);
            e.thrust_n * (rpm / e.rpm).powi(2)
        })
    }

    /// Static thrust at `rpm`; `None` outside the tabulated rpm range.
    pub fn checked_thrust_at_rpm(&self, rpm: f64) -> Option<f64> {
        self.lookup(rpm, |p| p.rpm, |p| p.thrust_n)
    }

    /// Static torque (N·m) at `rpm`, linear in rpm.
    pub fn torque_at_rpm(&self, rpm: f64) -> f64 {
        if rpm <= 0.0 {
            return 0.0;
        }
        self.checked_torque_at_rpm(rpm).unwrap_or_else(|| {
            let e = self.end_for(rpm, |p| p.rpm);
            e.torque_nm * (rpm / e.rpm).powi(2)
        })
    }

    /// Static torque at `rpm`; `None` outside the tabulated rpm range.
    pub fn checked_torque_at_rpm(&self, rpm: f64) -> Option<f64> {
        self.lookup(rpm, |p| p.rpm, |p| p.torque_nm)
    }
}

/// A whole APC performance file.
#[derive(Debug, Clone, PartialEq)]
pub struct PropTable {
    /// The file path (or the source name given to [`PropTable::parse`]).
    pub source: PathBuf,
    /// The propeller name from the title line, e.g. `5x3.7E-3`.
    pub name: String,
    /// Diameter from the title, inches.
    pub diameter_in: f64,
    /// Pitch from the title, inches.
    pub pitch_in: f64,
    /// File layout.
    pub format: ApcFormat,
    /// RPM blocks by strictly increasing rpm.
    pub blocks: Vec<RpmBlock>,
    /// Non-data rows that were skipped (e.g. `-NaN`).
    pub skipped_rows: Vec<SkippedRow>,
    /// ρ·D⁴ (kg·m): thrust = Ct · ct_scale · n², n in rev/s.
    pub ct_scale: f64,
    /// ρ·D⁵ (kg·m²): power = Cp · cp_scale · n³, n in rev/s.
    pub cp_scale: f64,
    /// Whether `ct_scale` and `cp_scale` were fitted from the file (otherwise nominal
    /// [`APC_RHO_KG_M3`] and the title diameter).
    pub scales_fitted: bool,
}

fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * std::f64::consts::PI / 30.0
}

fn lerp(a: f64, b: f64, w: f64) -> f64 {
    a + (b - a) * w
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

impl PropTable {
    /// Reads and parses an APC `PER3_*.dat` file.
    pub fn read(path: impl AsRef<Path>) -> Result<PropTable, DataError> {
        let path = path.as_ref();
        let text = read_text(path)?;
        Self::parse(&text, path)
    }

    /// Parses the text of an APC performance file; `source_name` is used in errors.
    pub fn parse(text: &str, source_name: impl AsRef<Path>) -> Result<PropTable, DataError> {
        let file = source_name.as_ref();
        let err = |line: usize, msg: String| DataError::at(file, line, msg);

        let mut title: Option<(usize, String)> = None;
        let mut blocks: Vec<RawBlock> = Vec::new();
        let mut skipped = Vec::new();
        let mut ncols: Option<usize> = None;
        #[derive(PartialEq)]
        enum St {
            Preamble,
            Header,
            Units,
            Rows,
        }
        let mut st = St::Preamble;
        let mut last_line = 0;

        let finish = |b: Option<&RawBlock>| -> Result<(), DataError> {
            match b {
                Some(b) if b.rows.is_empty() => Err(err(
                    b.line,
                    format!("block `PROP RPM = {}` has no data rows", b.rpm),
                )),
                _ => Ok(()),
            }
        };

        for (idx, raw) in text.lines().enumerate() {
            let ln = idx + 1;
            last_line = ln;
            let s = raw.trim();
            if s.is_empty() {
                continue;
            }
            if title.is_none() {
                title = Some((ln, s.split_whitespace().next().unwrap_or("").to_string()));
                continue;
            }
            if let Some(rest) = s.strip_prefix("PROP RPM") {
                if st == St::Header || st == St::Units {
                    let b = blocks.last().map_or(0, |b| b.line);
                    return Err(err(
                        ln,
                        format!("block starting on line {b} has no column header and units lines"),
                    ));
                }
                finish(blocks.last())?;
                let val = rest.trim_start().strip_prefix('=').map(str::trim);
                let rpm = match val.and_then(|v| v.parse::<f64>().ok()) {
                    Some(r) if r.is_finite() && r > 0.0 => r,
                    _ => {
                        return Err(err(
                            ln,
                            format!("expected `PROP RPM = <positive number>`, found `{s}`"),
                        ))
                    }
                };
                if let Some(prev) = blocks.last() {
                    if rpm <= prev.rpm {
                        return Err(err(
                            ln,
                            format!(
                                "RPM not increasing: {rpm} follows {} (line {})",
                                prev.rpm, prev.line
                            ),
                        ));
                    }
                }
                blocks.push(RawBlock {
                    rpm,
                    line: ln,
                    rows: Vec::new(),
                });
                st = St::Header;
                continue;
            }
            match st {
                St::Preamble => {}
                St::Header => {
                    ncols = Some(header_columns(s, ln, ncols, file)?);
                    st = St::Units;
                }
                St::Units => {
                    if !s.starts_with("(mph)") {
                        return Err(err(
                            ln,
                            format!("expected the units line `(mph) (Adv_Ratio) ...`, found `{s}`"),
                        ));
                    }
                    st = St::Rows;
                }
                St::Rows => {
                    if s.to_ascii_lowercase().contains("nan") {
                        skipped.push(SkippedRow {
                            line: ln,
                            text: s.to_string(),
                        });
                        continue;
                    }
                    let row = data_row(s, ln, ncols.unwrap_or(8), file)?;
                    push_row(blocks.last_mut(), row, file)?;
                }
            }
        }
        if st == St::Header || st == St::Units {
            return Err(err(
                last_line.max(1),
                "file ends inside a block: expected the column header and units lines".into(),
            ));
        }
        finish(blocks.last())?;
        let Some((title_line, title)) = title else {
            return Err(DataError::whole(file, "empty file"));
        };
        if blocks.is_empty() {
            return Err(DataError::whole(
                file,
                "no `PROP RPM =` blocks found: not an APC performance file",
            ));
        }
        assemble(file, title_line, title, &blocks, skipped, ncols)
    }

    /// Diameter, m.
    pub fn diameter_m(&self) -> f64 {
        self.diameter_in * IN_TO_M
    }

    /// The diameter implied by the fitted coefficient scales, `cp_scale / ct_scale`, m.
    pub fn effective_diameter_m(&self) -> f64 {
        self.cp_scale / self.ct_scale
    }

    /// The V = 0 point of every block, by increasing rpm.
    pub fn static_curve(&self) -> StaticCurve {
        let points = self
            .blocks
            .iter()
            .map(|b| {
                let r = &b.rows[0];
                StaticPoint {
                    rpm: b.rpm,
                    thrust_n: r.thrust_n,
                    torque_nm: r.torque_nm,
                    power_w: r.power_w,
                    ct: r.ct,
                    cp: r.cp,
                }
            })
            .collect();
        StaticCurve { points }
    }

    /// Thrust, torque and power at (`rpm`, `airspeed_mps`), bilinear: linear in airspeed
    /// inside the two neighbouring RPM blocks (each on its own airspeed grid), then linear
    /// in rpm. Exact at table points. `None` outside the rpm range, or if the airspeed is
    /// outside the airspeed range of either neighbouring block.
    pub fn interpolate(&self, rpm: f64, airspeed_mps: f64) -> Option<PropPoint> {
        let (first, last) = (self.blocks.first()?, self.blocks.last()?);
        if !(rpm >= first.rpm && rpm <= last.rpm) {
            return None;
        }
        let i = self.blocks.partition_point(|b| b.rpm < rpm);
        let hi = &self.blocks[i];
        if hi.rpm == rpm {
            return hi.at_airspeed(airspeed_mps);
        }
        let lo = &self.blocks[i - 1];
        let a = lo.at_airspeed(airspeed_mps)?;
        let b = hi.at_airspeed(airspeed_mps)?;
        Some(a.lerp(&b, (rpm - lo.rpm) / (hi.rpm - lo.rpm)))
    }

    /// Total number of data rows over all blocks.
    pub fn row_count(&self) -> usize {
        self.blocks.iter().map(|b| b.rows.len()).sum()
    }
}
