//! What a run shows while it steps: [`Observer`], [`StepRecord`], [`BlockRecord`], and the
//! recording observers [`Trace`] and [`ScalarTrace`].

use super::*;

/// What an observer sees of step k: the state the step starts from (its ESCs see
/// `state.v_b` = V_B,k), the loads it draws, and each branch.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord<'a> {
    /// Step index k.
    pub k: u64,
    /// t_k = k·Δt \[s\].
    pub t_s: f64,
    /// Index of the input row used (k modulo the lap length).
    pub input_row: usize,
    /// Battery state at step k.
    pub state: &'a BatteryState,
    /// Totals drawn in step k.
    pub loads: &'a StepLoads,
    /// Per-branch values (empty unless the observer asks for them).
    pub branches: &'a [Branch],
}

/// Receives every step of a run. `()` is the no-op observer of summary-only runs.
pub trait Observer {
    /// Whether [`StepRecord::branches`] should be filled.
    const WANTS_BRANCHES: bool;
    /// Whether the run also hands the steps over in blocks ([`Observer::block`]).
    const BLOCKS: bool = false;
    /// Called once per step, before the battery advances.
    fn step(&mut self, rec: &StepRecord<'_>);
    /// Called with consecutive blocks of steps (at most 32 each, in order, together
    /// covering every step of the run exactly once) when [`Observer::BLOCKS`] is set:
    /// the scalar values [`Observer::step`] sees, in columns. The run buffers them for
    /// its sums anyway, so a recorder that copies blocks keeps its stores out of the
    /// step loop's dependency chain.
    #[inline(always)]
    fn block(&mut self, _rec: &BlockRecord<'_>) {}
}

/// Steps `k0..k0 + len` of a run in columns, as [`Observer::block`] sees them: the same
/// values as the [`StepRecord`]s of these steps (state at step k before the battery
/// advances, loads drawn in step k).
#[derive(Debug, Clone, Copy)]
pub struct BlockRecord<'a> {
    /// Index of the block's first step.
    pub k0: u64,
    /// Δt \[s\]: t_k = k·Δt.
    pub dt_s: f64,
    /// Input row of each step.
    pub input_row: &'a [usize],
    /// SoC_k.
    pub soc: &'a [f64],
    /// V_B,k \[V\].
    pub v_b: &'a [f64],
    /// I_B,k \[A\], eq. (15).
    pub i_b: &'a [f64],
    /// V_OC(SoC_k) \[V\].
    pub v_oc: &'a [f64],
    /// V_S,k \[V\].
    pub v_s: &'a [f64],
    /// V_L,k \[V\].
    pub v_l: &'a [f64],
    /// Σ I_EPS,k \[A\].
    pub i_eps_total: &'a [f64],
    /// Whether step k saturated.
    pub saturated: &'a [bool],
}

impl BlockRecord<'_> {
    /// Steps in the block.
    pub fn len(&self) -> usize {
        self.v_b.len()
    }
    /// Whether the block has no step (never the case for a block a run hands over).
    pub fn is_empty(&self) -> bool {
        self.v_b.is_empty()
    }
}

impl Observer for () {
    const WANTS_BRANCHES: bool = false;
    #[inline(always)]
    fn step(&mut self, _: &StepRecord<'_>) {}
}

/// A per-step trace in columns, as `simulate` writes it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// t_k \[s\].
    pub t_s: Vec<f64>,
    /// Input row of each step.
    pub input_row: Vec<usize>,
    /// SoC_k.
    pub soc: Vec<f64>,
    /// V_B,k \[V\].
    pub v_b: Vec<f64>,
    /// I_B,k \[A\].
    pub i_b: Vec<f64>,
    /// V_OC(SoC_k) \[V\].
    pub v_oc: Vec<f64>,
    /// V_S,k \[V\].
    pub v_s: Vec<f64>,
    /// V_L,k \[V\].
    pub v_l: Vec<f64>,
    /// Σ I_EPS,k \[A\].
    pub i_eps_total: Vec<f64>,
    /// Duty per rotor, `duty[i][k]`.
    pub duty: Vec<Vec<f64>>,
    /// Branch current per rotor, `i_eps[i][k]` \[A\].
    pub i_eps: Vec<Vec<f64>>,
    /// Whether step k saturated.
    pub saturated: Vec<bool>,
}

impl Trace {
    /// An empty trace for `rotors` branches with room for `capacity` steps.
    pub fn with_capacity(rotors: usize, capacity: usize) -> Self {
        let col = || Vec::with_capacity(capacity);
        Self {
            t_s: col(),
            input_row: Vec::with_capacity(capacity),
            soc: col(),
            v_b: col(),
            i_b: col(),
            v_oc: col(),
            v_s: col(),
            v_l: col(),
            i_eps_total: col(),
            duty: (0..rotors).map(|_| col()).collect(),
            i_eps: (0..rotors).map(|_| col()).collect(),
            saturated: Vec::with_capacity(capacity),
        }
    }
    /// Number of steps recorded.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }
    /// Whether no step was recorded.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The battery state step `k` started from, as recorded: SoC_k, V_S,k, V_L,k, V_B,k,
    /// V_OC,k, and I_B,k−1 = `i_b[k − 1]` (0 at k = 0: a run that starts at rest). A run
    /// resumed from it ([`RunOptions::resume`]) over the rows from step k on steps
    /// exactly as this run did from k (for a trace of a resumed run, step 0's I_B,k−1
    /// is the resumed state's, which the trace does not hold). `None` beyond the trace.
    pub fn state_at(&self, k: usize) -> Option<BatteryState> {
        let at = |c: &[f64]| c.get(k).copied();
        Some(BatteryState {
            soc: at(&self.soc)?,
            v_s: at(&self.v_s)?,
            v_l: at(&self.v_l)?,
            v_b: at(&self.v_b)?,
            v_oc: at(&self.v_oc)?,
            i_prev: match k {
                0 => 0.0,
                _ => *self.i_b.get(k - 1)?,
            },
        })
    }
}

impl Trace {
    /// Appends one step's scalar columns (everything but the per-branch `duty`, `i_eps`).
    #[inline(always)]
    pub(super) fn push_scalars(&mut self, r: &StepRecord<'_>) {
        self.t_s.push(r.t_s);
        self.input_row.push(r.input_row);
        self.soc.push(r.state.soc);
        self.v_b.push(r.state.v_b);
        self.i_b.push(r.loads.i_b);
        self.v_oc.push(r.state.v_oc);
        self.v_s.push(r.state.v_s);
        self.v_l.push(r.state.v_l);
        self.i_eps_total.push(r.loads.i_eps);
        self.saturated.push(r.loads.saturated);
    }
}

impl Observer for Trace {
    const WANTS_BRANCHES: bool = true;
    fn step(&mut self, r: &StepRecord<'_>) {
        self.push_scalars(r);
        if self.duty.len() < r.branches.len() {
            self.duty.resize_with(r.branches.len(), Vec::new);
            self.i_eps.resize_with(r.branches.len(), Vec::new);
        }
        for ((b, d), e) in r.branches.iter().zip(&mut self.duty).zip(&mut self.i_eps) {
            d.push(b.duty);
            e.push(b.i_eps_a);
        }
    }
}

/// Records a [`Trace`] without its per-branch columns (`duty`, `i_eps`), which
/// [`Trace::fill_branches`] computes afterwards from the recorded V_B,k and the inputs,
/// in parallel and with the same values: the step loop then neither evaluates the
/// branches (eq. 5–14 per rotor) nor writes them. The scalar columns are copied from
/// the run's 32-step blocks ([`Observer::block`]), not pushed step by step: the same
/// values, t_k = k·Δt computed as the step loop computes it.
#[derive(Debug)]
pub struct ScalarTrace<'a>(pub &'a mut Trace);

impl Observer for ScalarTrace<'_> {
    const WANTS_BRANCHES: bool = false;
    const BLOCKS: bool = true;
    #[inline(always)]
    fn step(&mut self, _: &StepRecord<'_>) {}
    #[inline(always)]
    fn block(&mut self, b: &BlockRecord<'_>) {
        self.0.push_block(b);
    }
}

impl Trace {
    /// Appends a block's scalar columns (everything but `duty`, `i_eps`).
    pub(super) fn push_block(&mut self, b: &BlockRecord<'_>) {
        let dt = b.dt_s;
        self.t_s
            .extend((b.k0..b.k0 + b.len() as u64).map(|k| k as f64 * dt));
        self.input_row.extend_from_slice(b.input_row);
        self.soc.extend_from_slice(b.soc);
        self.v_b.extend_from_slice(b.v_b);
        self.i_b.extend_from_slice(b.i_b);
        self.v_oc.extend_from_slice(b.v_oc);
        self.v_s.extend_from_slice(b.v_s);
        self.v_l.extend_from_slice(b.v_l);
        self.i_eps_total.extend_from_slice(b.i_eps_total);
        self.saturated.extend_from_slice(b.saturated);
    }
}

impl Trace {
    /// Fills `duty` and `i_eps` (one column per rotor) from the recorded `v_b` and
    /// `input_row` of a run of `pt` over `inputs` recorded with [`ScalarTrace`]: the
    /// values [`Powertrain::branches`] gives the step loop (eq. 5–14 at V_B,k), one
    /// rotor per rayon task.
    pub fn fill_branches(&mut self, pt: &Powertrain, inputs: &RotorInputs) {
        (self.duty, self.i_eps) = self.branch_columns(pt, inputs);
    }

    /// The columns [`Self::fill_branches`] stores, `(duty, i_eps)`, without touching
    /// the trace (so that a caller can compute them while it reads other columns): the
    /// [`crate::esc::Esc::branch`] arithmetic of the step loop (eq. 10–13) on the same
    /// operands, with 1/V_B computed once per step for all rotors (in parallel) and each
    /// rotor's Ω and Q read by index from the rows, one rotor per rayon task.
    pub fn branch_columns(
        &self,
        pt: &Powertrain,
        inputs: &RotorInputs,
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let r = inputs.rotors();
        let (v_b, rows) = (&self.v_b, &self.input_row);
        let n = v_b.len().min(rows.len());
        let inv: Vec<f64> = v_b[..n]
            .par_iter()
            .with_min_len(4096)
            .map(|&v| 1.0 / v)
            .collect();
        let (om, tq) = (&inputs.omega_rad_s[..], &inputs.torque_nm[..]);
        let cols: Vec<(Vec<f64>, Vec<f64>)> = (0..r)
            .into_par_iter()
            .map(|i| {
                let mut duty = vec![0.0; n];
                let mut i_eps = vec![0.0; n];
                for ((((d, e), &v), &iv), &row) in duty
                    .iter_mut()
                    .zip(i_eps.iter_mut())
                    .zip(&v_b[..n])
                    .zip(&inv)
                    .zip(&rows[..n])
                {
                    let j = row * r + i;
                    let b = pt.esc.branch(&pt.motor, om[j], tq[j], v, iv);
                    *d = b.duty;
                    *e = b.i_eps_a;
                }
                (duty, i_eps)
            })
            .collect();
        cols.into_iter().unzip()
    }
}
