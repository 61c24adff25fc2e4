//! Two-constant BLDC motor model (paper §II.D, eq. 10–11).

/// Validated motor parameters in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motor {
    /// Speed constant K_V expressed in (rad/s)/V.
    pub kv_rad_s_per_v: f64,
    /// Torque-to-current constant K_F [A/(N·m)].
    pub kf_a_per_nm: f64,
    /// Winding resistance R_m \[Ω\].
    pub rm_ohm: f64,
    /// No-load current I_0 \[A\] (0 in the paper).
    pub i0_a: f64,
    /// 1/K_V [V/(rad/s)], kept so that eq. (11) needs no division per step.
    pub(crate) inv_kv: f64,
}

impl Motor {
    /// Eq. (10) with the optional no-load current: `I_MAC = K_F·Q + I_0` \[A\].
    #[inline(always)]
    pub fn current_a(&self, torque_nm: f64) -> f64 {
        self.kf_a_per_nm * torque_nm + self.i0_a
    }

    /// Eq. (11): `V_MAC = ω/K_V + I_MAC·R_m` \[V\], with ω in rad/s.
    #[inline(always)]
    pub fn voltage_v(&self, omega_rad_s: f64, i_mac_a: f64) -> f64 {
        i_mac_a * self.rm_ohm + omega_rad_s * self.inv_kv
    }
}

#[cfg(test)]
mod tests {
    use crate::params::MotorConfig;

    fn cfg(kv: Option<f64>, kf: Option<f64>) -> MotorConfig {
        MotorConfig {
            kv_rpm_per_v: kv,
            kf_a_per_nm: kf,
            rm_ohm: 0.05,
            i0_a: 0.0,
        }
    }

    #[test]
    fn table_one_constants_are_consistent() {
        // 2π·2600/60 = 272.27 A/(N·m): Table I's 272.2 is within 0.03 %.
        let m = cfg(Some(2600.0), Some(272.2)).build("motor").unwrap();
        assert_eq!(m.kf_a_per_nm, 272.2);
        let derived = cfg(Some(2600.0), None).build("motor").unwrap();
        assert!((derived.kf_a_per_nm - 272.271_363_311_2).abs() < 1e-9);
        let from_kf = cfg(None, Some(272.2)).build("motor").unwrap();
        assert!((from_kf.kv_rad_s_per_v - 272.2).abs() < 1e-12);
    }

    #[test]
    fn mismatched_constants_are_refused() {
        let e = cfg(Some(2600.0), Some(280.0)).build("motor").unwrap_err();
        assert_eq!(e.field, "motor.kf_a_per_nm");
        assert!(e.reason.contains("0.5 %"));
        let e = cfg(None, None).build("motor").unwrap_err();
        assert_eq!(e.field, "motor.kv_rpm_per_v");
        let e = cfg(Some(-1.0), None).build("motor").unwrap_err();
        assert_eq!(e.field, "motor.kv_rpm_per_v");
    }
}
