//! The whole vehicle: N propulsion branches plus payload and flight-controller loads
//! (paper eq. 15), and the one-step update of §III.A.

use crate::battery::{Battery, BatteryModel, BatteryState, Discrete};
use crate::error::ParamError;
use crate::esc::{Branch, Esc};
use crate::motor::Motor;
use crate::params::{BatteryConfig, EscConfig, LoadsConfig, MotorConfig};

/// Most rotors a powertrain may have (per-step scratch lives on the stack).
pub const MAX_ROTORS: usize = 12;

/// A validated electrical model of one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct Powertrain {
    /// Number of identical propulsion branches N.
    pub rotors: usize,
    /// Motor of every branch.
    pub motor: Motor,
    /// ESC of every branch.
    pub esc: Esc,
    /// The pack.
    pub battery: Battery,
    /// Default auxiliary current I_P + I_FCS \[A\] when the inputs do not give it.
    pub i_aux_a: f64,
}

/// Totals of one step: the battery current of eq. (15) and the power terms of the
/// energy breakdown (all evaluated at V_B,k).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepLoads {
    /// I_B,k \[A\], eq. (15).
    pub i_b: f64,
    /// Σ I_EPS,k,i \[A\].
    pub i_eps: f64,
    /// Whether any branch needs a duty above `duty_max`.
    pub saturated: bool,
    /// Shaft power Σ Q·ω \[W\].
    pub p_mech_w: f64,
    /// Motor copper loss Σ I_MAC²·R_m \[W\].
    pub p_copper_w: f64,
    /// Back-EMF power minus shaft power Σ (ω/K_V·I_MAC − Q·ω) \[W\]: the no-load current's
    /// loss, plus any rounding mismatch of K_F against K_V.
    pub p_no_load_w: f64,
    /// Phase-factor conversion term Σ (k − 1)·V_MAC·I_MAC \[W\] (k = √3 in the paper).
    pub p_conversion_w: f64,
    /// ESC conduction loss Σ P_C \[W\], eq. (8).
    pub p_cond_w: f64,
    /// ESC switching loss Σ P_SW \[W\], eq. (9).
    pub p_sw_w: f64,
}

impl Powertrain {
    /// Builds and validates a powertrain from vehicle-file tables. Errors name the field
    /// with its table prefix (`battery.r0_ohm`, `motor.kf_a_per_nm`, …).
    pub fn from_config(
        rotors: usize,
        battery: &BatteryConfig,
        motor: &MotorConfig,
        esc: &EscConfig,
        loads: &LoadsConfig,
    ) -> Result<Self, ParamError> {
        if rotors == 0 || rotors > MAX_ROTORS {
            return Err(ParamError::new(
                "rotors",
                format!("must be between 1 and {MAX_ROTORS}, got {rotors}"),
            ));
        }
        Ok(Self {
            rotors,
            motor: motor.build("motor")?,
            esc: esc.build("esc")?,
            battery: battery.build("battery")?,
            i_aux_a: loads.build("loads")?,
        })
    }

    /// Branch currents and totals at terminal voltage `v_b` (paper §III.A steps 1–5):
    /// eq. (10)–(11) per motor, (12) duty, (6) DC current, (7)–(9), (13) ESC loss
    /// current, (14) branch current, (15) battery current; [`Powertrain::branches`] gives
    /// the per-branch values of the same equations.
    ///
    /// The totals are computed in a form with one reciprocal per step and everything
    /// else off the battery's dependency chain. With P = V_MAC·I_MAC per branch and k
    /// the phase factor, eq. (6)–(14) give exactly
    ///
    /// ```text
    /// I_MDC = k·P/V_B      P_SW = ½(t_ON+t_OFF)f·k·P      P_C = R_ON·k²·V_MAC·P²/V_B³
    /// Σ I_EPS = k(1 + ½(t_ON+t_OFF)f)·ΣP / V_B + R_ON·k²·Σ(V_MAC·P²) / V_B⁴
    /// ```
    /// and the duty limit d ≤ d_max is `max V_MAC ≤ d_max·V_B`.
    #[inline(always)]
    pub fn loads(
        &self,
        v_b: f64,
        omega_rad_s: &[f64],
        torque_nm: &[f64],
        i_aux_a: f64,
    ) -> StepLoads {
        let m = &self.motor;
        let e = &self.esc;
        let k = e.phase_factor;
        let (mut s_p, mut s_p2v, mut v_mac_max) = (0.0f64, 0.0f64, 0.0f64);
        let (mut p_mech, mut p_cu, mut p_emf) = (0.0f64, 0.0f64, 0.0f64);
        for (&w, &q) in omega_rad_s.iter().zip(torque_nm) {
            let i_mac = m.current_a(q);
            let emf = w * m.inv_kv;
            let v_mac = i_mac * m.rm_ohm + emf;
            let p = v_mac * i_mac;
            s_p += p;
            s_p2v += p * p * v_mac;
            if v_mac > v_mac_max {
                v_mac_max = v_mac;
            }
            p_mech += q * w;
            p_cu += i_mac * i_mac * m.rm_ohm;
            p_emf += emf * i_mac;
        }
        let inv = 1.0 / v_b;
        let inv2 = inv * inv;
        let c1 = k * (1.0 + e.half_tsw_f);
        let c3 = e.r_on_ohm * k * k;
        let i_eps = c1 * s_p * inv + c3 * s_p2v * inv2 * inv2;
        StepLoads {
            i_b: i_aux_a + i_eps,
            i_eps,
            saturated: v_mac_max > e.duty_max * v_b,
            p_mech_w: p_mech,
            p_copper_w: p_cu,
            p_no_load_w: p_emf - p_mech,
            p_conversion_w: (k - 1.0) * s_p,
            p_cond_w: c3 * s_p2v * inv2 * inv,
            p_sw_w: e.half_tsw_f * k * s_p,
        }
    }

    /// Per-branch values of eq. (5)–(14) at terminal voltage `v_b`, written into `out`
    /// (one entry per rotor; extra entries are left alone).
    #[inline]
    pub fn branches(&self, v_b: f64, omega_rad_s: &[f64], torque_nm: &[f64], out: &mut [Branch]) {
        let inv = 1.0 / v_b;
        for ((&w, &q), b) in omega_rad_s.iter().zip(torque_nm).zip(out) {
            *b = self.esc.branch(&self.motor, w, q, v_b, inv);
        }
    }

    /// One step of the paper's scheme: loads at V_B,k, then the battery advanced to k+1
    /// by I_B,k (eq. 1–4, or coulomb counting for the constant baseline).
    #[inline(always)]
    pub fn step(
        &self,
        model: BatteryModel,
        disc: &Discrete,
        state: &mut BatteryState,
        omega_rad_s: &[f64],
        torque_nm: &[f64],
        i_aux_a: f64,
    ) -> StepLoads {
        let l = self.loads(state.v_b, omega_rad_s, torque_nm, i_aux_a);
        match model {
            BatteryModel::Thevenin => state.advance_thevenin(disc, &self.battery.ocv, l.i_b),
            BatteryModel::Constant => state.advance_constant(disc, l.i_b),
        }
        l
    }
}
