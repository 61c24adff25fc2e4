//! Invariants under arbitrary non-negative loads (proptest).

use crate::common;

use common::*;
use proptest::prelude::*;
use sortie_energy::*;

struct Checker {
    prev_soc: f64,
    violations: Vec<String>,
    thevenin: bool,
}

impl Observer for Checker {
    const WANTS_BRANCHES: bool = true;
    fn step(&mut self, r: &StepRecord<'_>) {
        let s = r.state;
        if s.soc > self.prev_soc {
            self.violations.push(format!("SoC rose at k = {}", r.k));
        }
        self.prev_soc = s.soc;
        let all = [s.soc, s.v_s, s.v_l, s.v_b, s.v_oc, r.loads.i_b];
        if all.iter().any(|v| !v.is_finite()) || r.branches.iter().any(|b| !b.i_eps_a.is_finite()) {
            self.violations
                .push(format!("non-finite state at k = {}", r.k));
        }
        if self.thevenin && s.v_b > s.v_oc + 1e-12 {
            self.violations
                .push(format!("V_B {} > OCV {} at k = {}", s.v_b, s.v_oc, r.k));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::WithSource("regressions"))), ..ProptestConfig::default() })]

    #[test]
    fn soc_never_rises_and_terminal_voltage_stays_below_ocv(
        currents in prop::collection::vec(0.0f64..80.0, 1..400),
        rpm in prop::collection::vec(0.0f64..30_000.0, 4),
        torque in prop::collection::vec(0.0f64..0.08, 4),
        dt in 1e-4f64..1.0,
        polynomial in any::<bool>(),
        constant in any::<bool>(),
    ) {
        let pt = powertrain(if polynomial { table_i_ocv() } else { linear_ocv() });
        let n = currents.len();
        let w: Vec<f64> = (0..n).flat_map(|k| rpm.iter().map(move |r| r * (1.0 + (k % 7) as f64 * 0.01) * std::f64::consts::PI / 30.0)).collect();
        let q: Vec<f64> = (0..n).flat_map(|_| torque.iter().copied()).collect();
        let inputs = RotorInputs::new(dt, 4, w, q, Some(currents)).unwrap();
        let model = if constant { BatteryModel::Constant } else { BatteryModel::Thevenin };
        let opts = RunOptions { repeat: true, max_time_s: Some(5000.0), ..RunOptions::for_vehicle(&pt, model) };
        let mut c = Checker { prev_soc: 1.0, violations: vec![], thevenin: !constant };
        let s = run(&pt, &inputs, &opts, &mut c).unwrap();
        prop_assert!(c.violations.is_empty(), "{:?}", &c.violations[..c.violations.len().min(3)]);
        prop_assert!(s.soc_end <= 1.0);
        for v in [s.charge_ah, s.energy_wh, s.v_b_min_v, s.i_b_mean_a, s.flight_time_s] {
            prop_assert!(v.is_finite());
        }
    }
}
