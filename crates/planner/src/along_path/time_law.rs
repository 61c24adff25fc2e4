//! A profile's time law s(t) per move, and its smoothing (module docs of [`super`], steps
//! 1 and 2).

use super::*;

/// Half-width r (samples) of each of the four moving averages (width 2r+1) for a kernel
/// support of about `smoothing_s`.
pub(super) fn smoothing_half(smoothing_s: f64, dt_s: f64) -> usize {
    ((smoothing_s / (4.0 * dt_s) - 1.0) / 2.0).round().max(0.0) as usize
}

/// The time law s(t) of a profile with constant s̈ per interval, on one move.
pub(super) struct TimeLaw {
    pub(super) s: Vec<f64>,
    pub(super) v: Vec<f64>,
    pub(super) a: Vec<f64>,
    pub(super) t: Vec<f64>,
}

impl TimeLaw {
    pub(super) fn new(s: &[f64], b: &[f64], first: usize) -> Result<Self, ProfileError> {
        let n = s.len();
        let v: Vec<f64> = b.iter().map(|x| x.max(0.0).sqrt()).collect();
        let mut t = vec![0.0];
        let mut a = Vec::with_capacity(n - 1);
        for k in 0..n - 1 {
            let ds = s[k + 1] - s[k];
            let vs = v[k] + v[k + 1];
            if vs <= 0.0 {
                return Err(ProfileError::Stationary {
                    interval: first + k,
                });
            }
            a.push((v[k + 1] * v[k + 1] - v[k] * v[k]) / (2.0 * ds));
            t.push(t[k] + 2.0 * ds / vs);
        }
        Ok(Self {
            s: s.to_vec(),
            v,
            a,
            t,
        })
    }

    pub(super) fn at(&self, t: f64) -> f64 {
        let n = self.t.len();
        if t <= 0.0 {
            return 0.0;
        }
        if t >= self.t[n - 1] {
            return self.s[n - 1];
        }
        let k = self.t.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
        let tau = t - self.t[k];
        (self.s[k] + self.v[k] * tau + 0.5 * self.a[k] * tau * tau).clamp(self.s[k], self.s[k + 1])
    }

    /// s at steps of `dt` from rest (s = 0) to rest (s = L), smoothed by four moving
    /// averages of half-width `r`: `ceil(T/dt) + 8r + 1` values, first 0, last L.
    pub(super) fn smoothed(&self, dt: f64, r: usize, len: f64) -> Vec<f64> {
        let total = self.t[self.t.len() - 1];
        let n_t = (total / dt - 1e-9).ceil().max(1.0) as usize;
        let pad = 4 * r;
        let m = n_t + 2 * pad + 1;
        let mut x: Vec<f64> = (0..m)
            .map(|i| self.at((i as f64 - pad as f64) * dt))
            .collect();
        if r > 0 {
            let w = 2 * r + 1;
            let mut y = vec![0.0; m];
            for _ in 0..4 {
                // Centred moving average with constant extension at both ends.
                let get = |i: isize| x[i.clamp(0, m as isize - 1) as usize];
                let mut acc: f64 = (-(r as isize)..=r as isize).map(get).sum();
                for (i, yi) in y.iter_mut().enumerate() {
                    *yi = acc / w as f64;
                    let i = i as isize;
                    acc += get(i + r as isize + 1) - get(i - r as isize);
                }
                std::mem::swap(&mut x, &mut y);
            }
        }
        x[0] = 0.0;
        x[m - 1] = len;
        for v in x.iter_mut() {
            *v = v.clamp(0.0, len);
        }
        x
    }
}
