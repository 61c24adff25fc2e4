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
//! flight in the body's heading frame (a thrust axis a little off the attitude sensor's,
//! a trim: fixed in the body, so on a vehicle that turns to face its path it turns with
//! every leg — read in the world frame, the Matrice 100's winds came out 2.4 m/s from the
//! anemometer's, 1.3 m/s in the heading frame). k is the least-squares slope of −f_h on
//! q = ½ρ|v_a|·v_a,h over the airborne rows of all flights, rotated into each row's
//! heading frame, each flight's means removed ([`FlightRows::sums`], [`fit`]); its standard
//! error is the delete-one-flight jackknife's (the rows of one flight are far from
//! independent, the flights are). The acceleration is the velocity's central difference
//! smoothed as the replay smooths it ([`crate::m100_replay::ACC_SMOOTH_HALF_WINDOW_S`]).
//! The calibration writes C_dA = k·(mass + payload) with the mass it identifies: the tilt
//! fixes the drag per unit mass, and the plan's tilt is the logged one at any mass.
//!
//! **The wind.** v_a = v − w, the ground velocity less a steady wind per flight: the
//! velocity through the steady air that a plan's drag sees (a mission's wind is one
//! vector). With air data (the Matrice 100's anemometer) w is the flight's mean measured
//! wind; the anemometer's instantaneous airspeed gives a slope a third lower (0.0219
//! against 0.0329 m²/kg on its 196 flights): its gusts and noise sit in the regressor and
//! attenuate the slope, and a plan never sees them. Without air data (PX4, ArduPilot) w
//! is read off the same balance ([`solve`]): Gauss–Newton on each flight's w at the
//! current k (its offset c eliminated), then k at the current winds, alternating from no
//! wind until both settle. A route that turns tells w from c: c is the same in every
//! heading, the wind's drag is not. Taken as calm, a steady wind biases k by about
//! (w/v)² upwards. On the Matrice 100 flights read that way, without the anemometer,
//! the slope comes out 0.0328 m²/kg (0.0329 with the measured mean winds).
//! Given k (a vehicle file's C_dA/m), one flight alone gives its wind
//! ([`FlightRows::steady_wind`]): what a replay of a PX4 or ArduPilot log and the route
//! read back off it fly in ([`crate::log_replay::attitude_wind`]). A flight whose
//! airspeed hardly varies (a hover, a straight leg in a crosswind) does not determine
//! it: there a wind's drag is a constant tilt, the same as a trim, and no wind is read
//! ([`SteadyWind::determined`]).
//!
//! Rows count from [`MIN_HEIGHT_M`] above the first logged height (out of ground effect)
//! and while the thrust axis is within [`MAX_TILT_DEG`] of vertical.
//!
//! # Limits
//! - One quadratic drag area for every direction and speed. On the Matrice 100 the
//!   flights' own values fall with their cruise speed (medians 0.195 m² on the 4 m/s
//!   flights, 0.117 m² on the 12 m/s ones; pooled 0.139 m²): part of the drag grows like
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
/// Most alternations between the winds and the slope in [`solve`] (it stops once the
/// slope changes by less than 1e-9 of itself and no wind by more than 1e-6 m/s).
const ALTERNATIONS: usize = 2000;
/// Gauss–Newton steps on one flight's wind per alternation.
const WIND_STEPS: usize = 4;
/// Most Gauss–Newton steps of [`FlightRows::steady_wind`].
pub const STEADY_WIND_STEPS: usize = 50;
/// A wind read off one flight is used only with a standard error up to this \[m/s\]
/// ([`SteadyWind::determined`]): in a hover, or on a straight out-and-back leg in a
/// crosswind, a steady wind's drag is a constant tilt that the flight's trim offset
/// takes up.
pub const MAX_WIND_STD_ERROR_MPS: f64 = 0.5;

/// One flight's airborne rows (module docs): the horizontal drag per unit mass f
/// \[m/s²\] in the heading frame and the horizontal velocity v \[m/s\] — through the
/// flight's measured mean wind where the log has air data, else the ground velocity,
/// from which the flight's steady wind is estimated.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightRows {
    rho: f64,
    f: Vec<[f64; 2]>,
    v: Vec<[f64; 2]>,
    /// The vertical velocity \[m/s\] (no vertical wind): part of the airspeed whose
    /// square the drag grows with.
    vz: Vec<f64>,
    /// The heading (cos ψ, sin ψ) of the body x axis: `f` is in the heading frame, and
    /// the drag is rotated into it ([`to_heading`]).
    heading: Vec<[f64; 2]>,
    /// `v` is relative to the flight's measured mean wind: no wind to estimate.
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
/// takes the velocity through the air as the ground velocity less the mean of the spans'
/// measured wind (ground less anemometer velocity) over these rows; else the ground
/// velocity, and [`solve`] estimates the flight's wind. `None` without an airborne row.
pub fn flight_rows(spans: &[Span], rho: f64, air: bool) -> Option<FlightRows> {
    let z0 = spans.first()?.pos_enu_m.first()?[2];
    let cos_max = MAX_TILT_DEG.to_radians().cos();
    let mut out = FlightRows {
        rho,
        f: Vec::new(),
        v: Vec::new(),
        vz: Vec::new(),
        heading: Vec::new(),
        air,
    };
    let mut wind_sum = [0.0; 2];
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
            let v = [s.vel_world_m_s[i][0], s.vel_world_m_s[i][1]];
            let vz = s.vel_world_m_s[i][2];
            let finite = |x: &[f64]| x.iter().all(|x| x.is_finite());
            if finite(&f) && finite(&v) && vz.is_finite() && rho.is_finite() {
                if air {
                    let a = s.air_vel_en_m_s[i];
                    let blown = [v[0] - a[0], v[1] - a[1]];
                    if !finite(&blown) {
                        continue;
                    }
                    wind_sum = [wind_sum[0] + blown[0], wind_sum[1] + blown[1]];
                }
                let h = heading_of(&r);
                out.f.push(to_heading(h, f));
                out.v.push(v);
                out.vz.push(vz);
                out.heading.push(h);
            }
        }
    }
    if out.f.is_empty() {
        return None;
    }
    if air {
        // The air data's mean wind over these rows: the velocity through the steady air
        // that a plan's drag sees (module docs).
        let n = out.f.len() as f64;
        let w = [wind_sum[0] / n, wind_sum[1] / n];
        for v in &mut out.v {
            *v = [v[0] - w[0], v[1] - w[1]];
        }
    }
    Some(out)
}

/// The horizontal direction (cos ψ, sin ψ) of the body x axis of the rotation `r`
/// (body to world); East where the axis is vertical.
fn heading_of(r: &[[f64; 3]; 3]) -> [f64; 2] {
    let (x, y) = (r[0][0], r[1][0]);
    let n = x.hypot(y);
    if n > 1e-6 && n.is_finite() {
        [x / n, y / n]
    } else {
        [1.0, 0.0]
    }
}

/// The world-frame horizontal vector `x` in the heading frame `h` = (cos ψ, sin ψ): its
/// components along and across the body's heading. A thrust axis a little off the
/// attitude sensor's, or a trimmed tilt, is fixed in the body: on a vehicle that turns to
/// face its path it rotates with the legs, and only in this frame is it one constant
/// offset per flight.
fn to_heading(h: [f64; 2], x: [f64; 2]) -> [f64; 2] {
    [h[0] * x[0] + h[1] * x[1], -h[1] * x[0] + h[0] * x[1]]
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

    /// Whether the rows' velocity is through the measured mean wind (no wind estimated).
    pub fn air_relative(&self) -> bool {
        self.air
    }

    /// The horizontal air velocity u = v − w of row `i` and the airspeed |(u, v_z)|.
    fn air(&self, i: usize, w: [f64; 2]) -> ([f64; 2], f64) {
        let u = [self.v[i][0] - w[0], self.v[i][1] - w[1]];
        (u, u[0].hypot(u[1]).hypot(self.vz[i]))
    }

    /// q = ½ρ|u|u_h of every row (the horizontal part of the quadratic drag's direction),
    /// in the row's heading frame.
    fn q(&self, w: [f64; 2]) -> Vec<[f64; 2]> {
        (0..self.len())
            .map(|i| {
                let (u, m) = self.air(i, w);
                let s = 0.5 * self.rho * m;
                to_heading(self.heading[i], [s * u[0], s * u[1]])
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
    /// slope `k`, by [`WIND_STEPS`] Gauss–Newton steps from `w`; `w` unchanged where the
    /// step is singular ([`FlightRows::wind_step`]).
    fn wind_at(&self, k: f64, mut w: [f64; 2]) -> [f64; 2] {
        for _ in 0..WIND_STEPS {
            match self.wind_step(k, w) {
                Some(next) => w = next,
                None => return w,
            }
        }
        w
    }

    /// This flight's steady wind at the drag per unit mass `k` \[m²/kg\] (a vehicle
    /// file's C_dA / m): the wind at which the logged attitude balances that drag, by
    /// Gauss–Newton from no wind until a step is below 1 mm/s (at most
    /// [`STEADY_WIND_STEPS`]), with its standard error. `None` for air-relative rows, a
    /// `k` that is not positive, a singular step or no convergence.
    pub fn steady_wind(&self, k: f64) -> Option<SteadyWind> {
        let mut w = [0.0; 2];
        for _ in 0..STEADY_WIND_STEPS {
            let next = self.wind_step(k, w)?;
            let step = (next[0] - w[0]).hypot(next[1] - w[1]);
            w = next;
            if step < 1e-3 {
                return Some(SteadyWind {
                    en_mps: w,
                    std_error_mps: self.wind_std_error_mps(k, w),
                });
            }
        }
        None
    }

    /// The residuals f + k·q(w) and their Jacobian ∂(k q)/∂w = −½ρk(|u| I + u_h u_hᵀ/|u|)
    /// of every row at the wind `w`, each with its mean over the rows removed (the
    /// flight's offset eliminated).
    fn linearised(&self, k: f64, w: [f64; 2]) -> (Vec<[f64; 2]>, Vec<[[f64; 2]; 2]>) {
        let n = self.f.len() as f64;
        let q = self.q(w);
        let mut r: Vec<[f64; 2]> = (0..self.len())
            .map(|i| [self.f[i][0] + k * q[i][0], self.f[i][1] + k * q[i][1]])
            .collect();
        let mut jac: Vec<[[f64; 2]; 2]> = (0..self.len())
            .map(|i| {
                let (u, m) = self.air(i, w);
                if m == 0.0 {
                    return [[0.0; 2]; 2];
                }
                let c = -0.5 * self.rho * k;
                let world = [
                    [c * (m + u[0] * u[0] / m), c * u[0] * u[1] / m],
                    [c * u[0] * u[1] / m, c * (m + u[1] * u[1] / m)],
                ];
                // Rows rotated into the heading frame, as the residual is.
                let h = self.heading[i];
                let (a, b) = (
                    to_heading(h, [world[0][0], world[1][0]]),
                    to_heading(h, [world[0][1], world[1][1]]),
                );
                [[a[0], b[0]], [a[1], b[1]]]
            })
            .collect();
        let mut rm = [0.0; 2];
        let mut jm = [[0.0; 2]; 2];
        for (ri, ji) in r.iter().zip(&jac) {
            for a in 0..2 {
                rm[a] += ri[a] / n;
                for b in 0..2 {
                    jm[a][b] += ji[a][b] / n;
                }
            }
        }
        for (ri, ji) in r.iter_mut().zip(jac.iter_mut()) {
            for a in 0..2 {
                ri[a] -= rm[a];
                for b in 0..2 {
                    ji[a][b] -= jm[a][b];
                }
            }
        }
        (r, jac)
    }

    /// The Gauss–Newton normal matrix JᵀJ and gradient Jᵀr of [`FlightRows::linearised`].
    fn normal_equations(r: &[[f64; 2]], jac: &[[[f64; 2]; 2]]) -> ([[f64; 2]; 2], [f64; 2]) {
        let (mut h, mut g) = ([[0.0; 2]; 2], [0.0; 2]);
        for (r, j) in r.iter().zip(jac) {
            for a in 0..2 {
                for b in 0..2 {
                    h[a][b] += j[0][a] * j[0][b] + j[1][a] * j[1][b];
                }
                g[a] += j[0][a] * r[0] + j[1][a] * r[1];
            }
        }
        (h, g)
    }

    /// One Gauss–Newton step on this flight's wind from `w` at the slope `k` (the flight's
    /// mean-removed offset eliminated), the result cut back to [`MAX_WIND_MPS`]; `None`
    /// for air-relative rows, a `k` that is not positive, or a singular step.
    fn wind_step(&self, k: f64, w: [f64; 2]) -> Option<[f64; 2]> {
        if self.air || k.is_nan() || k <= 0.0 {
            return None;
        }
        let (r, jac) = self.linearised(k, w);
        let (h, g) = Self::normal_equations(&r, &jac);
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        let scale = h[0][0] * h[1][1];
        if !(det.is_finite() && scale > 0.0 && det > 1e-12 * scale) {
            return None;
        }
        let d = [
            -(h[1][1] * g[0] - h[0][1] * g[1]) / det,
            -(h[0][0] * g[1] - h[1][0] * g[0]) / det,
        ];
        let next = [w[0] + d[0], w[1] + d[1]];
        let m = next[0].hypot(next[1]);
        if !m.is_finite() {
            return None;
        }
        Some(if m > MAX_WIND_MPS {
            [next[0] * MAX_WIND_MPS / m, next[1] * MAX_WIND_MPS / m]
        } else {
            next
        })
    }

    /// The standard error \[m/s\] of the wind `w` at the slope `k` along its worst
    /// determined direction: √(σ²τ/λ_min), σ² the residuals' variance, τ their integrated
    /// autocorrelation time in rows (neighbouring rows are far from independent: gusts,
    /// the autopilot's corrections) and λ_min the smallest eigenvalue of JᵀJ; infinite
    /// where the rows do not determine it.
    pub fn wind_std_error_mps(&self, k: f64, w: [f64; 2]) -> f64 {
        let (r, jac) = self.linearised(k, w);
        let (h, _) = Self::normal_equations(&r, &jac);
        let half_tr = 0.5 * (h[0][0] + h[1][1]);
        let lambda_min = half_tr - (0.25 * (h[0][0] - h[1][1]).powi(2) + h[0][1].powi(2)).sqrt();
        let dof = (2 * r.len()).saturating_sub(4).max(1) as f64;
        let sigma2 = r.iter().map(|x| x[0] * x[0] + x[1] * x[1]).sum::<f64>() / dof;
        let col = |c: usize| r.iter().map(|x| x[c]).collect::<Vec<f64>>();
        let tau = 0.5
            * (crate::pack_voltage::integrated_time(&col(0))
                + crate::pack_voltage::integrated_time(&col(1)));
        let se = (sigma2 * tau / lambda_min).sqrt();
        if se.is_finite() && lambda_min > 0.0 {
            se
        } else {
            f64::INFINITY
        }
    }
}

/// One flight's steady wind ([`FlightRows::steady_wind`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SteadyWind {
    /// The wind (East, North) \[m/s\].
    pub en_mps: [f64; 2],
    /// Its standard error along its worst determined direction \[m/s\]: √(σ²τ/λ_min), σ²
    /// the residuals' variance, τ their integrated autocorrelation time in rows and λ_min
    /// the smallest eigenvalue of the Gauss–Newton normal matrix; infinite where the rows
    /// do not determine it. On the Matrice 100 flights the winds it accepts lie a median
    /// 1.3 m/s from the anemometer's: it understates the error of a real flight (gusts, a
    /// drag not quite quadratic) by a factor of 2–3.
    pub std_error_mps: f64,
}

impl SteadyWind {
    /// Whether the flight determines its wind: a standard error within
    /// [`MAX_WIND_STD_ERROR_MPS`].
    pub fn determined(&self) -> bool {
        self.std_error_mps <= MAX_WIND_STD_ERROR_MPS
    }
}

/// The pooled slope k of `flights` and each flight's wind (zero where the rows are
/// air-relative): alternating between the winds at the current slope and the slope at
/// the current winds, from no wind until both settle. `None` when the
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
        let mut moved: f64 = 0.0;
        for (f, w) in flights.iter().zip(winds.iter_mut()) {
            let next = f.wind_at(k, *w);
            moved = moved.max((next[0] - w[0]).hypot(next[1] - w[1]));
            *w = next;
        }
        let next = pooled(&winds)?;
        let dk = (next - k).abs();
        k = next;
        if dk <= 1e-9 * k.abs() && moved <= 1e-6 {
            break;
        }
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
        let quat = attitude_along([k * q[0] - c[0], k * q[1] - c[1], GRAVITY_M_S2]);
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

    /// The attitude (w, x, y, z) headed East whose body z axis points along `th`.
    fn attitude_along(th: [f64; 3]) -> [f64; 4] {
        headed_attitude(th, 0.0)
    }

    /// The attitude (w, x, y, z) of yaw `psi` [rad from East] whose body z axis points
    /// along `th`: R = R_z(ψ)·R_y(θ)·R_x(φ) with pitch and roll putting e_z on `th`, so
    /// that the heading read back is exactly ψ.
    fn headed_attitude(th: [f64; 3], psi: f64) -> [f64; 4] {
        let norm = (th[0] * th[0] + th[1] * th[1] + th[2] * th[2]).sqrt();
        let b = [th[0] / norm, th[1] / norm, th[2] / norm];
        // b in the yawed frame: R_y(θ)R_x(φ)e_z = (sθ cφ, −sφ, cθ cφ).
        let (c, s) = (psi.cos(), psi.sin());
        let bl = [c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]];
        let phi = (-bl[1]).asin();
        let theta = bl[0].atan2(bl[2]);
        let (cf, sf) = ((phi / 2.0).cos(), (phi / 2.0).sin());
        let (ct, st) = ((theta / 2.0).cos(), (theta / 2.0).sin());
        let (cp, sp) = ((psi / 2.0).cos(), (psi / 2.0).sin());
        [
            cf * ct * cp + sf * st * sp,
            sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp,
        ]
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
        // At the true slope each flight alone gives its wind (as a replay reads it at a
        // vehicle file's drag); at no slope, none.
        for (f, w) in flights.iter().zip(&winds) {
            let got = f.steady_wind(k).expect("a turning flight");
            let e = got.en_mps;
            assert!(
                (e[0] - w[0]).hypot(e[1] - w[1]) < 1e-6,
                "{got:?} against {w:?}"
            );
            assert!(got.determined(), "{got:?}");
            assert_eq!(f.steady_wind(0.0), None);
        }
    }

    /// A vehicle that turns to face its path, with a trim fixed in its body (a thrust
    /// axis 1.7° off the attitude sensor's, forward and to the left): in the world frame
    /// the offset turns with every leg, in the heading frame it is one constant, and the
    /// slope and each flight's wind come back exactly.
    #[test]
    fn a_trim_fixed_in_a_body_that_faces_its_path_is_one_offset() {
        let (k, rho) = (0.025, 1.2);
        let c_body = [0.25, 0.15];
        let winds = [[2.0, -3.0], [-1.0, 1.5]];
        let flights: Vec<FlightRows> = winds
            .iter()
            .map(|w| {
                let mut legs = vec![on_the_ground()];
                for (j, &v) in [6.0, 9.0, 12.0].iter().enumerate() {
                    let course = 0.3 + 2.0 * j as f64;
                    let mut leg = steady_leg(k, rho, v, course, [0.0; 2], 40);
                    let (c, s) = (course.cos(), course.sin());
                    let trim = [c * c_body[0] - s * c_body[1], s * c_body[0] + c * c_body[1]];
                    let va = leg.air_vel_en_m_s[0];
                    let q = [0.5 * rho * v * va[0], 0.5 * rho * v * va[1]];
                    let th = [k * q[0] - trim[0], k * q[1] - trim[1], GRAVITY_M_S2];
                    for i in 0..leg.len() {
                        leg.quat_wxyz[i] = headed_attitude(th, course);
                        let g = &mut leg.vel_world_m_s[i];
                        (g[0], g[1]) = (g[0] + w[0], g[1] + w[1]);
                    }
                    legs.push(leg);
                }
                flight_rows(&legs, rho, false).expect("airborne rows")
            })
            .collect();
        let d = fit(&flights).expect("two flights");
        assert!((d.k_m2_per_kg / k - 1.0).abs() < 1e-6, "{d:?}");
        for (got, w) in d.winds_en_mps.iter().zip(&winds) {
            assert!(
                (got[0] - w[0]).hypot(got[1] - w[1]) < 1e-4,
                "{got:?} against {w:?}"
            );
        }
    }

    /// A hover in a steady wind: the wind's drag is a constant tilt, the same as a trim,
    /// so the flight does not determine the wind (and a wind read from it would be noise).
    #[test]
    fn a_hover_in_wind_gives_no_wind() {
        let (k, rho, w) = (0.02, 1.2, [4.0, 0.0]);
        // Holding position in a wind from the west, the ground velocity wandering by
        // ±0.3 m/s over 20 s as a position hold does, the attitude balancing the drag of
        // the air moving past (ground velocity − wind) and the wander's acceleration.
        // The logged tilt carries a noise of ≈ 0.3° (turbulence, the estimator).
        let noise = |i: usize| 0.05 * ((1.7 * i as f64).sin() + (0.37 * i as f64 + 1.0).sin());
        let mut hover = steady_leg(k, rho, 0.0, 0.0, [0.0; 2], 400);
        let om = std::f64::consts::TAU / 20.0;
        for i in 0..hover.len() {
            let t = hover.t_s[i];
            let (g, a) = (0.3 * (om * t).sin(), 0.3 * om * (om * t).cos());
            let u = [g - w[0], -g - w[1]];
            let s = 0.5 * rho * u[0].hypot(u[1]);
            hover.vel_world_m_s[i] = [g, -g, 0.0];
            hover.quat_wxyz[i] = attitude_along([
                a + k * s * u[0] + noise(i),
                -a + k * s * u[1] + noise(i + 7),
                GRAVITY_M_S2,
            ]);
        }
        let f = flight_rows(&[on_the_ground(), hover], rho, false).expect("airborne rows");
        // The balance holds (the slope at the true wind is k) …
        assert!(
            (f.sums(w).k().unwrap() / k - 1.0).abs() < 0.02,
            "{:?}",
            f.sums(w)
        );
        // … but the drag hardly changes with the wind: the wind is not determined.
        let got = f.steady_wind(k);
        assert!(got.is_none_or(|g| !g.determined()), "{got:?}");
        // Flying legs in the same wind, with the same noise, it is.
        let mut legs = vec![on_the_ground()];
        for (j, &v) in [6.0, 9.0].iter().enumerate() {
            let mut leg = steady_leg(k, rho, v, 1.3 * j as f64, [0.0; 2], 100);
            let va = leg.air_vel_en_m_s[0];
            let q = [0.5 * rho * v * va[0], 0.5 * rho * v * va[1]];
            for i in 0..leg.len() {
                let g = &mut leg.vel_world_m_s[i];
                (g[0], g[1]) = (g[0] + w[0], g[1] + w[1]);
                let th = [k * q[0] + noise(i), k * q[1] + noise(i + 7), GRAVITY_M_S2];
                leg.quat_wxyz[i] = attitude_along(th);
            }
            legs.push(leg);
        }
        let got = flight_rows(&legs, rho, false)
            .unwrap()
            .steady_wind(k)
            .unwrap();
        let e = got.en_mps;
        eprintln!("{got:?}");
        assert!(
            got.determined() && (e[0] - w[0]).hypot(e[1] - w[1]) < 0.2,
            "{got:?}"
        );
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
