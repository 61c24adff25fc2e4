//! `sortie validate` on a NeuroBEM log, the battery side: the log's measured voltage
//! (`vbat`) against the vehicle file's pack driven by the rotor model's current
//! (`sortie_validate::pack_voltage`; docs/validation.md#neurobem-pack-voltage).

use std::path::Path;

use anyhow::{anyhow, Result};
use serde::Serialize;
use sortie_logs::neurobem::NeuroBemLog;
use sortie_planner::vehicle::FlightVehicle;
use sortie_report::{OutputDir, RefLine, Series, TimeSeriesFigure, PALETTE};
use sortie_validate::pack_voltage::{
    fit_pack_loads, predict_voltage, CurrentSource, FreeParameters, InitialState, InitialStateRule,
    PackFit, PackFitOptions, PackLoad, VoltageMetrics, VoltagePrediction,
};
use sortie_validate::rotor_speeds::{Split, ValidationMetrics, ValidationModel};

/// Per-cell voltage of the log's first window outside this range \[V\] means the log is
/// not of this vehicle's pack (wrong cell count): a loaded Li-ion or LiPo cell in flight.
const CELL_VOLTAGE_RANGE_V: (f64, f64) = (3.0, 4.35);

/// The voltage keys added to the rotor-speed metrics of `metrics`, `vehicle_first_half`
/// and `vehicle_second_half` (current from the measured rotor speeds).
#[derive(Debug, Clone, Copy, Serialize)]
pub(super) struct VoltageKeys {
    /// RMSE of the predicted terminal voltage / mean measured voltage.
    voltage_rmse_rel: f64,
    /// RMSE of the predicted terminal voltage \[V\].
    voltage_rmse_v: f64,
    /// Mean (predicted − measured) voltage \[V\].
    voltage_bias_v: f64,
    /// Mean measured voltage \[V\].
    mean_measured_voltage_v: f64,
    /// Mean predicted battery current \[A\].
    mean_predicted_current_a: f64,
}

impl From<&VoltageMetrics> for VoltageKeys {
    fn from(m: &VoltageMetrics) -> Self {
        Self {
            voltage_rmse_rel: m.voltage_rmse_rel,
            voltage_rmse_v: m.voltage_rmse_v,
            voltage_bias_v: m.voltage_bias_v,
            mean_measured_voltage_v: m.mean_measured_voltage_v,
            mean_predicted_current_a: m.mean_current_a,
        }
    }
}

/// The rotor-speed metrics with the voltage keys beside them (one flat object).
#[derive(Debug, Clone, Copy, Serialize)]
pub(super) struct WithVoltage {
    #[serde(flatten)]
    pub(super) rotor: ValidationMetrics,
    #[serde(flatten)]
    pub(super) voltage: VoltageKeys,
}

impl WithVoltage {
    pub(super) fn new(rotor: ValidationMetrics, voltage: &VoltageMetrics) -> Self {
        Self {
            rotor,
            voltage: voltage.into(),
        }
    }
}

/// One prediction's metrics over the whole log and its halves.
#[derive(Debug, Clone, Serialize)]
pub(super) struct VoltageHalves {
    /// The state the run started from.
    initial: InitialState,
    /// Rows whose ESC duty exceeded `duty_max`.
    saturated_rows: usize,
    /// First row where the model's pack is empty (None: it never is).
    depleted_at_row: Option<usize>,
    metrics: VoltageMetrics,
    first_half: VoltageMetrics,
    second_half: VoltageMetrics,
}

/// A fit's result, or why it failed (the validation still reports the rest).
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub(super) enum FitOutcome {
    Fitted(Box<PackFit>),
    Failed { error: String },
}

/// `pack_voltage` in summary.json.
#[derive(Debug, Clone, Serialize)]
pub(super) struct PackVoltageSummary {
    /// What drives the current of `metrics` (and of the keys in the rotor metrics).
    current_source: CurrentSource,
    /// How the initial state was found.
    initial_rule: InitialStateRule,
    /// The vehicle file's pack, current from the measured rotor speeds.
    measured_speeds: VoltageHalves,
    /// The same with the rotor-speed chain's predicted speeds (no learned residual).
    chain_speeds: VoltageHalves,
    /// R0, R_S and C_S fitted on the first half of this log (measured speeds; the
    /// capacity keeps the vehicle file's) and evaluated on the held-out second half.
    fitted_on_first_half: FitOutcome,
    /// The half-width \[rows\] of the centred moving average every prediction here is
    /// compared at (`sortie_validate::pack_voltage::MeasurementSmoothing`: the logged
    /// vbat's smoothing, identified by that fit; 0 when it failed).
    measurement_smoothing_rows: usize,
}

/// The log through the vehicle file's pack.
pub(super) struct VoltageRuns {
    /// Current from the measured rotor speeds.
    pub(super) measured: VoltagePrediction,
    /// Its metrics: whole log, first half, second half.
    pub(super) measured_metrics: [VoltageMetrics; 3],
    /// Current from the chain's speeds.
    chain: VoltagePrediction,
    chain_metrics: [VoltageMetrics; 3],
    fitted: FitOutcome,
    rule: InitialStateRule,
    /// How far the logged vbat is smoothed (identified by the first-half fit; 0 when it
    /// failed): the predictions above are compared as that measurement shows them.
    smoothing: usize,
}

impl VoltageRuns {
    /// Both predictions and the fit on the first half (`cut` = first row of the second).
    pub(super) fn compute(
        log: &NeuroBemLog,
        log_path: &Path,
        fv: &FlightVehicle,
        model: &ValidationModel,
        cut: usize,
    ) -> Result<VoltageRuns> {
        let at_log = |e| anyhow!("{}: {e}", log_path.display());
        let pt = &fv.vehicle.powertrain;
        let rule = InitialStateRule::default();
        let measured_load =
            PackLoad::from_log(log, model, CurrentSource::MeasuredSpeeds).map_err(at_log)?;
        // One log's first half cannot tell the capacity from slow polarization (on the
        // fastest segment it lands on 593 mAh and misses the second half by 6 %): only
        // R0 and the short branch are fitted here; the capacity keeps the file's. The fit
        // identifies how far the logged vbat is smoothed, and every comparison below is
        // made in that band.
        let opts = PackFitOptions {
            split: Split::FirstFraction {
                train_fraction: cut as f64 / log.len() as f64,
            },
            free: FreeParameters {
                capacity_mah: false,
                ..FreeParameters::default()
            },
            ..PackFitOptions::default()
        };
        let fitted = match fit_pack_loads(std::slice::from_ref(&measured_load), pt, &opts) {
            Ok(f) => FitOutcome::Fitted(Box::new(f)),
            Err(e) => FitOutcome::Failed {
                error: e.to_string(),
            },
        };
        let smoothing = match &fitted {
            FitOutcome::Fitted(f) => f.measurement_smoothing_rows,
            FitOutcome::Failed { .. } => 0,
        };
        let run = |load: &PackLoad| -> Result<(VoltagePrediction, [VoltageMetrics; 3])> {
            let p = predict_voltage(pt, load, &rule)
                .map_err(at_log)?
                .in_band(smoothing);
            let m = [
                p.metrics(0..p.len()).map_err(at_log)?,
                p.metrics(0..cut).map_err(at_log)?,
                p.metrics(cut..p.len()).map_err(at_log)?,
            ];
            Ok((p, m))
        };
        let (measured, measured_metrics) = run(&measured_load)?;
        let chain_load =
            PackLoad::from_log(log, model, CurrentSource::ChainSpeeds).map_err(at_log)?;
        let (chain, chain_metrics) = run(&chain_load)?;
        Ok(VoltageRuns {
            measured,
            measured_metrics,
            chain,
            chain_metrics,
            fitted,
            rule,
            smoothing,
        })
    }

    /// `pack_voltage` of summary.json.
    pub(super) fn summary(&self) -> PackVoltageSummary {
        let halves = |p: &VoltagePrediction, m: &[VoltageMetrics; 3]| VoltageHalves {
            initial: p.initial,
            saturated_rows: p.saturated_rows,
            depleted_at_row: p.depleted_at_row,
            metrics: m[0],
            first_half: m[1],
            second_half: m[2],
        };
        PackVoltageSummary {
            current_source: CurrentSource::MeasuredSpeeds,
            initial_rule: self.rule,
            measured_speeds: halves(&self.measured, &self.measured_metrics),
            chain_speeds: halves(&self.chain, &self.chain_metrics),
            fitted_on_first_half: self.fitted.clone(),
            measurement_smoothing_rows: self.smoothing,
        }
    }

    /// Why the log's voltage says it is not of this vehicle's pack (empty when it is).
    pub(super) fn mismatch(&self, fv: &FlightVehicle) -> Vec<String> {
        let cells = fv.vehicle.powertrain.battery.params.cells_series;
        let v = self.measured.initial.window_voltage_v;
        let per_cell = v / f64::from(cells);
        let (lo, hi) = CELL_VOLTAGE_RANGE_V;
        let mut out = Vec::new();
        if !(lo..=hi).contains(&per_cell) {
            out.push(format!(
                "measured battery voltage {v:.2} V at the start is {per_cell:.2} V per cell for \
                 the vehicle's {cells} cells in series (expected {lo}–{hi} V: wrong cell count?)"
            ));
        }
        if let Some(row) = self.measured.depleted_at_row {
            out.push(format!(
                "the model's pack is empty at t = {:.2} s (row {row}) while the flight went on",
                self.measured.t_s[row]
            ));
        }
        out
    }

    /// The held-out second half under the pack fitted on the first, if the fit ran.
    pub(super) fn fitted_heldout(&self) -> Option<VoltageMetrics> {
        match &self.fitted {
            FitOutcome::Fitted(f) => f.logs.first().and_then(|l| l.heldout),
            FitOutcome::Failed { .. } => None,
        }
    }

    /// `pack_voltage_time`: measured and predicted terminal voltage (both current
    /// sources) against time, the predicted current on the right axis, the start of the
    /// second half marked.
    pub(super) fn write_plot(&self, dir: &OutputDir, subject: &str, cut: usize) -> Result<()> {
        let p = &self.measured;
        let dt_s = p.t_s.get(1).zip(p.t_s.first()).map_or(0.0, |(b, a)| b - a);
        TimeSeriesFigure::new(
            format!("Battery voltage, measured and predicted — {subject}"),
            "time [s]",
            format!(
                "terminal voltage [V] (predicted: ±{} ms average)",
                (1000.0 * self.smoothing as f64 * dt_s).round()
            ),
        )
        .series(
            Series::line("measured (vbat)", p.t_s.clone(), p.v_meas_v.clone()).color(PALETTE[0]),
        )
        .series(
            Series::line(
                "predicted (measured rotor speeds)",
                p.t_s.clone(),
                p.v_pred_v.clone(),
            )
            .color(PALETTE[3]),
        )
        .series(
            Series::line(
                "predicted (chain's rotor speeds)",
                self.chain.t_s.clone(),
                self.chain.v_pred_v.clone(),
            )
            .color(PALETTE[2]),
        )
        .right_axis("predicted battery current [A]")
        .right_series(
            Series::line(
                "predicted current (measured speeds)",
                p.t_s.clone(),
                p.i_pred_a.clone(),
            )
            .color(PALETTE[1])
            .dashed(),
        )
        .reference_line(RefLine::vertical(p.t_s[cut], "second half"))
        .write(dir.path(), "pack_voltage_time")?;
        Ok(())
    }

    /// The voltage lines of stdout.
    pub(super) fn print(&self) {
        let [all, first, second] = &self.measured_metrics;
        outln!(
            "  pack voltage:            voltage_rmse_rel {:.2} % (first half {:.2} %, second {:.2} %), bias {:+.3} V; SoC₀ {:.3}",
            100.0 * all.voltage_rmse_rel,
            100.0 * first.voltage_rmse_rel,
            100.0 * second.voltage_rmse_rel,
            all.voltage_bias_v,
            self.measured.initial.soc
        );
        outln!(
            "  … chain's rotor speeds:  voltage_rmse_rel {:.2} %",
            100.0 * self.chain_metrics[0].voltage_rmse_rel
        );
        match (&self.fitted, self.fitted_heldout()) {
            (FitOutcome::Fitted(f), Some(h)) => outln!(
                "  pack fitted on 1st half: held-out voltage_rmse_rel {:.2} % (R0 {:.4} Ω, R_S {:.4} Ω, τ_S {:.2} s, {:.0} mAh; the prediction averaged over ±{} rows, as the smoothed vbat)",
                100.0 * h.voltage_rmse_rel,
                f.pack.r0_ohm,
                f.pack.rs_ohm,
                f.time_constants_s[0],
                f.pack.capacity_mah,
                f.measurement_smoothing_rows
            ),
            (FitOutcome::Failed { error }, _) => {
                outln!("  pack fitted on 1st half: {error}")
            }
            _ => {}
        }
    }
}
