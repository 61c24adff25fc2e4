//! Stage 1 of the check: the flight plan (rest-to-rest minimum-snap moves and hovers) and
//! its states sampled at t_k = k·Δt.

use rayon::prelude::*;
use sortie_energy::ParamError;

use super::{CheckError, CHUNK, MAX_PLAN_DURATION_S, MAX_PLAN_SAMPLES};
use crate::mission::Mission;
use crate::vehicle::LoadError;
use sortie_dynamics::flatness::{v3, Vec3};
use sortie_trajectory::{
    allocate_times_along_move, fit_to_limits_trajectory, FitOptions, State, Trajectory,
    TrajectoryError,
};

/// One piece of the flight plan.
#[derive(Debug, Clone)]
enum Piece {
    /// A rest-to-rest minimum-snap trajectory.
    Move(Trajectory),
    /// Hover at a point.
    Hold([f64; 3], f64),
}

impl Piece {
    fn duration_s(&self) -> f64 {
        match self {
            Piece::Move(t) => t.duration(),
            Piece::Hold(_, d) => *d,
        }
    }
}

/// Splits every leg longer than twice `max(SUBDIVIDE_MIN_M, v·SUBDIVIDE_S)` into three or
/// more equal straight sub-segments of at most that length, so that the minimum-snap
/// polynomial can cruise along it at nearly constant speed (a single rest-to-rest
/// 7th-degree segment peaks at 35/16 of its mean speed, so it would fly a long leg at less
/// than half the cruise speed; the longer the pieces, the further a ramp's disturbance
/// carries along the leg: see [`RAMP_ACCEL_FRACTION`]). Shorter legs stay whole, so a curve
/// given as short legs (`missions/figure8.toml`) keeps its smooth shape; a leg's plan
/// therefore steps where its length or speed crosses the threshold.
/// Returns the points, each sub-segment's speed, and the leg (of `wp`) each sub-segment
/// belongs to.
fn subdivide(wp: &[[f64; 3]], speeds: &[f64]) -> (Vec<[f64; 3]>, Vec<f64>, Vec<usize>) {
    let mut w = vec![wp[0]];
    let mut v = Vec::new();
    let mut legs = Vec::new();
    for (i, (leg, &speed)) in wp.windows(2).zip(speeds).enumerate() {
        let d = v3::norm(v3::sub(leg[1], leg[0]));
        let max_len = SUBDIVIDE_MIN_M.max(speed * SUBDIVIDE_S);
        let parts = if d <= 2.0 * max_len {
            1
        } else {
            ((d / max_len).ceil() as usize).clamp(1, 10_000)
        };
        for p in 1..=parts {
            let f = p as f64 / parts as f64;
            w.push(if p == parts {
                leg[1]
            } else {
                std::array::from_fn(|k| leg[0][k] + f * (leg[1][k] - leg[0][k]))
            });
            v.push(speed);
            legs.push(i);
        }
    }
    (w, v, legs)
}

/// Cruise time of the longest piece `subdivide` cuts a leg into \[s\] (a leg of up to two
/// such pieces stays whole; 2 s until the measurement of [`RAMP_ACCEL_FRACTION`]).
pub const SUBDIVIDE_S: f64 = 1.0;

/// Floor of the piece length `subdivide` cuts to \[m\] (cut pieces are at least ⅔ of
/// it): low enough that a slow leg (a climb or descent at an autopilot's 1.5–2.5 m/s) is
/// cut into pieces of about a second too — with 10 m, a 40 m climb at 2.5 m/s was four
/// 4 s pieces and nearly stopped half-way.
pub const SUBDIVIDE_MIN_M: f64 = 1.0;

/// The moves' initial times are those of trapezoids at this fraction of the planning
/// acceleration: 16/35, the mean acceleration of a 7th-degree rest-to-speed ramp whose
/// peak is the planning acceleration (a polynomial piece cannot follow the trapezoid's
/// corner at full acceleration).
///
/// Why: timed by trapezoids at the full acceleration (a 0.5 s ramp at 2 m/s and
/// 3.8 m/s²), the first piece of a move overshot (3.4 m/s on the first 3.75 m of a 2 m/s
/// climb), the disturbance carried from knot to knot along the whole leg, and the fit to
/// the limits slowed the whole move until its overshoot met the limit. Measured with
/// `sortie check` on `quad-4s2p` (a 30 m climb at 2 m/s, 200 m at 8 m/s, a 30 m descent
/// at 1.5 m/s; trapezoids 15.5, 27.1 and 20.4 s): with 2 s pieces and full-acceleration
/// timing 20.3, 29.3, 25.9 s (the climb's speed 1.27–1.98 m/s over its middle); with
/// 1 s pieces and this fraction 17.3, 28.8, 22.6 s (1.91–1.99 m/s). The 1.5 km legs of
/// `windy-out-and-back` at 10 m/s: 337.8 → 335.2 s.
pub const RAMP_ACCEL_FRACTION: f64 = 16.0 / 35.0;

/// One piece of a [`Plan`] (see [`Plan::pieces`]).
#[derive(Debug, Clone, Copy)]
pub enum PlanPiece<'a> {
    /// A rest-to-rest minimum-snap move.
    Move(&'a Trajectory),
    /// A hover at `position_m` for `duration_s`.
    Hold {
        /// Where \[m\].
        position_m: [f64; 3],
        /// How long \[s\].
        duration_s: f64,
    },
}

/// The flight plan: minimum-snap moves between rest points, with hovers at the stops and
/// at the end.
#[derive(Debug, Clone)]
pub struct Plan {
    pieces: Vec<Piece>,
    /// For each move, in order: the mission leg of each of its trajectory's segments.
    move_legs: Vec<Vec<usize>>,
    starts_s: Vec<f64>,
    duration_s: f64,
}

impl Plan {
    /// Builds the plan of `mission` with speed limits per leg and the planning
    /// acceleration `accel_mps2`.
    pub fn build(mission: &Mission, accel_mps2: f64) -> Result<Self, TrajectoryError> {
        let wp = &mission.file.waypoints;
        // (start, end, hold at end) per rest-to-rest move.
        let mut spans = Vec::new();
        let mut start = 0usize;
        for (idx, hold) in mission.rest_points() {
            spans.push((start, idx, hold));
            start = idx;
        }
        // The moves are independent: fitted in parallel, kept in order.
        let moves: Vec<Option<(Trajectory, Vec<usize>)>> = spans
            .par_iter()
            .map(|&(start, idx, _)| {
                if idx <= start {
                    return Ok(None);
                }
                let (w, v, legs) = subdivide(&wp[start..=idx], &mission.leg_speeds_mps[start..idx]);
                let t0 = allocate_times_along_move(&w, &v, RAMP_ACCEL_FRACTION * accel_mps2)?;
                // The trajectory alone: its limit ratio is not used here.
                let (traj, _) =
                    fit_to_limits_trajectory(&w, &t0, &v, accel_mps2, &FitOptions::default())?;
                Ok(Some((traj, legs.iter().map(|l| start + l).collect())))
            })
            .collect::<Result<_, TrajectoryError>>()?;
        let mut pieces = Vec::new();
        let mut move_legs = Vec::new();
        for (&(_, idx, hold), mv) in spans.iter().zip(moves) {
            if let Some((t, legs)) = mv {
                pieces.push(Piece::Move(t));
                move_legs.push(legs);
            }
            if hold > 0.0 {
                pieces.push(Piece::Hold(wp[idx], hold));
            }
        }
        let mut starts_s = Vec::with_capacity(pieces.len());
        let mut t = 0.0;
        for p in &pieces {
            starts_s.push(t);
            t += p.duration_s();
        }
        Ok(Self {
            pieces,
            move_legs,
            starts_s,
            duration_s: t,
        })
    }

    /// For each rest-to-rest move, in flight order: the mission leg (index into the
    /// mission's legs) of each segment of its trajectory.
    pub fn move_legs(&self) -> &[Vec<usize>] {
        &self.move_legs
    }

    /// Total duration \[s\].
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// State at `t_s` (clamped to the plan).
    pub fn eval(&self, t_s: f64) -> State {
        let i = self
            .starts_s
            .partition_point(|&s| s <= t_s)
            .saturating_sub(1)
            .min(self.pieces.len().saturating_sub(1));
        match self.pieces.get(i) {
            Some(Piece::Move(traj)) => traj.eval(t_s - self.starts_s[i]),
            Some(Piece::Hold(p, _)) => State {
                p: *p,
                ..State::default()
            },
            None => State::default(),
        }
    }

    /// The plan's pieces in flight order, for callers that re-time its path (the speed
    /// profile optimizer): each rest-to-rest move and each hover.
    pub fn pieces(&self) -> Vec<PlanPiece<'_>> {
        self.pieces
            .iter()
            .map(|p| match p {
                Piece::Move(t) => PlanPiece::Move(t),
                Piece::Hold(pos, d) => PlanPiece::Hold {
                    position_m: *pos,
                    duration_s: *d,
                },
            })
            .collect()
    }

    /// States at t_k = k·`dt_s`, k = `k0`..`k0 + n` (the same values as [`Self::eval`]
    /// at those times), walking the pieces forward instead of searching per sample.
    pub fn states(&self, dt_s: f64, k0: usize, n: usize) -> Vec<State> {
        let mut out = Vec::with_capacity(n);
        let mut k = k0;
        let end = k0 + n;
        while k < end {
            let t = k as f64 * dt_s;
            let i = self
                .starts_s
                .partition_point(|&s| s <= t)
                .saturating_sub(1)
                .min(self.pieces.len().saturating_sub(1));
            // Samples of this piece: up to the next piece's start (exclusive).
            let mut m = k + 1;
            if let Some(&next) = self.starts_s.get(i + 1) {
                while m < end && ((m as f64) * dt_s) < next {
                    m += 1;
                }
            } else {
                m = end;
            }
            match self.pieces.get(i) {
                Some(Piece::Move(traj)) => {
                    let s0 = self.starts_s[i];
                    // t_k − s0 exactly as `eval` computes it.
                    traj.eval_times_into((k..m).map(|j| j as f64 * dt_s - s0), &mut out);
                }
                Some(Piece::Hold(p, _)) => out.extend((k..m).map(|_| State {
                    p: *p,
                    ..State::default()
                })),
                None => out.extend((k..m).map(|_| State::default())),
            }
            k = m;
        }
        out
    }

    /// State at t_k = k·`dt_s` (the value of [`Self::states`] for that k), with the
    /// piece and segment searches started from `hint`, the position of the previous
    /// call (for increasing k a forward walk), which it updates.
    #[inline(always)]
    pub fn state_at_step(&self, dt_s: f64, k: usize, hint: &mut StepHint) -> State {
        if self.pieces.is_empty() {
            return State::default();
        }
        let t = k as f64 * dt_s;
        let last = self.pieces.len() - 1;
        // The piece `partition_point(|&s| s <= t) − 1` (clamped) finds.
        let i = match hint.piece {
            Some(i) if i <= last && self.starts_s[i] <= t => {
                let mut i = i;
                while i < last && self.starts_s[i + 1] <= t {
                    i += 1;
                }
                i
            }
            _ => self
                .starts_s
                .partition_point(|&s| s <= t)
                .saturating_sub(1)
                .min(last),
        };
        if hint.piece != Some(i) {
            hint.piece = Some(i);
            hint.segment = None;
        }
        match self.pieces.get(i) {
            // t_k − s0 exactly as `eval` computes it.
            Some(Piece::Move(traj)) => traj.eval_hinted(t - self.starts_s[i], &mut hint.segment),
            Some(Piece::Hold(p, _)) => State {
                p: *p,
                ..State::default()
            },
            None => State::default(),
        }
    }

    /// Writes the states at t_k = k·`dt_s`, k = `k0`..`k0 + out.len()`, into `out` (the
    /// values of [`Self::state_at_step`]; every element is overwritten), walking the pieces
    /// forward. Compiled for AVX when the CPU has it (the three axes' polynomials on
    /// packed lanes; no FMA, so the same bits).
    pub fn states_into(&self, dt_s: f64, k0: usize, out: &mut [State]) {
        #[cfg(target_arch = "x86_64")]
        {
            if sortie_simd::avx() {
                // SAFETY: the CPU has AVX, checked just above.
                return unsafe { self.states_into_avx(dt_s, k0, out) };
            }
        }
        self.states_into_lanes(dt_s, k0, out);
    }

    /// [`Self::states_into_lanes`] compiled with AVX enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn states_into_avx(&self, dt_s: f64, k0: usize, out: &mut [State]) {
        self.states_into_lanes(dt_s, k0, out);
    }

    #[inline(always)]
    fn states_into_lanes(&self, dt_s: f64, k0: usize, out: &mut [State]) {
        let mut hint = StepHint::default();
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.state_at_step(dt_s, k0 + i, &mut hint);
        }
    }

    /// Number of steps of Δt = `dt_s` covering the plan: t_k = k·Δt, k = 0..n−1, the
    /// last one at or just before the end.
    pub fn steps(&self, dt_s: f64) -> usize {
        (self.duration_s / dt_s + 1e-9).floor() as usize + 1
    }
}

/// Where [`Plan::state_at_step`] found the previous step: a start for the next search.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepHint {
    piece: Option<usize>,
    segment: Option<usize>,
}

/// Fills `states` with the plan's states at t_k = k·`dt_s`, k = 0..`len`, in place: tasks
/// of [`CHUNK`] samples, each walking the pieces forward from its first sample's. The
/// vector keeps its allocation from one call to the next (a [`super::CheckWorkspace`]'s).
pub(super) fn fill_states(plan: &Plan, dt_s: f64, len: usize, states: &mut Vec<State>) {
    states.resize(len, State::default());
    states
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, out)| plan.states_into(dt_s, c * CHUNK, out));
}

/// The path length of the plan's samples 0..`n`: the sum, in order, of the distances
/// between consecutive positions (the same operations as over a position column),
/// computed a chunk at a time.
pub(super) fn path_length(plan: &Plan, dt: f64, n: usize) -> f64 {
    let mut buf = vec![State::default(); CHUNK];
    let mut total = 0.0;
    let mut prev: Option<Vec3> = None;
    let mut k0 = 0;
    while k0 < n {
        let m = CHUNK.min(n - k0);
        let buf = &mut buf[..m];
        plan.states_into(dt, k0, buf);
        for st in buf.iter() {
            let p = st.p;
            if let Some(q) = prev {
                total += v3::norm(v3::sub(p, q));
            }
            prev = Some(p);
        }
        k0 += m;
    }
    total
}

/// Refuses a plan beyond [`MAX_PLAN_DURATION_S`] or [`MAX_PLAN_SAMPLES`], naming the
/// mission file.
pub(super) fn check_plan_size(mission: &Mission, duration_s: f64) -> Result<(), CheckError> {
    let samples = duration_s / mission.dt_s;
    let why = if duration_s > MAX_PLAN_DURATION_S {
        format!(
            "the plan lasts {duration_s:.0} s, beyond the limit of {MAX_PLAN_DURATION_S:.0} s \
             (48 h)"
        )
    } else if samples >= MAX_PLAN_SAMPLES as f64 {
        format!(
            "the plan has {samples:.0} samples at dt_s = {} s, beyond the limit of \
             {MAX_PLAN_SAMPLES} samples",
            mission.dt_s
        )
    } else {
        return Ok(());
    };
    // The hover at the end, when it makes most of the plan; else the legs and stops.
    let field = if 2.0 * mission.file.hover_s >= duration_s {
        "hover_s"
    } else {
        "waypoints"
    };
    Err(LoadError::param(&mission.path, ParamError::new(field, why)).into())
}
