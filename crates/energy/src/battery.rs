//! Second-order Thévenin battery (paper §II.B, eq. 1–4 as corrected in docs/model.md#battery) and
//! the constant-voltage baseline of Table II.

use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::ocv::Ocv;
use crate::params::positive;

/// Which battery model a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BatteryModel {
    /// Second-order Thévenin equivalent circuit, eq. (1)–(4).
    #[default]
    Thevenin,
    /// Constant terminal voltage N_s·V_nominal with coulomb counting (Table II's
    /// "constant battery").
    Constant,
}

impl BatteryModel {
    /// Lower-case name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BatteryModel::Thevenin => "thevenin",
            BatteryModel::Constant => "constant",
        }
    }
}

/// Pack-level battery parameters in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryParams {
    /// Cells in series.
    pub cells_series: u32,
    /// Cells in parallel.
    pub cells_parallel: u32,
    /// Nominal capacity C_n [A·s].
    pub capacity_as: f64,
    /// R_0 \[Ω\].
    pub r0_ohm: f64,
    /// R_S \[Ω\].
    pub rs_ohm: f64,
    /// C_S \[F\].
    pub cs_f: f64,
    /// R_L \[Ω\].
    pub rl_ohm: f64,
    /// C_L \[F\].
    pub cl_f: f64,
    /// Pack voltage of the constant-voltage baseline \[V\].
    pub v_nominal_v: f64,
    /// Initial state of charge.
    pub soc_initial: f64,
    /// SoC floor that ends a run.
    pub soc_min: f64,
    /// Pack cut-off voltage that ends a run \[V\], if any.
    pub v_cutoff_v: Option<f64>,
}

/// A validated pack: parameters plus its OCV curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Battery {
    /// Pack-level parameters.
    pub params: BatteryParams,
    /// Pack-level open-circuit voltage.
    pub ocv: Ocv,
}

/// Battery states at step k (paper: SoC_k, V_S,k, V_L,k, V_B,k) and the previous current.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryState {
    /// State of charge SoC_k.
    pub soc: f64,
    /// Short-term RC voltage V_S,k \[V\] (≤ 0 in discharge).
    pub v_s: f64,
    /// Long-term RC voltage V_L,k \[V\] (≤ 0 in discharge).
    pub v_l: f64,
    /// Terminal voltage V_B,k \[V\]: what step k's ESCs see.
    pub v_b: f64,
    /// Open-circuit voltage V_OC(SoC_k) \[V\].
    pub v_oc: f64,
    /// I_B,k−1 \[A\], whose R_0 drop is in V_B,k.
    pub i_prev: f64,
}

/// The battery discretized for one Δt: the exact zero-order-hold coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discrete {
    /// `Δt / C_n` [1/A].
    pub dt_over_cn: f64,
    /// `a_S = exp(−Δt/(R_S C_S))`.
    pub a_s: f64,
    /// `R_S·(1 − a_S)` \[Ω\].
    pub b_s: f64,
    /// `a_L = exp(−Δt/(R_L C_L))`.
    pub a_l: f64,
    /// `R_L·(1 − a_L)` \[Ω\].
    pub b_l: f64,
    /// R_0 \[Ω\].
    pub r0: f64,
}

impl Battery {
    /// Builds a pack from SI parameters, refusing non-physical values (non-positive
    /// capacity, resistance or capacitance; SoC outside [0, 1]). Field names in errors
    /// are the vehicle-file keys.
    pub fn new(params: BatteryParams, ocv: Ocv) -> Result<Self, ParamError> {
        positive("capacity_mah", params.capacity_as, "A·s")?;
        positive("r0_ohm", params.r0_ohm, "Ω")?;
        positive("rs_ohm", params.rs_ohm, "Ω")?;
        positive("cs_f", params.cs_f, "F")?;
        positive("rl_ohm", params.rl_ohm, "Ω")?;
        positive("cl_f", params.cl_f, "F")?;
        positive("v_nominal_cell_v", params.v_nominal_v, "V")?;
        if !(0.0..=1.0).contains(&params.soc_initial) {
            return Err(ParamError::new("soc_initial", "must lie in [0, 1]"));
        }
        Ok(Self { params, ocv })
    }

    /// The exact zero-order-hold discretization for step `dt_s` (docs/model.md#battery: the paper's
    /// printed `exp(Δt/C)` form is dimensionally wrong; both agree to first order).
    pub fn discretize(&self, dt_s: f64) -> Discrete {
        let p = &self.params;
        let a_s = (-dt_s / (p.rs_ohm * p.cs_f)).exp();
        let a_l = (-dt_s / (p.rl_ohm * p.cl_f)).exp();
        Discrete {
            dt_over_cn: dt_s / p.capacity_as,
            a_s,
            b_s: p.rs_ohm * -(-dt_s / (p.rs_ohm * p.cs_f)).exp_m1(),
            a_l,
            b_l: p.rl_ohm * -(-dt_s / (p.rl_ohm * p.cl_f)).exp_m1(),
            r0: p.r0_ohm,
        }
    }

    /// Initial state: SoC_0, V_S = V_L = 0, V_B,0 = OCV(SoC_0) (or the nominal voltage
    /// for the constant model).
    pub fn initial_state(&self, model: BatteryModel, soc0: f64) -> BatteryState {
        let v_oc = match model {
            BatteryModel::Thevenin => self.ocv.eval(soc0),
            BatteryModel::Constant => self.params.v_nominal_v,
        };
        BatteryState {
            soc: soc0,
            v_s: 0.0,
            v_l: 0.0,
            v_b: v_oc,
            v_oc,
            i_prev: 0.0,
        }
    }
}

impl BatteryState {
    /// Advances the Thévenin pack by one step under current `i_b` \[A\], eq. (1)–(4):
    ///
    /// ```text
    /// SoC_k+1 = SoC_k − I_B,k·Δt/C_n
    /// V_S,k+1 = a_S·V_S,k − R_S(1 − a_S)·I_B,k
    /// V_L,k+1 = a_L·V_L,k − R_L(1 − a_L)·I_B,k
    /// V_B,k+1 = OCV(SoC_k+1) + V_S,k+1 + V_L,k+1 − R_0·I_B,k
    /// ```
    /// OCV is evaluated at SoC clamped to [0, 1]; the run stops at the SoC floor.
    #[inline(always)]
    pub fn advance_thevenin(&mut self, d: &Discrete, ocv: &Ocv, i_b: f64) {
        self.advance_thevenin_with(d, |s| ocv.eval(s), i_b);
    }

    /// [`BatteryState::advance_thevenin`] with the open-circuit voltage given as a
    /// function of SoC (which must clamp SoC to [0, 1] like [`Ocv::eval`]); the run loop
    /// passes one specialised to the curve's kind.
    #[inline(always)]
    pub(crate) fn advance_thevenin_with(
        &mut self,
        d: &Discrete,
        v_oc: impl Fn(f64) -> f64,
        i_b: f64,
    ) {
        self.soc -= i_b * d.dt_over_cn;
        self.v_s = d.a_s * self.v_s - d.b_s * i_b;
        self.v_l = d.a_l * self.v_l - d.b_l * i_b;
        self.v_oc = v_oc(self.soc);
        // Parenthesised so that only one addition follows the OCV lookup on the chain.
        self.v_b = self.v_oc + (self.v_s + self.v_l - d.r0 * i_b);
        self.i_prev = i_b;
    }

    /// Advances the constant-voltage baseline: coulomb counting only, eq. (1).
    #[inline(always)]
    pub fn advance_constant(&mut self, d: &Discrete, i_b: f64) {
        self.soc -= i_b * d.dt_over_cn;
        self.i_prev = i_b;
    }
}
