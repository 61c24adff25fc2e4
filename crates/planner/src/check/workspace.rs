//! Reusable buffers of the check: a caller that checks many flights (a fleet worker, the
//! optimizer's candidates) keeps one [`CheckWorkspace`] and hands each result back
//! ([`CheckWorkspace::recycle`]), so that the next check writes into memory it already
//! has instead of allocating (and faulting in) its columns afresh.

use sortie_energy::Trace;

use super::electrical::{self, FedColumns};
use super::verdict::{CheckResult, Samples};
use sortie_trajectory::State;

/// Buffers one check after another reuses: the sampled states, the chain's columns, the
/// electrical trace and the thrust ceiling. A default workspace is empty (the first check
/// allocates); results do not depend on what a workspace held before (every element
/// a check reads it has written).
#[derive(Debug, Default)]
pub struct CheckWorkspace {
    pub(super) states: Vec<State>,
    samples: Samples,
    trace: Trace,
    /// Per-rotor columns (duty, branch current) of earlier traces.
    rotor_columns: Vec<Vec<f64>>,
    thrust_max_n: Vec<f64>,
}

/// `v` with `n` elements (the values are overwritten by the check): a fresh vector is
/// allocated zeroed (lazily mapped pages for zero bits), a reused one is only resized.
fn sized<T: Clone + Default>(v: &mut Vec<T>, n: usize) -> Vec<T> {
    let mut v = std::mem::take(v);
    if v.capacity() == 0 {
        v = vec![T::default(); n];
    } else {
        v.resize(n, T::default());
    }
    v
}

/// `v`, emptied, with room for `n` elements.
fn emptied<T>(mut v: Vec<T>, n: usize) -> Vec<T> {
    v.clear();
    v.reserve(n);
    v
}

impl CheckWorkspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes back the columns of `result` (a check's result the caller is done with) for
    /// the next check.
    pub fn recycle(&mut self, result: CheckResult) {
        self.samples = result.samples;
        let mut trace = result.trace;
        self.rotor_columns.append(&mut trace.duty);
        self.rotor_columns.append(&mut trace.i_eps);
        self.trace = trace;
        self.thrust_max_n = result.thrust_max_n;
    }

    /// Takes back the chain's columns of a flight that gave no result.
    pub(super) fn recycle_samples(&mut self, samples: Samples) {
        self.samples = samples;
    }

    /// The chain's columns for a flight of `n` samples (every element is overwritten).
    pub(super) fn samples(&mut self, n: usize) -> Samples {
        let s = &mut self.samples;
        Samples {
            t_s: sized(&mut s.t_s, n),
            position_m: sized(&mut s.position_m, n),
            speed_mps: sized(&mut s.speed_mps, n),
            accel_mps2: sized(&mut s.accel_mps2, n),
            tilt_deg: sized(&mut s.tilt_deg, n),
            thrust_n: sized(&mut s.thrust_n, n),
            rotor_thrust_n: sized(&mut s.rotor_thrust_n, n),
            omega_rad_s: sized(&mut s.omega_rad_s, n),
            torque_nm: sized(&mut s.torque_nm, n),
            attitude_ok: sized(&mut s.attitude_ok, n),
        }
    }

    /// An empty trace with room for `n` steps.
    pub(super) fn trace(&mut self, n: usize) -> Trace {
        let mut t = std::mem::take(&mut self.trace);
        electrical::clear(&mut t);
        let Trace {
            t_s,
            input_row,
            soc,
            v_b,
            i_b,
            v_oc,
            v_s,
            v_l,
            i_eps_total,
            saturated,
            ..
        } = &mut t;
        for c in [t_s, soc, v_b, i_b, v_oc, v_s, v_l, i_eps_total] {
            c.reserve(n);
        }
        input_row.reserve(n);
        saturated.reserve(n);
        t
    }

    /// Empty columns (four rotors' duty and branch current, the thrust ceiling) with
    /// room for `n` steps, for the fed run.
    pub(super) fn fed_columns(&mut self, n: usize) -> FedColumns {
        let mut column = || emptied(self.rotor_columns.pop().unwrap_or_default(), n);
        let duty = (0..4).map(|_| column()).collect();
        let i_eps = (0..4).map(|_| column()).collect();
        FedColumns {
            duty,
            i_eps,
            thrust_max_n: Ok(emptied(std::mem::take(&mut self.thrust_max_n), n)),
        }
    }
}
