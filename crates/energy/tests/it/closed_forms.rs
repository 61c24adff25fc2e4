//! The model against closed-form answers and hand calculations.

use crate::common;

use approx::assert_relative_eq;
use common::*;
use sortie_energy::*;

#[test]
fn constant_current_gives_soc_linear_in_time() {
    let pt = powertrain(linear_ocv());
    let (dt, i) = (0.01, 7.5);
    let inputs = aux_only(dt, vec![i; 20_000]);
    let mut trace = Trace::default();
    let s = run(
        &pt,
        &inputs,
        &RunOptions::for_vehicle(&pt, BatteryModel::Thevenin),
        &mut trace,
    )
    .unwrap();
    let cn = 4.0 * 3600.0; // 4000 mAh in A·s
    for (k, soc) in trace.soc.iter().enumerate() {
        let exact = 1.0 - i * (k as f64 * dt) / cn;
        assert!((soc - exact).abs() < 1e-12, "step {k}: {soc} vs {exact}");
    }
    assert_relative_eq!(s.charge_ah, i * 200.0 / 3600.0, max_relative = 1e-12);
    assert!((s.soc_end - (1.0 - i * 200.0 / cn)).abs() < 1e-11);
    assert_eq!(s.end_reason, EndReason::InputsExhausted);
}

#[test]
fn rc_branches_follow_the_step_response_and_r0_drop() {
    // Constant I from rest: V_S(t) = −R_S·I·(1 − e^(−t/(R_S C_S))), likewise V_L, and
    // V_B = OCV(SoC) + V_S + V_L − R_0·I for every k ≥ 1; the ZOH update is exact here.
    let pt = powertrain(linear_ocv());
    let (dt, i) = (0.05, 20.0);
    let n = 40_000; // 2000 s: several τ_S = 25 s, about 27 % of τ_L = 74 s… × 27
    let inputs = aux_only(dt, vec![i; n]);
    let mut trace = Trace::default();
    let mut opts = RunOptions::for_vehicle(&pt, BatteryModel::Thevenin);
    opts.soc_min = 0.0;
    run(&pt, &inputs, &opts, &mut trace).unwrap();
    let (rs, cs, rl, cl, r0) = (0.010, 2500.0, 0.010, 7400.0, 0.020);
    for k in (1..trace.len()).step_by(97) {
        let t = k as f64 * dt;
        let vs = -rs * i * (1.0 - (-t / (rs * cs)).exp());
        let vl = -rl * i * (1.0 - (-t / (rl * cl)).exp());
        assert!((trace.v_s[k] - vs).abs() < 1e-12, "V_S at t = {t}");
        assert!((trace.v_l[k] - vl).abs() < 1e-12, "V_L at t = {t}");
        let soc = 1.0 - i * t / (4.0 * 3600.0);
        let ocv = 12.0 + 4.8 * soc;
        assert!((trace.v_oc[k] - ocv).abs() < 1e-11);
        assert!(
            (trace.v_b[k] - (ocv + vs + vl - r0 * i)).abs() < 1e-11,
            "V_B at t = {t}"
        );
    }
    // Step 0 sees the open-circuit voltage, step 1 the R_0 drop at once.
    assert_eq!(trace.v_b[0], 12.0 + 4.8);
    let drop1 = trace.v_oc[1] - trace.v_b[1] + trace.v_s[1] + trace.v_l[1];
    assert_relative_eq!(drop1, r0 * i, max_relative = 1e-9);
}

#[test]
fn motor_and_esc_at_one_table_i_operating_point() {
    // ω = 11 000 rpm, Q = 0.020 N·m, V_B = 16.0 V, Table I.
    let pt = powertrain(linear_ocv());
    let w = 11_000.0 * std::f64::consts::PI / 30.0;
    let b = pt.esc.branch(&pt.motor, w, 0.020, 16.0, 1.0 / 16.0);
    // Eq. (10): I_MAC = 272.2 × 0.020 = 5.444 A.
    let i_mac = 5.444;
    // Eq. (11): V_MAC = 11000/2600 + 5.444 × 0.05 = 4.230769… + 0.2722 = 4.502969… V.
    let v_mac = 11_000.0 / 2600.0 + 0.2722;
    // Eq. (12): d = 4.502969/16 = 0.281436.
    let d = v_mac / 16.0;
    // Eq. (6): I_MDC = √3 × 0.281436 × 5.444 = 2.653736 A.
    let i_mdc = 1.732_050_807_568_877_2 * d * i_mac;
    // Eq. (8): P_C = d × 0.0036 × I_MDC² = 0.007135 W.
    let p_c = d * 0.0036 * i_mdc * i_mdc;
    // Eq. (9): P_SW = ½ × I_MDC × 16 × 87e-9 × 16e3 = 0.029551 W.
    let p_sw = 0.5 * i_mdc * 16.0 * 87e-9 * 16e3;
    // Eq. (13)–(14): I_EPS = I_MDC + (P_C + P_SW)/16.
    let i_eps = i_mdc + (p_c + p_sw) / 16.0;
    assert_relative_eq!(b.i_mac_a, i_mac, max_relative = 1e-12);
    assert_relative_eq!(b.v_mac_v, v_mac, max_relative = 1e-12);
    assert_relative_eq!(b.duty, d, max_relative = 1e-12);
    assert_relative_eq!(b.i_mdc_a, i_mdc, max_relative = 1e-12);
    assert_relative_eq!(b.p_cond_w, p_c, max_relative = 1e-12);
    assert_relative_eq!(b.p_sw_w, p_sw, max_relative = 1e-12);
    assert_relative_eq!(b.i_eps_a, i_eps, max_relative = 1e-12);
    // And the literal values of the hand calculation, to 6 figures.
    assert!((b.v_mac_v - 4.502969).abs() < 1e-6);
    assert!((b.i_mdc_a - 2.653736).abs() < 1e-6);
    assert!((b.i_eps_a - 2.656029).abs() < 1e-6);
    assert!((b.p_cond_w - 0.0071350).abs() < 1e-6);
    assert!((b.p_sw_w - 0.0295512).abs() < 1e-6);
}

#[test]
fn constant_voltage_baseline() {
    // V_B ≡ 4 × 3.7 = 14.8 V whatever the load; flight time = C_n / I exactly.
    let pt = powertrain(table_i_ocv());
    let inputs = hover_like(0.0025, 1000, 11_000.0, 0.020);
    let opts = RunOptions {
        repeat: true,
        ..RunOptions::for_vehicle(&pt, BatteryModel::Constant)
    };
    let mut trace = Trace::default();
    let s = run(&pt, &inputs, &opts, &mut trace).unwrap();
    assert!(trace.v_b.iter().all(|&v| v == 14.8));
    let i = trace.i_b[0];
    assert!(trace.i_b.iter().all(|&x| x == i));
    let b = pt.esc.branch(
        &pt.motor,
        11_000.0 * std::f64::consts::PI / 30.0,
        0.020,
        14.8,
        1.0 / 14.8,
    );
    assert_relative_eq!(i, 4.0 * b.i_eps_a, max_relative = 1e-14);
    assert_eq!(s.end_reason, EndReason::SocFloor);
    let t_exact = 4.0 * 3600.0 / i;
    assert!(
        (s.flight_time_s - t_exact).abs() <= 0.0025 + 1e-9,
        "{} vs {t_exact}",
        s.flight_time_s
    );
    assert_eq!(s.v_b_min_v, 14.8);
}

#[test]
fn energy_breakdown_adds_up() {
    for model in [BatteryModel::Thevenin, BatteryModel::Constant] {
        for ocv in [table_i_ocv(), linear_ocv()] {
            let mut esc = esc_cfg();
            esc.phase_factor = 3f64.sqrt();
            let mut motor = motor_cfg();
            motor.i0_a = 0.4;
            let loads = LoadsConfig {
                i_payload_a: 0.7,
                i_fcs_a: 0.3,
            };
            let pt = Powertrain::from_config(4, &battery_cfg(ocv), &motor, &esc, &loads).unwrap();
            // A varying load: speeds and torques change every step.
            let n = 5000;
            let mut w = Vec::new();
            let mut q = Vec::new();
            for k in 0..n {
                for r in 0..4 {
                    let x = (k as f64 * 0.01 + r as f64).sin();
                    w.push((11_000.0 + 3000.0 * x) * std::f64::consts::PI / 30.0);
                    q.push(0.02 + 0.01 * x);
                }
            }
            let inputs = RotorInputs::new(0.0025, 4, w, q, None).unwrap();
            let opts = RunOptions {
                repeat: true,
                ..RunOptions::for_vehicle(&pt, model)
            };
            let s = run(&pt, &inputs, &opts, &mut ()).unwrap();
            let b = s.breakdown;
            assert!(s.steps > 100_000, "ran to depletion: {} steps", s.steps);
            assert!(
                b.source_residual_wh().abs() <= 1e-9 * b.chemical_wh,
                "{b:?}"
            );
            assert!(b.load_residual_wh().abs() <= 1e-9 * b.chemical_wh, "{b:?}");
            // The parts are what they say: positive losses, and the auxiliary load is
            // V_B·1 A integrated.
            assert!(b.motor_no_load_wh > 0.0 && b.phase_conversion_wh > 0.0);
            assert!(b.esc_conduction_wh > 0.0 && b.esc_switching_wh > 0.0);
            if model == BatteryModel::Constant {
                assert_relative_eq!(
                    b.auxiliary_wh,
                    14.8 * 1.0 * s.flight_time_s / 3600.0,
                    max_relative = 1e-9
                );
                assert_eq!(b.r0_wh, 0.0);
            } else {
                assert!(b.r0_wh > 0.0 && b.rc_short_wh > 0.0 && b.rc_long_wh > 0.0);
            }
            assert_relative_eq!(s.energy_wh, b.terminal_wh, max_relative = 1e-15);
        }
    }
}

#[test]
fn unit_phase_factor_is_power_consistent() {
    // With k = 1, I_0 = 0 and K_F = 2π·K_V/60 exactly, the terminal power is shaft power
    // plus copper, conduction and switching losses and nothing else.
    let mut esc = esc_cfg();
    esc.phase_factor = 1.0;
    let mut motor = motor_cfg();
    motor.kf_a_per_nm = None;
    let pt = Powertrain::from_config(
        4,
        &battery_cfg(linear_ocv()),
        &motor,
        &esc,
        &LoadsConfig::default(),
    )
    .unwrap();
    let l = pt.loads(15.0, &[1200.0; 4], &[0.025; 4], 0.0);
    assert!(l.p_conversion_w.abs() < 1e-15);
    assert!(l.p_no_load_w.abs() < 1e-12);
    let terminal = 15.0 * l.i_b;
    let parts = l.p_mech_w + l.p_copper_w + l.p_cond_w + l.p_sw_w;
    assert_relative_eq!(terminal, parts, max_relative = 1e-12);
    assert_relative_eq!(l.p_mech_w, 4.0 * 1200.0 * 0.025, max_relative = 1e-15);
}

#[test]
fn saturation_is_flagged_not_clipped() {
    // 30 000 rpm needs 11.5 V of back-EMF alone; at a constant 14.8 V that is fine, but
    // a 2S pack (7.4 V) cannot: every step is saturated, duty > 1 is reported.
    let mut b = battery_cfg(table_i_ocv());
    b.cells_series = 2;
    let pt =
        Powertrain::from_config(4, &b, &motor_cfg(), &esc_cfg(), &LoadsConfig::default()).unwrap();
    let inputs = hover_like(0.01, 100, 30_000.0, 0.05);
    let mut trace = Trace::default();
    let s = run(
        &pt,
        &inputs,
        &RunOptions::for_vehicle(&pt, BatteryModel::Constant),
        &mut trace,
    )
    .unwrap();
    assert_eq!(s.saturated_steps, 100);
    assert!(trace.duty[0].iter().all(|&d| d > 1.5));
}

#[test]
fn stop_conditions() {
    let pt = powertrain(linear_ocv());
    let inputs = aux_only(0.1, vec![40.0; 100]);
    let mut o = RunOptions::for_vehicle(&pt, BatteryModel::Thevenin);
    o.repeat = true;
    // Cut-off at 14 V: V_B = 12 + 4.8 s − drops; reached long before SoC 0.
    o.v_cutoff_v = Some(14.0);
    let s = run(&pt, &inputs, &o, &mut ()).unwrap();
    assert_eq!(s.end_reason, EndReason::VoltageCutoff);
    assert!(s.v_b_end_v < 14.0 && s.v_b_min_v == s.v_b_end_v);
    o.v_cutoff_v = None;
    o.max_time_s = Some(25.0);
    let s = run(&pt, &inputs, &o, &mut ()).unwrap();
    assert_eq!((s.end_reason, s.steps), (EndReason::TimeLimit, 250));
    assert_relative_eq!(s.laps, 2.5);
    o.max_time_s = None;
    o.soc_min = 0.5;
    let s = run(&pt, &inputs, &o, &mut ()).unwrap();
    assert_eq!(s.end_reason, EndReason::SocFloor);
    assert!(s.soc_end <= 0.5 && s.soc_end > 0.5 - 40.0 * 0.1 / 14400.0 - 1e-12);
    // No current at all: a repeating run ends after one lap instead of spinning.
    let idle = aux_only(0.1, vec![0.0; 10]);
    let s = run(&pt, &idle, &o, &mut ()).unwrap();
    assert_eq!((s.end_reason, s.steps), (EndReason::NoDischarge, 10));
}

#[test]
fn voltage_collapse_ends_the_run_without_nan() {
    // 2000 A through 40 mΩ of pack resistance: V_B goes below zero at once.
    let pt = powertrain(linear_ocv());
    let inputs = aux_only(0.01, vec![2000.0; 10]);
    let s = run(
        &pt,
        &inputs,
        &RunOptions::for_vehicle(&pt, BatteryModel::Thevenin),
        &mut (),
    )
    .unwrap();
    assert_eq!(s.end_reason, EndReason::VoltageCollapse);
    assert!(s.charge_ah.is_finite() && s.i_b_max_a.is_finite());
}

#[test]
fn batch_equals_sequential_runs() {
    let pt = powertrain(table_i_ocv());
    let inputs: Vec<RotorInputs> = (0..7)
        .map(|j| {
            hover_like(
                0.0025,
                500,
                9000.0 + 500.0 * j as f64,
                0.015 + 0.001 * j as f64,
            )
        })
        .collect();
    let opts = RunOptions {
        repeat: true,
        ..RunOptions::for_vehicle(&pt, BatteryModel::Thevenin)
    };
    let jobs: Vec<Job> = inputs
        .iter()
        .map(|i| Job {
            powertrain: &pt,
            inputs: i,
            options: opts,
        })
        .collect();
    let batch = run_batch(&jobs);
    for (j, r) in batch.into_iter().enumerate() {
        assert_eq!(r.unwrap(), run(&pt, &inputs[j], &opts, &mut ()).unwrap());
    }
}

#[test]
fn step_totals_equal_the_sum_of_the_branch_equations() {
    // `loads` computes the totals in a rearranged form (one reciprocal per step); the
    // per-branch eq. (6)–(14) of `Esc::branch` must give the same currents and losses.
    let pt = powertrain(table_i_ocv());
    let w = [900.0, 1100.0, 1300.0, 2500.0];
    let q = [0.012, 0.02, 0.031, 0.09];
    for v_b in [9.0, 12.5, 14.8, 16.7] {
        let mut br = [Branch::default(); 4];
        pt.branches(v_b, &w, &q, &mut br);
        let l = pt.loads(v_b, &w, &q, 0.5);
        let mut sum = Branch::default();
        for b in &br {
            sum.i_eps_a += b.i_eps_a;
            sum.p_cond_w += b.p_cond_w;
            sum.p_sw_w += b.p_sw_w;
            sum.duty = sum.duty.max(b.duty);
        }
        assert_relative_eq!(l.i_eps, sum.i_eps_a, max_relative = 1e-13);
        assert_relative_eq!(l.i_b, sum.i_eps_a + 0.5, max_relative = 1e-13);
        assert_relative_eq!(l.p_cond_w, sum.p_cond_w, max_relative = 1e-13);
        assert_relative_eq!(l.p_sw_w, sum.p_sw_w, max_relative = 1e-13);
        assert_eq!(
            l.saturated,
            sum.duty > 1.0,
            "V_B = {v_b}: max duty {}",
            sum.duty
        );
    }
}
