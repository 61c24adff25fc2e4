//! The body drag area from the attitude in flight (issue #18, item 4): what a replay
//! cannot see and a pre-flight check needs.
//!
//! # Why not from the charge
//! A replay takes the logged attitude: the rotors are tilted as the vehicle was, so the
//! power that pushes the body through the air is in the replay whatever the file's drag
//! area says (on the Matrice 100 flights the replay's charge fit left it at its bound,
//! ± 0.16 m²). A pre-flight check has no attitude to read: flatness tilts the thrust
//! against the modelled drag −½ρ·C_dA·|v_a|·v_a (docs/planner.md, "Differential
//! flatness"; `sortie_dynamics::flatness::DragModel::Quadratic`), and with too small a drag
//! area it flies level at the wrong tilt and misses the parasitic power — on those
//! flights ≈ 5 % of the charge at 8–12 m/s.
//!
//! # How
//! In flight the thrust direction is the body z axis b (the logged attitude) and the
//! horizontal force balance per unit mass is
//! a_h = τ·b_h + f_h, with τ = (g + a_z)/b_z the specific thrust that holds the
//! vertical acceleration a_z, and f_h the body's horizontal drag per unit mass. With
//! quadratic drag f_h = −k·½ρ|v_a|·v_a,h + c, where v_a is the air-relative velocity
//! (its magnitude with the vertical speed), k = C_dA / m \[m²/kg\] and c a constant per
//! flight (a thrust axis a little off the attitude sensor's, a trim). k is the
//! least-squares slope of −f_h on q = ½ρ|v_a|·v_a,h over the airborne rows of all
//! flights, each flight's means removed ([`FlightRows::sums`], [`fit`]); its standard
//! error is the delete-one-flight jackknife's (the rows of one flight are far from
//! independent, the flights are). The acceleration is the velocity's central difference
//! smoothed as the replay smooths it ([`crate::m100_replay::ACC_SMOOTH_HALF_WINDOW_S`]).
//! The calibration writes C_dA = k·(mass + payload) with the mass it identifies: the tilt
//! fixes the drag per unit mass, and the plan's tilt is the logged one at any mass.
//!
//! **The wind.** With air data (the Matrice 100's anemometer) v_a is the logged
//! air-relative velocity. Without (PX4, ArduPilot) v_a = v − w with w a steady wind per
//! flight, read off the same balance ([`solve`]): Gauss–Newton on each flight's w at the
//! current k (its offset c eliminated), then k at the current winds, alternating from
//! no wind. A route that turns tells w from c: c is the same in every direction, the
//! wind's drag is not. Taken as calm, a steady wind biases k by about (w/v)² upwards.
//!
//! Rows count from [`MIN_HEIGHT_M`] above the first logged height (out of ground effect)
//! and while the thrust axis is within [`MAX_TILT_DEG`] of vertical.
//!
//! # Limits
//! - One quadratic drag area for every direction and speed. On the Matrice 100 the
//!   flights' own values fall with their cruise speed (medians 0.117 m² on the 4 m/s
//!   flights, 0.080 m² on the 12 m/s ones; pooled 0.089 m²): part of the drag grows like
//!   v, not v² (the rotors' H-force, which `DragModel::LinearRotorDrag` models and this
//!   fit does not identify).
//! - A steady wind only: gusts are noise, and a wind that turns during a flight is read
//!   as its mean.

use serde::Serialize;
use sortie_dynamics::flatness::{rotation_from_quaternion, Vec3, GRAVITY_M_S2};
use sortie_logs::m100::Span;

use crate::m100_replay::{derivative3, smooth3, ACC_SMOOTH_HALF_WINDOW_S};

/// Rows lower than this above the first logged height are left out \[m\].
pub const MIN_HEIGHT_M: f64 = 5.0;
/// Rows whose thrust axis is tilted further than this are left out \[deg\].
pub const MAX_TILT_DEG: f64 = 45.0;

/// Largest wind the fit reads off a flight \[m/s\] (a step beyond is cut back to it).
pub const MAX_WIND_MPS: f64 = 20.0;
/// Alternations between the winds and the slope in [`solve`].
const ALTERNATIONS: usize = 30;
/// Gauss–Newton steps on one flight's wind per alternation.
const WIND_STEPS: usize = 4;

/// One flight's airborne rows (module docs): the horizontal drag per unit mass f
/// \[m/s²\] and the horizontal velocity v \[m/s\] — the air-relative one where the log
/// has air data, else the ground velocity, from which the flight's steady wind is
/// estimated.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightRows {
    rho: f64,
    f: Vec<[f64; 2]>,
    v: Vec<[f64; 2]>,
    /// The vertical velocity \[m/s\] (no vertical wind): part of the airspeed whose
    /// square the drag grows with.
    vz: Vec<f64>,
    /// `v` is air-relative: no wind to estimate.
    air: bool,
}

/// One flight's least-squares sums at its wind (its means removed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlightDrag {
    /// Rows used.
    pub rows: usize,
    /// Σ |q − q̄|² \[kg²/(m²·s⁴)\], q = ½ρ|v_a|·v_a.
    pub s_qq: f64,
    /// Σ −(f − f̄)·(q − q̄) \[kg/s⁴\].
    pub s_fq: f64,
}

impl FlightDrag {
    /// This flight's own slope k \[m²/kg\]; `None` when its airspeeds do not vary.
    pub fn k(&self) -> Option<f64> {
        Some(self.s_fq / self.s_qq).filter(|k| self.s_qq > 0.0 && k.is_finite())
    }
}

/// The airborne rows of one flight's `spans` at air density `rho` (module docs). `air`
/// takes the spans' anemometer velocity as the air-relative one; else the ground
/// velocity, and [`solve`] estimates the flight's wind. `None` without an airborne row.
pub fn flight_rows(spans: &[Span], rho: f64, air: bool) -> Option<FlightRows> {
    let z0 = spans.first()?.pos_enu_m.first()?[2];
    let cos_max = MAX_TILT_DEG.to_radians().cos();
    let mut out = FlightRows {
        rho,
        f: Vec::new(),
        v: Vec::new(),
        vz: Vec::new(),
        air,
    };
    for s in spans {
        let h = (ACC_SMOOTH_HALF_WINDOW_S / s.dt_s).round() as usize;
        let acc: Vec<Vec3> = smooth3(&derivative3(&s.vel_world_m_s, s.dt_s), h);
        for (i, &a) in acc.iter().enumerate() {
            if s.pos_enu_m[i][2] - z0 < MIN_HEIGHT_M {
                continue;
            }
            let r = rotation_from_quaternion(s.quat_wxyz[i]);
            let b = [r[0][2], r[1][2], r[2][2]];
            if b[2] < cos_max {
                continue;
            }
            let tau = (GRAVITY_M_S2 + a[2]) / b[2];
            let f = [a[0] - tau * b[0], a[1] - tau * b[1]];
            let v = if air {
                s.air_vel_en_m_s[i]
            } else {
                [s.vel_world_m_s[i][0], s.vel_world_m_s[i][1]]
            };
            let vz = s.vel_world_m_s[i][2];
            if f.iter().chain(v.iter()).all(|x| x.is_finite()) && vz.is_finite() && rho.is_finite()
            {
                out.f.push(f);
                out.v.push(v);
                out.vz.push(vz);
            }
        }
    }
    (!out.f.is_empty()).then_some(out)
}

/// [`flight_rows`] at the ISA density of the log's origin altitude `alt_m` \[m\] (as the
/// replay takes it); `None` also for an altitude outside the atmosphere model.
pub fn flight_rows_at(spans: &[Span], alt_m: f64, air: bool) -> Option<FlightRows> {
    let rho = sortie_dynamics::atmosphere::isa_density_kg_m3(alt_m).ok()?;
    flight_rows(spans, rho, air)
}

impl FlightRows {
    /// Rows.
    pub fn len(&self) -> usize {
        self.f.len()
    }

    /// True without rows (never returned by [`flight_rows`]).
    pub fn is_empty(&self) -> bool {
        self.f.is_empty()
    }

    /// Whether the rows' velocity is air-relative (no wind estimated).
    pub fn air_relative(&self) -> bool {
        self.air
    }

    /// The horizontal air velocity u = v − w of row `i` and the airspeed |(u, v_z)|.
    fn air(&self, i: usize, w: [f64; 2]) -> ([f64; 2], f64) {
        let u = [self.v[i][0] - w[0], self.v[i][1] - w[1]];
        (u, u[0].hypot(u[1]).hypot(self.vz[i]))
    }

    /// q = ½ρ|u|u_h of every row (the horizontal part of the quadratic drag's direction).
    fn q(&self, w: [f64; 2]) -> Vec<[f64; 2]> {
        (0..self.len())
            .map(|i| {
                let (u, m) = self.air(i, w);
                let s = 0.5 * self.rho * m;
                [s * u[0], s * u[1]]
            })
            .collect()
    }

    /// The least-squares sums at the wind `w`.
    pub fn sums(&self, w: [f64; 2]) -> FlightDrag {
        let q = self.q(w);
        let n = self.f.len() as f64;
        let mean = |x: &[[f64; 2]]| {
            let s = x.iter().fold([0.0; 2], |a, r| [a[0] + r[0], a[1] + r[1]]);
            [s[0] / n, s[1] / n]
        };
        let (fm, qm) = (mean(&self.f), mean(&q));
        let (mut s_qq, mut s_fq) = (0.0, 0.0);
        for (f, q) in self.f.iter().zip(&q) {
            for c in 0..2 {
                let dq = q[c] - qm[c];
                s_qq += dq * dq;
                s_fq -= (f[c] - fm[c]) * dq;
            }
        }
        FlightDrag {
            rows: self.f.len(),
            s_qq,
            s_fq,
        }
    }

    /// The wind that minimises this flight's residual Σ|f − f̄ + k(q(w) − q̄(w))|² at the
    /// slope `k`, by Gauss–Newton steps from `w` (its mean-removed offset is eliminated);
    /// `w` unchanged when the rows do not determine it.
    fn wind_at(&self, k: f64, mut w: [f64; 2]) -> [f64; 2] {
        if self.air || k.is_nan() || k <= 0.0 {
            return w;
        }
        let n = self.f.len() as f64;
        for _ in 0..WIND_STEPS {
            let q = self.q(w);
            // ∂(k q)/∂w = −½ρk(|u| I + u_h u_hᵀ/|u|), per row.
            let jac: Vec<[[f64; 2]; 2]> = (0..self.len())
                .map(|i| {
                    let (u, m) = self.air(i, w);
                    if m == 0.0 {
                        return [[0.0; 2]; 2];
                    }
                    let c = -0.5 * self.rho * k;
                    [
                        [c * (m + u[0] * u[0] / m), c * u[0] * u[1] / m],
                        [c * u[0] * u[1] / m, c * (m + u[1] * u[1] / m)],
                    ]
                })
                .collect();
            let mut rm = [0.0; 2];
            let mut jm = [[0.0; 2]; 2];
            for i in 0..self.f.len() {
                for a in 0..2 {
                    rm[a] += (self.f[i][a] + k * q[i][a]) / n;
                    for b in 0..2 {
                        jm[a][b] += jac[i][a][b] / n;
                    }
                }
            }
            let (mut h, mut g) = ([[0.0; 2]; 2], [0.0; 2]);
            for i in 0..self.f.len() {
                let r = [
                    self.f[i][0] + k * q[i][0] - rm[0],
                    self.f[i][1] + k * q[i][1] - rm[1],
                ];
                let j = [
                    [jac[i][0][0] - jm[0][0], jac[i][0][1] - jm[0][1]],
                    [jac[i][1][0] - jm[1][0], jac[i][1][1] - jm[1][1]],
                ];
                for a in 0..2 {
                    for b in 0..2 {
                        h[a][b] += j[0][a] * j[0][b] + j[1][a] * j[1][b];
                    }
                    g[a] += j[0][a] * r[0] + j[1][a] * r[1];
                }
            }
            let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
            let scale = h[0][0] * h[1][1];
            if !(det.is_finite() && scale > 0.0 && det > 1e-12 * scale) {
                return w;
            }
            let d = [
                -(h[1][1] * g[0] - h[0][1] * g[1]) / det,
                -(h[0][0] * g[1] - h[1][0] * g[0]) / det,
            ];
            let next = [w[0] + d[0], w[1] + d[1]];
            let m = next[0].hypot(next[1]);
            if !m.is_finite() {
                return w;
            }
            w = if m > MAX_WIND_MPS {
                [next[0] * MAX_WIND_MPS / m, next[1] * MAX_WIND_MPS / m]
            } else {
                next
            };
        }
        w
    }
}

/// The pooled slope k of `flights` and each flight's wind (zero where the rows are
/// air-relative): alternating between the winds at the current slope and the slope at
/// the current winds, from no wind (30 rounds). `None` when the
/// airspeeds never vary.
pub fn solve(flights: &[FlightRows]) -> Option<(f64, Vec<[f64; 2]>)> {
    let mut winds = vec![[0.0; 2]; flights.len()];
    let pooled = |winds: &[[f64; 2]]| {
        let (a, b) = flights
            .iter()
            .zip(winds)
            .map(|(f, w)| f.sums(*w))
            .fold((0.0, 0.0), |acc, d| (acc.0 + d.s_qq, acc.1 + d.s_fq));
        Some(b / a).filter(|k| a > 0.0 && k.is_finite())
    };
    let mut k = pooled(&winds)?;
    for _ in 0..ALTERNATIONS {
        for (f, w) in flights.iter().zip(winds.iter_mut()) {
            *w = f.wind_at(k, *w);
        }
        k = pooled(&winds)?;
    }
    Some((k, winds))
}

/// The drag per unit mass of a set of flights.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DragFit {
    /// k = C_dA / m, pooled over the flights \[m²/kg\].
    pub k_m2_per_kg: f64,
    /// Its delete-one-flight jackknife standard error \[m²/kg\] (each replicate at the
    /// winds of the whole fit).
    pub std_error_m2_per_kg: f64,
    /// Flights with airborne rows.
    pub flights: usize,
    /// Rows used.
    pub rows: usize,
    /// Median of the flights' own slopes \[m²/kg\] (how much they agree).
    pub median_flight_k_m2_per_kg: Option<f64>,
    /// Each flight's wind (East, North) \[m/s\], in the order given; zero where the rows
    /// are air-relative.
    pub winds_en_mps: Vec<[f64; 2]>,
}

/// The pooled slope of `flights` (module docs, [`solve`]) with its jackknife error;
/// `None` with fewer than two flights whose airspeeds vary (no standard error can be
/// given).
pub fn fit(flights: &[FlightRows]) -> Option<DragFit> {
    let (k, winds) = solve(flights)?;
    let per: Vec<FlightDrag> = flights
        .iter()
        .zip(&winds)
        .map(|(f, w)| f.sums(*w))
        .collect();
    let used: Vec<&FlightDrag> = per.iter().filter(|f| f.s_qq > 0.0).collect();
    let n = used.len();
    if n < 2 {
        return None;
    }
    let (s_qq, s_fq) = used
        .iter()
        .fold((0.0, 0.0), |a, f| (a.0 + f.s_qq, a.1 + f.s_fq));
    let leave: Vec<f64> = used
        .iter()
        .filter_map(|f| {
            let d = s_qq - f.s_qq;
            (d > 0.0).then(|| (s_fq - f.s_fq) / d)
        })
        .collect();
    if leave.len() < 2 {
        return None;
    }
    let m = leave.len() as f64;
    let mean = leave.iter().sum::<f64>() / m;
    let var = (m - 1.0) / m * leave.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
    if !var.is_finite() {
        return None;
    }
    let own: Vec<f64> = used.iter().filter_map(|f| f.k()).collect();
    Some(DragFit {
        k_m2_per_kg: k,
        std_error_m2_per_kg: var.sqrt(),
        flights: n,
        rows: used.iter().map(|f| f.rows).sum(),
        median_flight_k_m2_per_kg: crate::m100_replay::set::percentile(&own, 0.5),
        winds_en_mps: winds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level flight at constant air speed `v` along `dir` (rad from East) whose
    /// attitude balances a drag k·½ρv² exactly, plus the trim offset `c` (a tilt).
    fn steady_leg(k: f64, rho: f64, v: f64, dir: f64, c: [f64; 2], n: usize) -> Span {
        let va = [v * dir.cos(), v * dir.sin()];
        let q = [0.5 * rho * v * va[0], 0.5 * rho * v * va[1]];
        // a = 0: τ·b_h = −f_h = k·q − c, τ·b_z = g.
        let th = [k * q[0] - c[0], k * q[1] - c[1], GRAVITY_M_S2];
        let norm = (th[0] * th[0] + th[1] * th[1] + th[2] * th[2]).sqrt();
        let b = [th[0] / norm, th[1] / norm, th[2] / norm];
        // The rotation taking e_z to b: axis e_z × b, angle acos(b_z).
        let angle = b[2].acos();
        let axis = [-b[1], b[0]];
        let an = axis[0].hypot(axis[1]);
        let (s, w) = ((angle / 2.0).sin(), (angle / 2.0).cos());
        let quat = if an > 0.0 {
            [w, s * axis[0] / an, s * axis[1] / an, 0.0]
        } else {
            [1.0, 0.0, 0.0, 0.0]
        };
        let dt = 0.1;
        Span {
            dt_s: dt,
            k0: 0,
            t_s: (0..n).map(|i| i as f64 * dt).collect(),
            pos_enu_m: (0..n)
                .map(|i| [va[0] * i as f64 * dt, va[1] * i as f64 * dt, 20.0])
                .collect(),
            vel_world_m_s: vec![[va[0], va[1], 0.0]; n],
            quat_wxyz: vec![quat; n],
            body_rates_rad_s: vec![[0.0; 3]; n],
            air_vel_en_m_s: vec![va; n],
            voltage_v: vec![0.0; n],
            current_a: vec![0.0; n],
        }
    }

    /// Three rows on the ground at height 0, the reference the others are counted from.
    fn on_the_ground() -> Span {
        let mut s = steady_leg(0.0, 1.2, 0.0, 0.0, [0.0; 2], 3);
        for p in &mut s.pos_enu_m {
            p[2] = 0.0;
        }
        s
    }

    #[test]
    fn the_slope_of_a_known_drag_is_recovered_whatever_the_trim() {
        // Four legs at different speeds and headings, each flight with its own trim.
        let (k, rho) = (0.021, 1.2);
        let flights: Vec<FlightRows> = (0..4)
            .map(|f| {
                let c = [0.05 * f as f64, -0.03 * f as f64];
                let mut legs = vec![on_the_ground()];
                legs.extend(
                    [(4.0, 0.3), (8.0, 2.0), (12.0, 4.1), (0.0, 0.0)]
                        .iter()
                        .map(|&(v, d)| steady_leg(k, rho, v + f as f64, d + f as f64, c, 40)),
                );
                flight_rows(&legs, rho, true).expect("airborne rows")
            })
            .collect();
        let d = fit(&flights).expect("four flights");
        assert!((d.k_m2_per_kg - k).abs() < 1e-9 * k, "{d:?}");
        assert!(d.std_error_m2_per_kg < 1e-9, "{d:?}");
        assert_eq!(d.flights, 4);
        // Air-relative rows: no wind estimated.
        assert!(d.winds_en_mps.iter().all(|w| *w == [0.0; 2]));
        // Each flight alone recovers it too.
        for f in &flights {
            assert!((f.sums([0.0; 2]).k().unwrap() - k).abs() < 1e-9 * k);
        }
    }

    #[test]
    fn without_air_data_the_wind_and_the_slope_are_recovered_together() {
        // Triangles of legs at 6–10 m/s through the air, each flight in its own steady
        // wind, logged with the ground velocity only.
        let (k, rho) = (0.021, 1.2);
        let winds = [[3.0, -1.0], [-2.0, 4.0], [0.5, 0.5]];
        let flights: Vec<FlightRows> = winds
            .iter()
            .enumerate()
            .map(|(f, w)| {
                let c = [0.04 * f as f64, 0.02];
                let mut legs = vec![on_the_ground()];
                for (j, &v) in [6.0, 8.0, 10.0].iter().enumerate() {
                    let mut leg = steady_leg(k, rho, v, 0.4 + 2.1 * j as f64, c, 40);
                    for g in &mut leg.vel_world_m_s {
                        (g[0], g[1]) = (g[0] + w[0], g[1] + w[1]);
                    }
                    legs.push(leg);
                }
                flight_rows(&legs, rho, false).expect("airborne rows")
            })
            .collect();
        // Read as if the ground velocity were the airspeed, the slope is off.
        let calm: f64 = {
            let (a, b) = flights
                .iter()
                .map(|f| f.sums([0.0; 2]))
                .fold((0.0, 0.0), |x, d| (x.0 + d.s_qq, x.1 + d.s_fq));
            b / a
        };
        assert!((calm / k - 1.0).abs() > 0.05, "{calm}");
        let d = fit(&flights).expect("three flights");
        assert!((d.k_m2_per_kg / k - 1.0).abs() < 1e-6, "{d:?}");
        for (got, w) in d.winds_en_mps.iter().zip(&winds) {
            assert!(
                (got[0] - w[0]).hypot(got[1] - w[1]) < 1e-4,
                "{got:?} against {w:?}"
            );
        }
    }

    #[test]
    fn hover_alone_determines_nothing() {
        let legs = [
            on_the_ground(),
            steady_leg(0.02, 1.2, 0.0, 0.0, [0.01, 0.0], 50),
        ];
        let f = flight_rows(&legs, 1.2, true).unwrap();
        assert_eq!(f.sums([0.0; 2]).k(), None);
        assert_eq!(fit(&[f.clone(), f]), None);
    }

    proptest::proptest! {
        /// Whatever a log holds — NaN or infinite samples, quaternions of any norm, any
        /// speeds — the sums are finite or absent and the fit finite or absent, never a
        /// panic.
        #[test]
        fn any_samples_give_finite_sums_or_none(
            rows in proptest::collection::vec(
                (proptest::array::uniform3(-1e3f64..1e3), proptest::array::uniform4(-2.0f64..2.0),
                 proptest::array::uniform2(-50.0f64..50.0), proptest::bool::ANY),
                0..60),
            flights in 1usize..4,
        ) {
            let mut per = Vec::new();
            for f in 0..flights {
                let mut s = steady_leg(0.02, 1.2, 5.0, 0.3 * f as f64, [0.0; 2], rows.len());
                for (i, (v, q, air, poison)) in rows.iter().enumerate() {
                    s.vel_world_m_s[i] = if *poison { [f64::NAN, v[1], f64::INFINITY] } else { *v };
                    s.quat_wxyz[i] = *q;
                    s.air_vel_en_m_s[i] = *air;
                    s.pos_enu_m[i][2] = (i % 7) as f64 * 2.0;
                }
                if let Some(r) = flight_rows(&[s], 1.2, f % 2 == 0) {
                    let d = r.sums([0.0; 2]);
                    proptest::prop_assert!(d.s_qq.is_finite() && d.s_qq >= 0.0 && d.s_fq.is_finite());
                    per.push(r);
                }
            }
            if let Some(d) = fit(&per) {
                proptest::prop_assert!(d.k_m2_per_kg.is_finite() && d.std_error_m2_per_kg.is_finite());
                proptest::prop_assert!(d.winds_en_mps.iter().all(|w| w[0].hypot(w[1]) <= MAX_WIND_MPS + 1e-9));
            }
        }
    }

    #[test]
    fn rows_near_the_ground_are_left_out() {
        let mut leg = steady_leg(0.02, 1.2, 6.0, 0.0, [0.0; 2], 30);
        for p in &mut leg.pos_enu_m {
            p[2] = 20.0 + MIN_HEIGHT_M - 0.1;
        }
        leg.pos_enu_m[0][2] = 20.0;
        // The first row is the reference height; all others are lower than MIN_HEIGHT_M
        // above it.
        assert_eq!(flight_rows(&[leg], 1.2, true), None);
    }
}
