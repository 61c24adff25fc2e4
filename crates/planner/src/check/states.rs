//! Stage 2 of the check: what is read straight off the sampled states — the yaw ψ, ψ̇, ψ̈
//! of each sample ([`YawGen`]) and the series t_k, position, speed and acceleration
//! ([`write_series`]).

use super::YAW_MIN_SPEED_MPS;
use crate::mission::{Mission, YawMode};
use sortie_dynamics::flatness::{v3, Vec3};
use sortie_trajectory::State;

/// Yaw ψ, ψ̇, ψ̈ sample by sample from any sample on (so that each task of the chain
/// makes its own): constant, or along the horizontal velocity, holding the last
/// heading below [`YAW_MIN_SPEED_MPS`] (before the first such heading, the first one).
#[derive(Debug, Clone, Copy)]
pub(super) struct YawGen {
    along: bool,
    psi0: f64,
    hold: f64,
}

impl YawGen {
    #[inline]
    fn h2(s: &State) -> f64 {
        s.v[0] * s.v[0] + s.v[1] * s.v[1]
    }

    /// The generator for samples `k0..` of `states`: the heading held at `k0` is that
    /// of the last sample before it fast enough to have one, else of the first.
    pub(super) fn starting_at(mission: &Mission, states: &[State], k0: usize) -> Self {
        let psi0 = mission.file.yaw_deg.to_radians();
        let along = mission.file.yaw == YawMode::AlongVelocity;
        let vmin2 = YAW_MIN_SPEED_MPS * YAW_MIN_SPEED_MPS;
        let heading = |s: &State| s.v[1].atan2(s.v[0]);
        let hold = if along {
            states[..k0]
                .iter()
                .rev()
                .find(|s| Self::h2(s) >= vmin2)
                .or_else(|| states[k0..].iter().find(|s| Self::h2(s) >= vmin2))
                .map_or(psi0, heading)
        } else {
            psi0
        };
        Self { along, psi0, hold }
    }

    /// ψ, ψ̇, ψ̈ of the next sample `s`.
    #[inline]
    pub(super) fn next(&mut self, s: &State) -> [f64; 3] {
        if !self.along {
            return [self.psi0, 0.0, 0.0];
        }
        let q = Self::h2(s);
        if q < YAW_MIN_SPEED_MPS * YAW_MIN_SPEED_MPS {
            return [self.hold, 0.0, 0.0];
        }
        let (vx, vy, ax, ay, jx, jy) = (s.v[0], s.v[1], s.a[0], s.a[1], s.j[0], s.j[1]);
        let psi = heading(vy, vx);
        let num = vx * ay - vy * ax;
        let dnum = vx * jy - vy * jx;
        let dq = 2.0 * (vx * ax + vy * ay);
        self.hold = psi;
        [psi, num / q, (dnum * q - num * dq) / (q * q)]
    }
}

/// `vy.atan2(vx)` without the library call on the axes, where IEEE 754 (and libm)
/// fix the value: atan2(±0, x > 0) = ±0 and atan2(±0, x < 0) = ±π (legs along the
/// x axis, as most shipped missions fly).
#[inline(always)]
fn heading(vy: f64, vx: f64) -> f64 {
    if vy == 0.0 && vx != 0.0 && vx.is_finite() {
        if vx > 0.0 {
            vy
        } else {
            std::f64::consts::PI.copysign(vy)
        }
    } else {
        vy.atan2(vx)
    }
}

/// Whether two samples have the same derivatives v, a, j, snap (the chain's inputs
/// besides yaw; position does not enter it).
#[inline]
pub(super) fn same_dynamics(a: &State, b: &State) -> bool {
    a.v == b.v && a.a == b.a && a.j == b.j && a.s == b.s
}

/// One task's share (samples `k0..k0 + t_s.len()`) of the series of the states.
pub(super) struct SeriesCols<'a> {
    /// t_k [s].
    pub(super) t_s: &'a mut [f64],
    /// Position [m].
    pub(super) position_m: &'a mut [Vec3],
    /// ‖v‖ [m/s].
    pub(super) speed_mps: &'a mut [f64],
    /// ‖a‖ [m/s²].
    pub(super) accel_mps2: &'a mut [f64],
}

/// Writes t_k = k·`dt`, the position, ‖v‖ and ‖a‖ of samples `k0..` of `states` into
/// `cols` (every element of its share).
pub(super) fn write_series(states: &[State], k0: usize, dt: f64, cols: SeriesCols<'_>) {
    let SeriesCols {
        t_s,
        position_m,
        speed_mps,
        accel_mps2,
    } = cols;
    for (j, st) in states[k0..k0 + t_s.len()].iter().enumerate() {
        t_s[j] = (k0 + j) as f64 * dt;
        position_m[j] = st.p;
        speed_mps[j] = v3::norm(st.v);
        accel_mps2[j] = v3::norm(st.a);
    }
}

#[cfg(test)]
mod tests {
    use super::heading;

    #[test]
    fn heading_equals_atan2_bit_for_bit() {
        let xs = [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            0.3,
            -0.3,
            12.0,
            -12.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for &vy in &xs {
            for &vx in &xs {
                let (a, b) = (heading(vy, vx), vy.atan2(vx));
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "atan2({vy}, {vx}): {a} vs {b}"
                );
            }
        }
    }
}
