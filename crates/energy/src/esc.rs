//! ESC model: duty cycle, AC→DC current, conduction and switching losses
//! (paper §II.C, eq. 5–9 and 12–14).

use crate::motor::Motor;

/// Validated ESC parameters in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Esc {
    /// MOSFET on-resistance R_ON \[Ω\].
    pub r_on_ohm: f64,
    /// `½·(t_ON + t_OFF)·f`, the dimensionless switching-loss factor of eq. (9).
    pub half_tsw_f: f64,
    /// AC→DC current factor of eq. (6) (√3 in the paper).
    pub phase_factor: f64,
    /// Largest deliverable duty cycle.
    pub duty_max: f64,
}

/// Everything one propulsion branch (ESC + motor, the paper's EPS) draws in one step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Branch {
    /// Motor AC current I_MAC \[A\], eq. (10).
    pub i_mac_a: f64,
    /// Motor AC voltage V_MAC \[V\], eq. (11).
    pub v_mac_v: f64,
    /// Duty cycle d = V_MAC / V_B, eq. (12).
    pub duty: f64,
    /// Motor-side DC current I_MDC = √3·d·I_MAC \[A\], eq. (6).
    pub i_mdc_a: f64,
    /// Conduction loss P_C = d·R_ON·I_MDC² \[W\], eq. (8).
    pub p_cond_w: f64,
    /// Switching loss P_SW = ½·I_MDC·V_B·(t_ON + t_OFF)·f \[W\], eq. (9).
    pub p_sw_w: f64,
    /// Loss-equivalent current I_ESC = (P_C + P_SW)/V_B \[A\], eq. (13).
    pub i_esc_a: f64,
    /// Branch current I_EPS = I_MDC + I_ESC \[A\], eq. (14).
    pub i_eps_a: f64,
}

impl Esc {
    /// Evaluates one EPS branch at rotor speed ω [rad/s] and shaft torque Q [N·m] from
    /// battery voltage `v_b` and its reciprocal `inv_v_b` (shared by all branches).
    /// Eq. (10)–(14); no clipping: a duty above `duty_max` is reported, not hidden.
    #[inline(always)]
    pub fn branch(
        &self,
        motor: &Motor,
        omega_rad_s: f64,
        torque_nm: f64,
        v_b: f64,
        inv_v_b: f64,
    ) -> Branch {
        let i_mac = motor.current_a(torque_nm);
        let v_mac = motor.voltage_v(omega_rad_s, i_mac);
        let duty = v_mac * inv_v_b;
        let i_mdc = self.phase_factor * duty * i_mac;
        let p_cond = duty * self.r_on_ohm * i_mdc * i_mdc;
        let p_sw = self.half_tsw_f * i_mdc * v_b;
        // I_ESC = P_C / V_B + ½·I_MDC·(t_ON + t_OFF)·f: the switching part needs no division.
        let i_esc = p_cond * inv_v_b + self.half_tsw_f * i_mdc;
        Branch {
            i_mac_a: i_mac,
            v_mac_v: v_mac,
            duty,
            i_mdc_a: i_mdc,
            p_cond_w: p_cond,
            p_sw_w: p_sw,
            i_esc_a: i_esc,
            i_eps_a: i_mdc + i_esc,
        }
    }
}
