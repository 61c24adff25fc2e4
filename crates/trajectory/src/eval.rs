//! Evaluation and sampling: Taylor expansions of the segment polynomials (three axes at
//! once on lanes), states at a time or on a uniform grid.

use super::*;

/// `FALLING[m][n] = n!/(n − m)!` (0 for n < m): factor of the m-th
/// derivative of xⁿ.
pub(super) const FALLING: [[f64; N_COEFFS]; 5] = {
    let mut f = [[0.0; N_COEFFS]; 5];
    let mut m = 0;
    while m < 5 {
        let mut n = m;
        while n < N_COEFFS {
            let mut v = 1.0;
            let mut k = 0;
            while k < m {
                v *= (n - k) as f64;
                k += 1;
            }
            f[m][n] = v;
            n += 1;
        }
        m += 1;
    }
    f
};

/// Taylor coefficients of order 0..=4 of `Σ c_n xⁿ` about `x`: the value and
/// the first four derivatives divided by m! (repeated synthetic division, Horner).
/// The reference of [`taylor5_x3`], which the evaluation uses.
#[cfg(test)]
pub(super) fn taylor5(c: &[f64; N_COEFFS], x: f64) -> [f64; 5] {
    let mut b = *c;
    let mut d = [0.0; 5];
    for (m, dm) in d.iter_mut().enumerate() {
        for n in (m + 1..N_COEFFS).rev() {
            b[n - 1] += x * b[n];
        }
        *dm = b[m];
    }
    d
}

/// [`taylor5`] of the three axes at once, on four [`F4`] lanes (x, y, z and an idle
/// one): per lane the same multiplications and additions in the same order (no FMA), so
/// `taylor5_x3(c, x)[m][k]` is bit-for-bit `taylor5(&c[k], x)[m]`. Compiled for AVX where
/// the CPU has it ([`sortie_simd::avx`]), the same code either way.
#[inline(always)]
pub(super) fn taylor5_x3(c: &[[f64; N_COEFFS]; 3], x: f64) -> [[f64; 4]; 5] {
    #[cfg(target_arch = "x86_64")]
    {
        if sortie_simd::avx() {
            // SAFETY: the CPU has AVX, checked just above.
            return unsafe { taylor5_x3_avx(c, x) };
        }
    }
    taylor5_x3_lanes(c, x)
}

/// [`taylor5_x3_lanes`] compiled with AVX enabled.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
pub(super) unsafe fn taylor5_x3_avx(c: &[[f64; N_COEFFS]; 3], x: f64) -> [[f64; 4]; 5] {
    taylor5_x3_lanes(c, x)
}

/// The body of [`taylor5_x3`]: repeated synthetic division on lanes.
#[inline(always)]
pub(super) fn taylor5_x3_lanes(c: &[[f64; N_COEFFS]; 3], x: f64) -> [[f64; 4]; 5] {
    let xv = F4::splat(x);
    let mut b: [F4; N_COEFFS] = std::array::from_fn(|n| F4::new([c[0][n], c[1][n], c[2][n], 0.0]));
    let mut d = [[0.0; 4]; 5];
    for (m, dm) in d.iter_mut().enumerate() {
        for n in (m + 1..N_COEFFS).rev() {
            b[n - 1] = b[n - 1] + xv * b[n];
        }
        *dm = b[m].to_array();
    }
    d
}

impl Trajectory {
    /// Builds a trajectory from the derivatives at every waypoint:
    /// `derivs[w][axis] = [p (m), v (m/s), a (m/s²), j (m/s³)]` and the
    /// segment durations (s). Each segment is the unique 7th-degree Hermite
    /// interpolant of its endpoint derivatives (the parameterization of
    /// Richter, Bry & Roy 2013). [`min_snap`] is this with the optimal
    /// derivatives; this constructor is useful to build comparison
    /// trajectories (e.g. to check optimality).
    ///
    /// Errors: fewer than 2 waypoints, length mismatch, non-finite values,
    /// invalid times.
    pub fn from_waypoint_derivatives(
        derivs: &[[[f64; 4]; 3]],
        segment_times_s: &[f64],
    ) -> Result<Trajectory, TrajectoryError> {
        if derivs.len() < 2 {
            return Err(TrajectoryError::TooFewWaypoints {
                count: derivs.len(),
            });
        }
        for (index, d) in derivs.iter().enumerate() {
            if d.iter().flatten().any(|x| !x.is_finite()) {
                return Err(TrajectoryError::NonFiniteWaypoint { index });
            }
        }
        check_times(derivs.len() - 1, segment_times_s)?;
        Ok(Self::from_waypoint_derivatives_unchecked(
            derivs,
            segment_times_s,
        ))
    }

    pub(super) fn from_waypoint_derivatives_unchecked(
        derivs: &[[[f64; 4]; 3]],
        segment_times_s: &[f64],
    ) -> Trajectory {
        let mut segments = Vec::with_capacity(segment_times_s.len());
        let mut knots_s = Vec::with_capacity(segment_times_s.len() + 1);
        let mut t0 = 0.0;
        knots_s.push(t0);
        for (i, &t_s) in segment_times_s.iter().enumerate() {
            let mut coeffs = [[0.0; N_COEFFS]; 3];
            let mut coeffs_end = [[0.0; N_COEFFS]; 3];
            for k in 0..3 {
                let a = derivs[i][k];
                let b = derivs[i + 1][k];
                let d = [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]];
                coeffs[k] = coeffs_from_endpoint_derivs(&d, t_s);
                // Mirrored segment r(u) = q(1 − u): derivatives flip sign with
                // odd order and the ends swap; then (τ − 1)ⁿ = (−u)ⁿ.
                let m = [b[0], -b[1], b[2], -b[3], a[0], -a[1], a[2], -a[3]];
                let r = coeffs_from_endpoint_derivs(&m, t_s);
                for n in 0..N_COEFFS {
                    coeffs_end[k][n] = if n % 2 == 0 { r[n] } else { -r[n] };
                }
            }
            segments.push(Segment {
                duration_s: t_s,
                coeffs,
                coeffs_end,
            });
            t0 += t_s;
            knots_s.push(t0);
        }
        Trajectory { segments, knots_s }
    }

    /// The polynomial segments (durations and normalized-time coefficients).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Segment durations, s.
    pub fn segment_times_s(&self) -> Vec<f64> {
        self.segments.iter().map(|s| s.duration_s).collect()
    }

    /// Times at which the trajectory passes the waypoints (segment
    /// boundaries), s; `len = segments + 1`, first 0, last [`Self::duration`].
    pub fn waypoint_times_s(&self) -> &[f64] {
        &self.knots_s
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        *self.knots_s.last().unwrap_or(&0.0)
    }

    /// Index of the segment containing `t_s` (clamped to `[0, duration]`;
    /// a boundary time belongs to the later segment, the final time to the
    /// last segment).
    pub fn segment_index(&self, t_s: f64) -> usize {
        let n = self.segments.len();
        // First knot strictly greater than t, minus one.
        let k = self.knots_s[1..n].partition_point(|&kt| kt <= t_s);
        k.min(n - 1)
    }

    #[inline(always)]
    fn eval_in_segment(&self, i: usize, t_s: f64) -> State {
        let seg = &self.segments[i];
        let t = seg.duration_s;
        let tau = ((t_s - self.knots_s[i]) / t).clamp(0.0, 1.0);
        let inv_t = 1.0 / t;
        let inv2 = inv_t * inv_t;
        // Factorials of the Taylor coefficients times T^−m.
        let scale = [inv_t, 2.0 * inv2, 6.0 * inv2 * inv_t, 24.0 * inv2 * inv2];
        let mut st = State::default();
        let (cs, x) = if tau <= 0.5 {
            (&seg.coeffs, tau)
        } else {
            (&seg.coeffs_end, tau - 1.0)
        };
        let d = taylor5_x3(cs, x);
        #[allow(clippy::needless_range_loop)]
        for k in 0..3 {
            st.p[k] = d[0][k];
            st.v[k] = d[1][k] * scale[0];
            st.a[k] = d[2][k] * scale[1];
            st.j[k] = d[3][k] * scale[2];
            st.s[k] = d[4][k] * scale[3];
        }
        st
    }

    /// States at `t_k = t0_s + k·dt_s`, `k = 0..n`; see [`Self::eval_times_into`].
    pub fn eval_sequence(&self, t0_s: f64, dt_s: f64, n: usize) -> Vec<State> {
        let mut out = Vec::with_capacity(n);
        self.eval_times_into((0..n).map(|k| t0_s + k as f64 * dt_s), &mut out);
        out
    }

    /// Appends to `out` the states at `times_s`, each clamped to `[0, duration]`
    /// (NaN as 0): the same values as [`Self::eval`] at those times, found by
    /// walking the segments forward while the times increase (a search only when
    /// they go back).
    pub fn eval_times_into(&self, times_s: impl IntoIterator<Item = f64>, out: &mut Vec<State>) {
        let mut seg = None;
        for raw in times_s {
            out.push(self.eval_hinted(raw, &mut seg));
        }
    }

    /// State at `t_s` (clamped to `[0, duration]`, NaN as 0): the same value as
    /// [`Self::eval`], with the segment search started from `seg`, the segment of the
    /// previous call (a forward walk when the time has not gone back; `None`: a
    /// search), which it updates.
    #[inline(always)]
    pub fn eval_hinted(&self, t_s: f64, seg: &mut Option<usize>) -> State {
        let t = if t_s.is_nan() {
            0.0
        } else {
            t_s.clamp(0.0, self.duration())
        };
        let n_seg = self.segments.len();
        // Same segment as `segment_index` (a boundary belongs to the later one).
        let i = match *seg {
            Some(i) if i < n_seg && self.knots_s[i] <= t => {
                let mut i = i;
                while i + 1 < n_seg && self.knots_s[i + 1] <= t {
                    i += 1;
                }
                i
            }
            _ => self.segment_index(t),
        };
        *seg = Some(i);
        self.eval_in_segment(i, t)
    }

    /// State (p, v, a, j, snap) at time `t_s`, clamped to `[0, duration]`.
    /// NaN evaluates as t = 0.
    pub fn eval(&self, t_s: f64) -> State {
        let t = if t_s.is_nan() {
            0.0
        } else {
            t_s.clamp(0.0, self.duration())
        };
        self.eval_in_segment(self.segment_index(t), t)
    }

    /// State evaluated from the left at waypoint boundary `w` (end of segment
    /// `w − 1`) and from the right (start of segment `w`); for inner waypoints
    /// only (`1 ≤ w < segments`). Used to check continuity.
    pub fn eval_at_waypoint_sides(&self, w: usize) -> Option<(State, State)> {
        if w == 0 || w >= self.segments.len() {
            return None;
        }
        let t = self.knots_s[w];
        Some((self.eval_in_segment(w - 1, t), self.eval_in_segment(w, t)))
    }

    /// Sample times for [`Self::sample`]: `k·dt_s` for `k = 0, 1, …` while
    /// `≤ duration`, plus the final time if it is not already (within
    /// `1e-9·dt_s`) the last sample. A non-finite or non-positive `dt_s`
    /// yields just `[0, duration]`.
    pub fn sample_times_s(&self, dt_s: f64) -> Vec<f64> {
        let dur = self.duration();
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return vec![0.0, dur];
        }
        let n = (dur / dt_s + 1e-9).floor() as usize + 1;
        let mut ts: Vec<f64> = (0..n).map(|k| (k as f64 * dt_s).min(dur)).collect();
        if let Some(&last) = ts.last() {
            if dur - last > 1e-9 * dt_s {
                ts.push(dur);
            }
        }
        ts
    }

    /// States at [`Self::sample_times_s`]`(dt_s)`. Walks the segments
    /// monotonically (no search, no allocation beyond the output).
    pub fn sample(&self, dt_s: f64) -> Vec<State> {
        let dur = self.duration();
        let n_seg = self.segments.len();
        let mut out = Vec::new();
        let push = |out: &mut Vec<State>, seg: &mut usize, t: f64| {
            while *seg + 1 < n_seg && self.knots_s[*seg + 1] <= t {
                *seg += 1;
            }
            out.push(self.eval_in_segment(*seg, t));
        };
        let mut seg = 0;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            push(&mut out, &mut seg, 0.0);
            push(&mut out, &mut seg, dur);
            return out;
        }
        let n = (dur / dt_s + 1e-9).floor() as usize + 1;
        out.reserve(n + 1);
        let mut last = 0.0;
        for k in 0..n {
            last = (k as f64 * dt_s).min(dur);
            push(&mut out, &mut seg, last);
        }
        if dur - last > 1e-9 * dt_s {
            push(&mut out, &mut seg, dur);
        }
        out
    }

    /// Snap cost `J = ∫ ‖p⁽⁴⁾(t)‖² dt` (m²/s⁷), the objective of Mellinger &
    /// Kumar (2011), evaluated exactly from the coefficients:
    /// `J = Σ_i T_i⁻⁷ cᵢᵀ Q cᵢ`.
    pub fn snap_cost(&self) -> f64 {
        let q = snap_gram();
        self.segments
            .iter()
            .map(|seg| {
                let mut j = 0.0;
                for c in &seg.coeffs {
                    for k in 4..8 {
                        for l in 4..8 {
                            j += c[k] * q[k][l] * c[l];
                        }
                    }
                }
                j / seg.duration_s.powi(7)
            })
            .sum()
    }

    /// Speed ‖v(t)‖ within segment `i`, m/s.
    pub(super) fn speed_mps(&self, i: usize, t_s: f64) -> f64 {
        norm(self.eval_in_segment(i, t_s).v)
    }

    /// `∫_{a}^{b} ‖v‖ dt` within segment `i` by 8-point Gauss–Legendre.
    pub(super) fn gl_length(&self, i: usize, a_s: f64, b_s: f64) -> f64 {
        let half = 0.5 * (b_s - a_s);
        let mid = 0.5 * (a_s + b_s);
        GL8.iter()
            .map(|&(x, w)| {
                w * (self.speed_mps(i, mid - half * x) + self.speed_mps(i, mid + half * x))
            })
            .sum::<f64>()
            * half
    }

    /// Arc-length table `t ↔ s` with about `n_intervals` sub-intervals in
    /// total (at least one per segment, distributed by duration, always
    /// including the segment boundaries), each integrated with 8-point
    /// Gauss–Legendre quadrature of the speed ‖v(t)‖.
    pub fn arc_length_table(&self, n_intervals: usize) -> ArcLengthTable {
        let dur = self.duration();
        let n_target = n_intervals.max(self.segments.len()) as f64;
        let mut t_s = vec![0.0];
        let mut s_m = vec![0.0];
        let mut seg_of = Vec::new();
        let mut s_acc = 0.0;
        for (i, seg) in self.segments.iter().enumerate() {
            let n_sub = ((n_target * seg.duration_s / dur).round() as usize).max(1);
            let t0 = self.knots_s[i];
            for k in 0..n_sub {
                let a = t0 + seg.duration_s * k as f64 / n_sub as f64;
                let b = if k + 1 == n_sub {
                    self.knots_s[i + 1]
                } else {
                    t0 + seg.duration_s * (k + 1) as f64 / n_sub as f64
                };
                s_acc += self.gl_length(i, a, b);
                t_s.push(b);
                s_m.push(s_acc);
                seg_of.push(i);
            }
        }
        ArcLengthTable {
            t_s,
            s_m,
            seg_of_interval: seg_of,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_lanes_equal_the_scalar_taylor_expansion_bit_for_bit() {
        // Coefficients of mixed signs and magnitudes, at points across [−1, 1].
        let mut c = [[0.0; N_COEFFS]; 3];
        for (k, ck) in c.iter_mut().enumerate() {
            for (n, cn) in ck.iter_mut().enumerate() {
                let i = (k * N_COEFFS + n) as f64;
                *cn = (i * 0.7310585786).sin() * 10f64.powi((n as i32 % 5) - 2);
            }
        }
        for i in 0..=200 {
            let x = -1.0 + i as f64 / 100.0 + 1e-7 * (i as f64).cos();
            let lanes = taylor5_x3(&c, x);
            for (k, ck) in c.iter().enumerate() {
                let d = taylor5(ck, x);
                for m in 0..5 {
                    assert_eq!(
                        lanes[m][k].to_bits(),
                        d[m].to_bits(),
                        "x {x}, axis {k}, m {m}"
                    );
                }
            }
        }
    }
}
