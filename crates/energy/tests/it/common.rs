//! Shared builders: Table I's powertrain with a chosen OCV curve.
#![allow(dead_code)]

use sortie_energy::*;

pub const TABLE_I_OCV: [f64; 8] = [84.6, -349.0, 592.0, -534.0, 275.0, -80.3, 12.8, 2.7];

pub fn battery_cfg(ocv: OcvConfig) -> BatteryConfig {
    BatteryConfig {
        cells_series: 4,
        cells_parallel: 2,
        values: Level::Pack,
        capacity_mah: 4000.0,
        r0_ohm: 0.020,
        rs_ohm: 0.010,
        cs_f: 2500.0,
        rl_ohm: 0.010,
        cl_f: 7400.0,
        v_nominal_cell_v: 3.7,
        soc_initial: 1.0,
        soc_min: 0.0,
        v_cutoff_cell_v: None,
        v_cutoff_pack_v: None,
        ocv,
    }
}

/// Linear pack OCV from 12 V at SoC 0 to 16.8 V at SoC 1: V_OC(s) = 12 + 4.8 s.
pub fn linear_ocv() -> OcvConfig {
    OcvConfig::Table {
        level: Level::Pack,
        soc: vec![0.0, 1.0],
        v: vec![12.0, 16.8],
        interpolation: ocv::Interpolation::Linear,
        allow_non_monotone: false,
    }
}

pub fn table_i_ocv() -> OcvConfig {
    OcvConfig::Polynomial {
        level: Level::Cell,
        coefficients_high_first: TABLE_I_OCV.to_vec(),
        allow_non_monotone: true,
    }
}

pub fn motor_cfg() -> MotorConfig {
    MotorConfig {
        kv_rpm_per_v: Some(2600.0),
        kf_a_per_nm: Some(272.2),
        rm_ohm: 0.050,
        i0_a: 0.0,
    }
}

pub fn esc_cfg() -> EscConfig {
    EscConfig {
        r_on_ohm: 0.0036,
        t_on_ns: 45.0,
        t_off_ns: 42.0,
        f_pwm_hz: 16_000.0,
        phase_factor: 3f64.sqrt(),
        duty_max: 1.0,
    }
}

pub fn powertrain(ocv: OcvConfig) -> Powertrain {
    Powertrain::from_config(
        4,
        &battery_cfg(ocv),
        &motor_cfg(),
        &esc_cfg(),
        &LoadsConfig::default(),
    )
    .expect("Table I parameters are valid")
}

/// `steps` rows of zero rotor speed and torque, and a given auxiliary current per step.
pub fn aux_only(dt: f64, currents: Vec<f64>) -> RotorInputs {
    let n = currents.len();
    RotorInputs::new(dt, 4, vec![0.0; 4 * n], vec![0.0; 4 * n], Some(currents)).unwrap()
}

/// `steps` rows with every rotor at `rpm` and `torque_nm`.
pub fn hover_like(dt: f64, steps: usize, rpm: f64, torque_nm: f64) -> RotorInputs {
    let w = rpm * std::f64::consts::PI / 30.0;
    RotorInputs::new(dt, 4, vec![w; 4 * steps], vec![torque_nm; 4 * steps], None).unwrap()
}
