//! The run's inputs: rotor speeds and torques on a uniform grid, and their checks.

use super::*;

/// Rotor inputs on a uniform time grid, stored row-major (`step * rotors + rotor`).
#[derive(Debug, Clone, PartialEq)]
pub struct RotorInputs {
    pub(super) dt_s: f64,
    pub(super) rotors: usize,
    pub(super) omega_rad_s: Vec<f64>,
    pub(super) torque_nm: Vec<f64>,
    pub(super) i_aux_a: Option<Vec<f64>>,
}

/// The number of whole rows of `rotors` values in row-major speeds and torques, or the
/// [`InputError::Length`] that [`RotorInputs::new`] and [`Runner::feed`] give.
pub(super) fn whole_rows(
    omega_rad_s: &[f64],
    torque_nm: &[f64],
    rotors: usize,
) -> Result<usize, InputError> {
    if omega_rad_s.len() % rotors != 0 {
        return Err(InputError::Length {
            what: "rotor speeds",
            expected: omega_rad_s.len() / rotors * rotors,
            found: omega_rad_s.len(),
        });
    }
    if torque_nm.len() != omega_rad_s.len() {
        return Err(InputError::Length {
            what: "rotor torques",
            expected: omega_rad_s.len(),
            found: torque_nm.len(),
        });
    }
    Ok(omega_rad_s.len() / rotors)
}

/// The first speed, else torque, that is not finite and ≥ 0, as an
/// [`InputError::BadValue`] naming its step (counted from `step0`) and rotor.
pub(super) fn first_bad_value(
    omega_rad_s: &[f64],
    torque_nm: &[f64],
    rotors: usize,
    step0: usize,
) -> Option<InputError> {
    let bad = |v: &[f64], what: &str| {
        v.iter()
            .position(|x| !(x.is_finite() && *x >= 0.0))
            .map(|j| InputError::BadValue {
                step: step0 + j / rotors,
                what: format!("rotor {} {what}", j % rotors + 1),
                value: v[j],
                expected: "a finite number ≥ 0",
            })
    };
    bad(omega_rad_s, "speed").or_else(|| bad(torque_nm, "torque"))
}

impl RotorInputs {
    /// Checks and wraps the inputs: Δt > 0, equal lengths, finite non-negative speeds
    /// [rad/s] and torques [N·m], finite non-negative auxiliary currents \[A\] if given
    /// (one per step, replacing the vehicle's constant I_P + I_FCS).
    pub fn new(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
        i_aux_a: Option<Vec<f64>>,
    ) -> Result<Self, InputError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(InputError::BadTimeStep(dt_s));
        }
        if rotors == 0 || omega_rad_s.is_empty() {
            return Err(InputError::Empty);
        }
        let steps = whole_rows(&omega_rad_s, &torque_nm, rotors)?;
        if let Some(e) = first_bad_value(&omega_rad_s, &torque_nm, rotors, 0) {
            return Err(e);
        }
        if let Some(aux) = &i_aux_a {
            if aux.len() != steps {
                return Err(InputError::Length {
                    what: "auxiliary currents",
                    expected: steps,
                    found: aux.len(),
                });
            }
            if let Some(k) = aux.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(InputError::BadValue {
                    step: k,
                    what: "auxiliary current".into(),
                    value: aux[k],
                    expected: "a finite number ≥ 0",
                });
            }
        }
        Ok(Self {
            dt_s,
            rotors,
            omega_rad_s,
            torque_nm,
            i_aux_a,
        })
    }

    /// [`Self::new`] without auxiliary currents, for long generated inputs (the
    /// planner's `check`): the same checks, refusals and errors, but the values are
    /// tested in one branch-free pass that the compiler vectorises; the search for the
    /// offending value (to name its step and rotor) runs only when that pass fails.
    pub fn from_rows(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
    ) -> Result<Self, InputError> {
        Self::take_rows_if(dt_s, rotors, omega_rad_s, torque_nm, |omega, torque| {
            all_finite_non_negative(omega) && all_finite_non_negative(torque)
        })
    }

    /// [`Self::from_rows`] with the value test already made by the caller while it wrote
    /// the rows (e.g. in parallel, while they were in cache): `check` must have seen every
    /// value of `omega_rad_s` and `torque_nm`. When it did and all passed, the rows are
    /// taken without a second pass; otherwise (a refused value, or a count that does not
    /// match) [`Self::new`] finds and names the offending step and rotor, exactly as
    /// `from_rows` would. The same inputs, refusals and errors as `from_rows`.
    pub fn from_rows_checked(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
        check: RowCheck,
    ) -> Result<Self, InputError> {
        Self::take_rows_if(dt_s, rotors, omega_rad_s, torque_nm, |omega, torque| {
            check.passed(omega.len() + torque.len())
        })
    }

    /// The rows as they are when Δt, the lengths and `values_ok` pass; otherwise
    /// [`Self::new`] finds and names what is refused.
    pub(super) fn take_rows_if(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
        values_ok: impl FnOnce(&[f64], &[f64]) -> bool,
    ) -> Result<Self, InputError> {
        let lengths_ok = rotors > 0
            && !omega_rad_s.is_empty()
            && omega_rad_s.len() % rotors == 0
            && torque_nm.len() == omega_rad_s.len();
        if dt_s.is_finite() && dt_s > 0.0 && lengths_ok && values_ok(&omega_rad_s, &torque_nm) {
            return Ok(Self {
                dt_s,
                rotors,
                omega_rad_s,
                torque_nm,
                i_aux_a: None,
            });
        }
        // Something is refused: `new` finds and names it.
        Self::new(dt_s, rotors, omega_rad_s, torque_nm, None)
    }

    /// Δt \[s\].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    /// Number of rotors per step.
    pub fn rotors(&self) -> usize {
        self.rotors
    }
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.omega_rad_s.len() / self.rotors
    }
    /// Always false: empty inputs are refused at construction.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Rotor speeds of step `k` [rad/s].
    #[inline(always)]
    pub fn omega(&self, k: usize) -> &[f64] {
        &self.omega_rad_s[k * self.rotors..(k + 1) * self.rotors]
    }
    /// Rotor torques of step `k` [N·m].
    #[inline(always)]
    pub fn torque(&self, k: usize) -> &[f64] {
        &self.torque_nm[k * self.rotors..(k + 1) * self.rotors]
    }
    /// Auxiliary current of step `k` if the inputs carry it.
    #[inline(always)]
    pub fn i_aux(&self, k: usize) -> Option<f64> {
        self.i_aux_a.as_ref().map(|a| a[k])
    }
}

/// Whether every value is finite and ≥ 0 (0 ≤ x ≤ f64::MAX; NaN fails both), without an
/// early exit so that the loop vectorises.
/// The value test of [`RotorInputs::from_rows`] (finite and ≥ 0: Ω and Q of eq. 9–11),
/// made value by value by whoever writes the rows, and the count of values it saw; see
/// [`RotorInputs::from_rows_checked`]. Checks of disjoint parts combine with
/// [`Self::and`] (order free).
#[derive(Debug, Clone, Copy)]
pub struct RowCheck {
    pub(super) good: u64,
    pub(super) seen: usize,
}

impl Default for RowCheck {
    fn default() -> Self {
        Self { good: 1, seen: 0 }
    }
}

impl RowCheck {
    /// Tests one value (branch-free).
    #[inline(always)]
    pub fn see(&mut self, x: f64) {
        self.good &= u64::from(x >= 0.0) & u64::from(x <= f64::MAX);
        self.seen += 1;
    }

    /// Both checks (of disjoint sets of values).
    pub fn and(self, other: Self) -> Self {
        Self {
            good: self.good & other.good,
            seen: self.seen + other.seen,
        }
    }

    /// Whether exactly `count` values were seen and all passed.
    pub fn passed(&self, count: usize) -> bool {
        self.good == 1 && self.seen == count
    }
}

pub(super) fn all_finite_non_negative(v: &[f64]) -> bool {
    v.chunks(256).all(|c| {
        let mut good = 1u64;
        for &x in c {
            good &= u64::from(x >= 0.0) & u64::from(x <= f64::MAX);
        }
        good == 1
    })
}
