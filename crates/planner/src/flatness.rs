//! Differential flatness of the quadrotor: from a flat state (position and its
//! derivatives up to snap, yaw and its first two derivatives) to the collective thrust,
//! attitude, body rates, body angular acceleration and body torques.
//!
//! References: D. Mellinger and V. Kumar, "Minimum snap trajectory generation and control
//! for quadrotors", ICRA 2011; M. Faessler, A. Franchi and D. Scaramuzza, "Differential
//! flatness of quadrotor dynamics subject to rotor drag for accurate tracking of
//! high-speed trajectories", RA-L 3(2), 2018.
//!
//! # Conventions
//! - World frame ENU (z up), body frame front-left-up (FLU), as in NeuroBEM.
//! - Gravity [`GRAVITY_M_S2`] = 9.80665 m/s² along −e_z.
//! - A rotation matrix [`Mat3`] is row-major, `r[i][j]` = row i, column j; its columns are
//!   the body axes x_b, y_b, z_b expressed in the world frame, so `v_world = R · v_body`.
//! - Body rates ω = (p, q, r) are the body-frame angular velocity: `Ṙ = R [ω]×`.
//! - Quaternions are Hamilton, ordered **(w, x, y, z)**, body → world (the same rotation
//!   as `R`), with w ≥ 0 ([`quaternion_from_rotation`]).
//! - Heading: x_c = (cos ψ, sin ψ, 0); the body y axis is kept perpendicular to x_c
//!   (Mellinger & Kumar: y_b = z_b × x_c / ‖z_b × x_c‖, x_b = y_b × z_b).
//!
//! # Exact derivatives
//! Rates and angular accelerations are computed *exactly* (to round-off): every vector
//! of the attitude construction is carried with its first two time derivatives, seeded
//! from (v, a, j), (a, j, snap) and (ψ, ψ̇, ψ̈), propagated in closed form by the
//! derivative rules of the cross product and of u/‖u‖ ([`flat_to_state`]);
//! [`flat_to_state_jet`] does the same by scalar second-order jets (forward-mode
//! differentiation), as a reference. Then `[ω]× = RᵀṘ` and
//! `[ω̇]× = skew(RᵀR̈)`. This includes the drag derivatives (nothing neglected) and gives
//! the exact yaw-rate map, which for the Mellinger & Kumar construction is
//! `r = (p (z_b·x_c) + ψ̇ (y_b·y_c)) / (x_b·x_c)`, y_c = (−sin ψ, cos ψ, 0)
//! (from differentiating y_b·x_c = 0); the textbook `r ≈ ψ̇ (e_z·z_b)` is only an
//! approximation of it. For [`DragModel::None`] the rates equal the closed form
//! h = (m/T)(j − (z_b·j) z_b), p = −h·y_b, q = h·x_b.

use crate::simd::{vec3, Lanes};
use serde::{Deserialize, Serialize};
use std::ops::{Add, Div, Mul, Sub};
use thiserror::Error;

/// Standard gravity g (m/s²).
pub const GRAVITY_M_S2: f64 = 9.80665;

/// A 3-vector in SI units.
pub type Vec3 = [f64; 3];
/// A 3×3 matrix, row-major (`m[row][col]`).
pub type Mat3 = [[f64; 3]; 3];

/// Specific force (m/s²) below which the vehicle is treated as in free fall
/// (T → 0): the attitude is undetermined and [`FlatnessError::FreeFall`] is returned.
pub const FREE_FALL_SPECIFIC_FORCE_M_S2: f64 = 1e-6 * GRAVITY_M_S2;
/// Below this value of ‖z_b × x_c‖ (i.e. the thrust axis nearly along the heading
/// vector) the heading construction is singular: [`FlatnessError::HeadingSingular`].
pub const HEADING_SINGULARITY_TOL: f64 = 1e-6;

/// Small allocation-free 3-vector helpers: the scalar case of [`crate::simd`]'s lane
/// vectors.
pub mod v3 {
    use super::Vec3;
    use crate::simd::vec3;
    /// a + b
    #[inline]
    pub fn add(a: Vec3, b: Vec3) -> Vec3 {
        vec3::add(a, b)
    }
    /// a − b
    #[inline]
    pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
        vec3::sub(a, b)
    }
    /// k·a
    #[inline]
    pub fn scale(a: Vec3, k: f64) -> Vec3 {
        vec3::scale(a, k)
    }
    /// a·b
    #[inline]
    pub fn dot(a: Vec3, b: Vec3) -> f64 {
        vec3::dot(a, b)
    }
    /// a × b
    #[inline]
    pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
        vec3::cross(a, b)
    }
    /// ‖a‖
    #[inline]
    pub fn norm(a: Vec3) -> f64 {
        vec3::norm(a)
    }
    /// Elementwise product (diagonal matrix times vector).
    #[inline]
    pub fn mul_elem(a: Vec3, b: Vec3) -> Vec3 {
        vec3::mul_elem(a, b)
    }
    /// R·a for a row-major matrix.
    #[inline]
    pub fn mat_vec(r: &super::Mat3, a: Vec3) -> Vec3 {
        [dot(r[0], a), dot(r[1], a), dot(r[2], a)]
    }
    /// Rᵀ·a for a row-major matrix.
    #[inline]
    pub fn mat_t_vec(r: &super::Mat3, a: Vec3) -> Vec3 {
        [
            r[0][0] * a[0] + r[1][0] * a[1] + r[2][0] * a[2],
            r[0][1] * a[0] + r[1][1] * a[1] + r[2][1] * a[2],
            r[0][2] * a[0] + r[1][2] * a[1] + r[2][2] * a[2],
        ]
    }
    /// Column `j` of a row-major matrix.
    #[inline]
    pub fn column(r: &super::Mat3, j: usize) -> Vec3 {
        [r[0][j], r[1][j], r[2][j]]
    }
}

/// Aerodynamic drag model of the airframe (force on the vehicle, world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DragModel {
    /// No aerodynamic force besides thrust.
    #[default]
    None,
    /// Quadratic body drag `f_aero = −½ ρ C_dA ‖v_air‖ v_air`.
    Quadratic {
        /// Drag coefficient times reference area C_d·A (m²).
        cd_area_m2: f64,
    },
    /// Linear rotor drag of Faessler et al. (RA-L 2018), Eq. (1):
    /// `f_aero = −m · R D Rᵀ v_air`, D = diag(dx, dy, dz), coefficients **mass-normalized
    /// (1/s)** as in the paper. The attitude then follows the paper's construction
    /// (x_b ⊥ α = a + g e_z + dx v_air, y_b ⊥ β = a + g e_z + dy v_air, heading y_b ⊥ x_c)
    /// and the thrust is `T = m z_b·(a + g e_z + dz v_air)`. The paper's thrust-dependent
    /// k_h‖v_h‖² term is not included.
    LinearRotorDrag {
        /// Body-x drag coefficient (1/s).
        dx: f64,
        /// Body-y drag coefficient (1/s).
        dy: f64,
        /// Body-z drag coefficient (1/s).
        dz: f64,
    },
}

/// Rigid-body parameters of the airframe.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Airframe {
    /// Total mass m (kg).
    pub mass_kg: f64,
    /// Diagonal of the body inertia J = diag(Jxx, Jyy, Jzz) (kg·m²), FLU axes.
    pub inertia_kg_m2: Vec3,
    /// Aerodynamic drag model.
    pub drag: DragModel,
}

impl Airframe {
    /// The NeuroBEM quadrotor (Bauersfeld et al., RSS 2021): 0.752 kg (mass used for the
    /// published residuals), J = diag(0.0025, 0.0021, 0.0043) kg·m², with the given drag.
    pub fn neurobem(drag: DragModel) -> Self {
        Self {
            mass_kg: 0.752,
            inertia_kg_m2: [0.0025, 0.0021, 0.0043],
            drag,
        }
    }

    fn validate(&self) -> Result<(), FlatnessError> {
        let ok_mass = self.mass_kg.is_finite() && self.mass_kg > 0.0;
        let ok_j = self.inertia_kg_m2.iter().all(|j| j.is_finite() && *j > 0.0);
        let ok_drag = match self.drag {
            DragModel::None => true,
            DragModel::Quadratic { cd_area_m2 } => cd_area_m2.is_finite() && cd_area_m2 >= 0.0,
            DragModel::LinearRotorDrag { dx, dy, dz } => {
                [dx, dy, dz].iter().all(|d| d.is_finite() && *d >= 0.0)
            }
        };
        if ok_mass && ok_j && ok_drag {
            Ok(())
        } else {
            Err(FlatnessError::InvalidAirframe)
        }
    }
}

/// Ambient conditions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Environment {
    /// Wind velocity in the world frame (m/s), assumed constant over the evaluation.
    pub wind_m_s: Vec3,
    /// Air density ρ (kg/m³), see [`crate::atmosphere`].
    pub rho_kg_m3: f64,
}

impl Default for Environment {
    /// No wind, sea-level standard density 1.225 kg/m³.
    fn default() -> Self {
        Self {
            wind_m_s: [0.0; 3],
            rho_kg_m3: crate::atmosphere::SEA_LEVEL_DENSITY_KG_M3,
        }
    }
}

/// Flat output and derivatives at one instant (world ENU frame).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FlatState {
    /// Position p (m).
    pub pos_m: Vec3,
    /// Velocity v (m/s).
    pub vel_m_s: Vec3,
    /// Acceleration a (m/s²).
    pub acc_m_s2: Vec3,
    /// Jerk j (m/s³).
    pub jerk_m_s3: Vec3,
    /// Snap s (m/s⁴).
    pub snap_m_s4: Vec3,
    /// Yaw ψ (rad), heading of x_c = (cos ψ, sin ψ, 0).
    pub yaw_rad: f64,
    /// Yaw rate ψ̇ (rad/s).
    pub yaw_rate_rad_s: f64,
    /// Yaw acceleration ψ̈ (rad/s²).
    pub yaw_acc_rad_s2: f64,
}

/// Result of the flatness map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlatOutput {
    /// Collective thrust T (N), along +z_b.
    pub thrust_n: f64,
    /// Its time derivative Ṫ (N/s).
    pub thrust_rate_n_s: f64,
    /// Thrust axis z_b (world frame, unit).
    pub z_b: Vec3,
    /// Attitude R = [x_b y_b z_b] (row-major, body → world).
    pub rotation: Mat3,
    /// The same attitude as a unit quaternion (w, x, y, z).
    pub quaternion_wxyz: [f64; 4],
    /// Body rates ω = (p, q, r) (rad/s).
    pub body_rates_rad_s: Vec3,
    /// Body angular acceleration ω̇ (rad/s²).
    pub body_ang_acc_rad_s2: Vec3,
    /// Body torque τ = J ω̇ + ω × J ω (N·m), FLU axes.
    pub torque_nm: Vec3,
}

/// Required thrust and torques for a logged state with measured attitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasuredWrench {
    /// Collective thrust T = z_bᵀ (m(a + g e_z) − f_aero) (N).
    pub thrust_n: f64,
    /// Body torque τ = J ω̇ + ω × J ω (N·m).
    pub torque_nm: Vec3,
}

/// Errors of the flatness map.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum FlatnessError {
    /// The required specific force vanishes (free fall): attitude undetermined.
    #[error("required thrust {thrust_n} N is (near) zero or negative: free fall, attitude is undetermined")]
    FreeFall {
        /// Thrust magnitude found (N).
        thrust_n: f64,
    },
    /// The thrust axis is (nearly) parallel to the heading vector x_c.
    #[error("thrust axis is parallel to the heading direction (|z_b × x_c| = {cross_norm}): yaw is undefined")]
    HeadingSingular {
        /// ‖z_b × x_c‖ found.
        cross_norm: f64,
    },
    /// A non-finite value in the inputs.
    #[error("non-finite value in the flat state, wind or density")]
    NonFinite,
    /// Mass, inertia or drag parameters are not positive and finite.
    #[error(
        "airframe mass and inertia must be positive and finite, drag coefficients non-negative"
    )]
    InvalidAirframe,
    /// Air density must be positive and finite.
    #[error("air density {rho_kg_m3} kg/m³ must be positive and finite")]
    InvalidDensity {
        /// The offending density (kg/m³).
        rho_kg_m3: f64,
    },
}

// ---------------------------------------------------------------------------------------
// Second-order jets in time.

/// (value, first, second time derivative).
#[derive(Debug, Clone, Copy)]
struct Jet {
    v: f64,
    d: f64,
    dd: f64,
}

impl Jet {
    const fn new(v: f64, d: f64, dd: f64) -> Self {
        Self { v, d, dd }
    }
    const fn constant(v: f64) -> Self {
        Self::new(v, 0.0, 0.0)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        let d = self.d / (2.0 * s);
        let dd = (self.dd - 2.0 * d * d) / (2.0 * s);
        Self::new(s, d, dd)
    }
}

impl Add for Jet {
    type Output = Jet;
    #[inline(always)]
    fn add(self, o: Jet) -> Jet {
        Jet::new(self.v + o.v, self.d + o.d, self.dd + o.dd)
    }
}
impl Sub for Jet {
    type Output = Jet;
    #[inline(always)]
    fn sub(self, o: Jet) -> Jet {
        Jet::new(self.v - o.v, self.d - o.d, self.dd - o.dd)
    }
}
impl Mul for Jet {
    type Output = Jet;
    #[inline(always)]
    fn mul(self, o: Jet) -> Jet {
        Jet::new(
            self.v * o.v,
            self.d * o.v + self.v * o.d,
            self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        )
    }
}
impl Mul<f64> for Jet {
    type Output = Jet;
    #[inline(always)]
    fn mul(self, k: f64) -> Jet {
        Jet::new(self.v * k, self.d * k, self.dd * k)
    }
}
impl Div for Jet {
    type Output = Jet;
    #[inline(always)]
    fn div(self, o: Jet) -> Jet {
        let q = self.v / o.v;
        let qd = (self.d - q * o.d) / o.v;
        let qdd = (self.dd - 2.0 * qd * o.d - q * o.dd) / o.v;
        Jet::new(q, qd, qdd)
    }
}

type JVec = [Jet; 3];

#[inline(always)]
fn jvec(v: Vec3, d: Vec3, dd: Vec3) -> JVec {
    [
        Jet::new(v[0], d[0], dd[0]),
        Jet::new(v[1], d[1], dd[1]),
        Jet::new(v[2], d[2], dd[2]),
    ]
}
#[inline(always)]
fn jadd(a: JVec, b: JVec) -> JVec {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
fn jscale(a: JVec, k: Jet) -> JVec {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline(always)]
fn jscale_f(a: JVec, k: f64) -> JVec {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline(always)]
fn jdiv(a: JVec, k: Jet) -> JVec {
    // One division: a · (1/k), with 1/k = (q, −k̇q², 2k̇²q³ − k̈q²), q = 1/k.
    let q = 1.0 / k.v;
    let q2 = q * q;
    let r = Jet::new(q, -k.d * q2, (2.0 * k.d * k.d * q - k.dd) * q2);
    [a[0] * r, a[1] * r, a[2] * r]
}
#[inline(always)]
fn jdot(a: JVec, b: JVec) -> Jet {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
fn jcross(a: JVec, b: JVec) -> JVec {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline(always)]
fn jnorm(a: JVec) -> Jet {
    jdot(a, a).sqrt()
}
#[inline(always)]
fn val(a: JVec) -> Vec3 {
    [a[0].v, a[1].v, a[2].v]
}
#[inline(always)]
fn der(a: JVec) -> Vec3 {
    [a[0].d, a[1].d, a[2].d]
}
#[inline(always)]
fn der2(a: JVec) -> Vec3 {
    [a[0].dd, a[1].dd, a[2].dd]
}

// ---------------------------------------------------------------------------------------

/// Rigid-body torque (Euler's equation) `τ = J ω̇ + ω × J ω` (N·m) for a diagonal inertia.
pub fn rigid_body_torque_nm(
    inertia_kg_m2: Vec3,
    body_rates_rad_s: Vec3,
    body_ang_acc_rad_s2: Vec3,
) -> Vec3 {
    rigid_body_torque(inertia_kg_m2, body_rates_rad_s, body_ang_acc_rad_s2)
}

/// [`rigid_body_torque_nm`] on any lanes.
#[inline(always)]
fn rigid_body_torque<F: Lanes>(inertia: [F; 3], rates: [F; 3], ang_acc: [F; 3]) -> [F; 3] {
    let jw = vec3::mul_elem(inertia, rates);
    vec3::add(vec3::mul_elem(inertia, ang_acc), vec3::cross(rates, jw))
}

/// Aerodynamic force on the vehicle (N, world frame) for air-relative velocity
/// `v_air_m_s = v − wind` and attitude `rotation` (only used by
/// [`DragModel::LinearRotorDrag`]).
pub fn aero_force_n(airframe: &Airframe, rho_kg_m3: f64, v_air_m_s: Vec3, rotation: &Mat3) -> Vec3 {
    match airframe.drag {
        DragModel::None => [0.0; 3],
        DragModel::Quadratic { cd_area_m2 } => v3::scale(
            v_air_m_s,
            -0.5 * rho_kg_m3 * cd_area_m2 * v3::norm(v_air_m_s),
        ),
        DragModel::LinearRotorDrag { dx, dy, dz } => {
            let body = v3::mat_t_vec(rotation, v_air_m_s);
            let drag_body = v3::mul_elem([dx, dy, dz], body);
            v3::scale(v3::mat_vec(rotation, drag_body), -airframe.mass_kg)
        }
    }
}

/// The flatness map (Mellinger & Kumar 2011; Faessler et al. 2018 for rotor drag):
/// thrust T, attitude R, body rates ω, angular acceleration ω̇ and torque
/// τ = J ω̇ + ω × J ω from the flat state. See the module docs for the construction and
/// the exact differentiation, here in closed form (the derivative rules of the cross
/// product and of the unit vector u/‖u‖ applied to whole vectors; equal to round-off
/// to the jet evaluation [`flat_to_state_jet`]). Allocation-free.
///
/// Errors: [`FlatnessError::FreeFall`] when the required specific force vanishes
/// (T → 0), [`FlatnessError::HeadingSingular`] when z_b ∥ x_c — no NaN is ever
/// returned for finite inputs.
pub fn flat_to_state(
    state: &FlatState,
    airframe: &Airframe,
    env: &Environment,
) -> Result<FlatOutput, FlatnessError> {
    check_inputs(state, airframe, env)?;
    let c = flat_core(state, airframe, env)?;
    Ok(FlatOutput {
        thrust_n: c.thrust_n,
        thrust_rate_n_s: c.thrust_rate_n_s,
        z_b: v3::column(&c.rotation, 2),
        rotation: c.rotation,
        quaternion_wxyz: quaternion_from_rotation(&c.rotation),
        body_rates_rad_s: c.body_rates_rad_s,
        body_ang_acc_rad_s2: c.body_ang_acc_rad_s2,
        torque_nm: c.torque_nm,
    })
}

/// Validation of [`flat_to_state`]'s inputs: airframe, density, finite values.
fn check_inputs(
    state: &FlatState,
    airframe: &Airframe,
    env: &Environment,
) -> Result<(), FlatnessError> {
    airframe.validate()?;
    if !(env.rho_kg_m3.is_finite() && env.rho_kg_m3 > 0.0) {
        return Err(FlatnessError::InvalidDensity {
            rho_kg_m3: env.rho_kg_m3,
        });
    }
    let finite = |v: Vec3| v.iter().all(|x| x.is_finite());
    if !(finite(state.vel_m_s)
        && finite(state.acc_m_s2)
        && finite(state.jerk_m_s3)
        && finite(state.snap_m_s4)
        && finite(env.wind_m_s)
        && state.yaw_rad.is_finite()
        && state.yaw_rate_rad_s.is_finite()
        && state.yaw_acc_rad_s2.is_finite())
    {
        return Err(FlatnessError::NonFinite);
    }
    Ok(())
}

/// [`flat_to_state`] without the quaternion (for the per-sample chain of
/// [`crate::check`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FlatCore {
    pub thrust_n: f64,
    pub thrust_rate_n_s: f64,
    pub rotation: Mat3,
    pub body_rates_rad_s: Vec3,
    pub body_ang_acc_rad_s2: Vec3,
    pub torque_nm: Vec3,
}

/// A world vector and its first two time derivatives, on lanes.
#[derive(Debug, Clone, Copy)]
struct VJet<F> {
    v: [F; 3],
    d: [F; 3],
    dd: [F; 3],
}

impl<F: Lanes> VJet<F> {
    #[inline(always)]
    fn add_scaled(self, o: VJet<F>, k: F) -> VJet<F> {
        VJet {
            v: vec3::add(self.v, vec3::scale(o.v, k)),
            d: vec3::add(self.d, vec3::scale(o.d, k)),
            dd: vec3::add(self.dd, vec3::scale(o.dd, k)),
        }
    }

    /// Per lane: `if m { a } else { b }`.
    #[inline(always)]
    fn select(m: F::Mask, a: VJet<F>, b: VJet<F>) -> VJet<F> {
        let s = |x: [F; 3], y: [F; 3]| -> [F; 3] {
            [
                F::select(m, x[0], y[0]),
                F::select(m, x[1], y[1]),
                F::select(m, x[2], y[2]),
            ]
        };
        VJet {
            v: s(a.v, b.v),
            d: s(a.d, b.d),
            dd: s(a.dd, b.dd),
        }
    }
}

/// (a × b) with derivatives: (a×b)˙ = ȧ×b + a×ḃ, (a×b)¨ = ä×b + 2ȧ×ḃ + a×b̈.
#[inline(always)]
fn vj_cross<F: Lanes>(a: &VJet<F>, b: &VJet<F>) -> VJet<F> {
    VJet {
        v: vec3::cross(a.v, b.v),
        d: vec3::add(vec3::cross(a.d, b.v), vec3::cross(a.v, b.d)),
        dd: vec3::add(
            vec3::add(vec3::cross(a.dd, b.v), vec3::cross(a.v, b.dd)),
            vec3::scale(vec3::cross(a.d, b.d), F::splat(2.0)),
        ),
    }
}

/// u/‖u‖ with derivatives: with s = ‖u‖, n = u/s, ṡ = n·u̇,
/// ṅ = (u̇ − ṡ n)/s, s̈ = n·ü + s‖ṅ‖², n̈ = (ü − s̈ n − 2ṡ ṅ)/s.
#[inline(always)]
fn vj_normalize<F: Lanes>(u: &VJet<F>) -> VJet<F> {
    let s = vec3::norm(u.v);
    let inv = F::splat(1.0) / s;
    let n = vec3::scale(u.v, inv);
    let sd = vec3::dot(n, u.d);
    let nd = vec3::scale(vec3::sub(u.d, vec3::scale(n, sd)), inv);
    let sdd = vec3::dot(n, u.dd) + s * vec3::dot(nd, nd);
    let ndd = vec3::scale(
        vec3::sub(
            vec3::sub(u.dd, vec3::scale(n, sdd)),
            vec3::scale(nd, F::splat(2.0) * sd),
        ),
        inv,
    );
    VJet {
        v: n,
        d: nd,
        dd: ndd,
    }
}

/// The inputs of [`flat_core_lanes`]: a flat state's derivatives on lanes, with
/// sin ψ and cos ψ computed by the caller.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FlatLanes<F> {
    pub vel_m_s: [F; 3],
    pub acc_m_s2: [F; 3],
    pub jerk_m_s3: [F; 3],
    pub snap_m_s4: [F; 3],
    pub sin_yaw: F,
    pub cos_yaw: F,
    pub yaw_rate_rad_s: F,
    pub yaw_acc_rad_s2: F,
}

/// The outputs of [`flat_core_lanes`] and the quantities of its regularity tests.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CoreLanes<F: Lanes> {
    thrust_n: F,
    thrust_rate_n_s: F,
    x_b: [F; 3],
    y_b: [F; 3],
    z_b: [F; 3],
    rates: [F; 3],
    ang_acc: [F; 3],
    torque: [F; 3],
    /// ‖β‖ and ‖α‖ (for [`DragModel::None`] and `Quadratic`, β = α).
    beta_norm: F,
    alpha_norm: F,
    /// ‖β × x_c‖, and ‖y_b × α‖ for [`DragModel::LinearRotorDrag`] (else ‖α‖).
    y_norm: F,
    x_norm: F,
    /// ‖β‖ or ‖α‖ below [`FREE_FALL_SPECIFIC_FORCE_M_S2`].
    pub free_fall: F::Mask,
    /// y_b (or x_b) undefined: the heading along the thrust axis.
    pub y_singular: F::Mask,
    pub x_singular: F::Mask,
    /// Thrust below m·[`FREE_FALL_SPECIFIC_FORCE_M_S2`].
    pub low_thrust: F::Mask,
}

impl<F: Lanes> CoreLanes<F> {
    /// Lane `l`'s outputs (meaningful where no test of that lane failed).
    #[inline(always)]
    pub(crate) fn lane(&self, l: usize) -> FlatCore {
        let v = |a: [F; 3]| [a[0].lane(l), a[1].lane(l), a[2].lane(l)];
        let (xb, yb, zb) = (v(self.x_b), v(self.y_b), v(self.z_b));
        FlatCore {
            thrust_n: self.thrust_n.lane(l),
            thrust_rate_n_s: self.thrust_rate_n_s.lane(l),
            rotation: [
                [xb[0], yb[0], zb[0]],
                [xb[1], yb[1], zb[1]],
                [xb[2], yb[2], zb[2]],
            ],
            body_rates_rad_s: v(self.rates),
            body_ang_acc_rad_s2: v(self.ang_acc),
            torque_nm: v(self.torque),
        }
    }

    /// Whether lane `l` failed a regularity test.
    #[inline(always)]
    pub(crate) fn irregular(&self, l: usize) -> bool {
        F::mask_lane(
            self.free_fall | self.y_singular | self.x_singular | self.low_thrust,
            l,
        )
    }
}

/// The closed-form flatness map without input validation (callers check the
/// airframe, density and finiteness once; see [`flat_to_state`]).
#[inline]
pub(crate) fn flat_core(
    state: &FlatState,
    airframe: &Airframe,
    env: &Environment,
) -> Result<FlatCore, FlatnessError> {
    let (sin_yaw, cos_yaw) = state.yaw_rad.sin_cos();
    let c = flat_core_lanes(
        &FlatLanes {
            vel_m_s: state.vel_m_s,
            acc_m_s2: state.acc_m_s2,
            jerk_m_s3: state.jerk_m_s3,
            snap_m_s4: state.snap_m_s4,
            sin_yaw,
            cos_yaw,
            yaw_rate_rad_s: state.yaw_rate_rad_s,
            yaw_acc_rad_s2: state.yaw_acc_rad_s2,
        },
        airframe,
        env,
    );
    if c.free_fall {
        return Err(FlatnessError::FreeFall {
            thrust_n: airframe.mass_kg * c.beta_norm,
        });
    }
    if c.y_singular {
        return Err(FlatnessError::HeadingSingular {
            cross_norm: c.y_norm / c.beta_norm,
        });
    }
    if c.x_singular {
        return Err(FlatnessError::HeadingSingular {
            cross_norm: c.x_norm / c.alpha_norm,
        });
    }
    if c.low_thrust {
        return Err(FlatnessError::FreeFall {
            thrust_n: c.thrust_n,
        });
    }
    Ok(c.lane(0))
}

/// The flatness map on any lanes ([`flat_core`] on one, `lanes::flat_core_x4` on four
/// samples): every vector of the attitude construction carried with its first two
/// time derivatives, in closed form. A lane's outputs are meaningful only where its
/// regularity tests passed ([`CoreLanes::irregular`]).
#[inline(always)]
pub(crate) fn flat_core_lanes<F: Lanes>(
    state: &FlatLanes<F>,
    airframe: &Airframe,
    env: &Environment,
) -> CoreLanes<F> {
    let m = F::splat(airframe.mass_kg);
    // Air-relative velocity u = v − wind (wind constant): u̇ = a, ü = j.
    let u = VJet {
        v: vec3::sub(state.vel_m_s, env.wind_m_s.map(F::splat)),
        d: state.acc_m_s2,
        dd: state.jerk_m_s3,
    };
    // a + g e_z with derivatives (j, snap).
    let mut base = VJet {
        v: state.acc_m_s2,
        d: state.jerk_m_s3,
        dd: state.snap_m_s4,
    };
    base.v[2] = base.v[2] + F::splat(GRAVITY_M_S2);

    let (alpha, beta, gamma) = match airframe.drag {
        DragModel::None => (base, base, base),
        DragModel::Quadratic { cd_area_m2 } => {
            // −f_aero/m = k ‖u‖u, k = ½ρC_dA/m; ‖u‖u is C¹ at u = 0 but not C²: there
            // it is taken as zero with zero derivatives (documented regularization).
            let k = 0.5 * env.rho_kg_m3 * cd_area_m2 / airframe.mass_kg;
            let t = if k > 0.0 {
                // s = ‖u‖: ṡ = u·u̇/s, s̈ = (u̇·u̇ + u·ü − ṡ²)/s; (s u)˙ = ṡu + su̇,
                // (s u)¨ = s̈u + 2ṡu̇ + sü.
                let speed = vec3::norm(u.v);
                let sd = vec3::dot(u.v, u.d) / speed;
                let sdd = (vec3::dot(u.d, u.d) + vec3::dot(u.v, u.dd) - sd * sd) / speed;
                let f = VJet {
                    v: vec3::scale(u.v, speed),
                    d: vec3::add(vec3::scale(u.v, sd), vec3::scale(u.d, speed)),
                    dd: vec3::add(
                        vec3::add(vec3::scale(u.v, sdd), vec3::scale(u.d, F::splat(2.0) * sd)),
                        vec3::scale(u.dd, speed),
                    ),
                };
                let moving = speed.gt(F::splat(1e-9));
                VJet::select(moving, base.add_scaled(f, F::splat(k)), base)
            } else {
                base
            };
            (t, t, t)
        }
        DragModel::LinearRotorDrag { dx, dy, dz } => (
            base.add_scaled(u, F::splat(dx)),
            base.add_scaled(u, F::splat(dy)),
            base.add_scaled(u, F::splat(dz)),
        ),
    };

    let ff = F::splat(FREE_FALL_SPECIFIC_FORCE_M_S2);
    let beta_norm = vec3::norm(beta.v);
    let alpha_norm = vec3::norm(alpha.v);
    let free_fall = beta_norm.lt(ff) | alpha_norm.lt(ff);

    // Heading vector x_c = (cos ψ, sin ψ, 0) with derivatives.
    let (sn, cs) = (state.sin_yaw, state.cos_yaw);
    let w = state.yaw_rate_rad_s;
    let wd = state.yaw_acc_rad_s2;
    let zero = F::splat(0.0);
    let x_c = VJet {
        v: [cs, sn, zero],
        d: [-sn * w, cs * w, zero],
        dd: [-cs * w * w - sn * wd, -sn * w * w + cs * wd, zero],
    };

    // y_b = β × x_c / ‖·‖ (≡ z_b × x_c / ‖·‖ when β ∥ z_b).
    let tol = F::splat(HEADING_SINGULARITY_TOL);
    let y_raw = vj_cross(&beta, &x_c);
    let y_norm = vec3::norm(y_raw.v);
    let y_singular = y_norm.lt(tol * beta_norm);
    let y_b = vj_normalize(&y_raw);
    let (x_b, z_b, x_norm, x_singular) =
        if matches!(airframe.drag, DragModel::LinearRotorDrag { .. }) {
            // x_b = y_b × α / ‖·‖ (≡ y_b × z_b).
            let x_raw = vj_cross(&y_b, &alpha);
            let x_norm = vec3::norm(x_raw.v);
            let x_b = vj_normalize(&x_raw);
            (
                x_b,
                vj_cross(&x_b, &y_b),
                x_norm,
                x_norm.lt(tol * alpha_norm),
            )
        } else {
            // α = β: y_b ⊥ α, so y_b × α / ‖·‖ = y_b × z_b with z_b = α/‖α‖ (the same
            // frame, one cross product fewer; ‖y_b × α‖ = ‖α‖ is never singular).
            let z_b = vj_normalize(&alpha);
            (
                vj_cross(&y_b, &z_b),
                z_b,
                alpha_norm,
                F::mask_from_fn(|_| false),
            )
        };
    let thrust = m * vec3::dot(z_b.v, gamma.v);
    let low_thrust = thrust.lt(m * ff);
    let thrust_rate = m * (vec3::dot(z_b.d, gamma.v) + vec3::dot(z_b.v, gamma.d));

    let (xb, yb, zb) = (x_b.v, y_b.v, z_b.v);
    let (xd, yd, zd) = (x_b.d, y_b.d, z_b.d);
    let (xdd, ydd, zdd) = (x_b.dd, y_b.dd, z_b.dd);
    // [ω]× = RᵀṘ (antisymmetric part), [ω̇]× = skew(RᵀR̈).
    let half = F::splat(0.5);
    let rates = [
        half * (vec3::dot(zb, yd) - vec3::dot(yb, zd)),
        half * (vec3::dot(xb, zd) - vec3::dot(zb, xd)),
        half * (vec3::dot(yb, xd) - vec3::dot(xb, yd)),
    ];
    let ang_acc = [
        half * (vec3::dot(zb, ydd) - vec3::dot(yb, zdd)),
        half * (vec3::dot(xb, zdd) - vec3::dot(zb, xdd)),
        half * (vec3::dot(yb, xdd) - vec3::dot(xb, ydd)),
    ];
    CoreLanes {
        thrust_n: thrust,
        thrust_rate_n_s: thrust_rate,
        x_b: xb,
        y_b: yb,
        z_b: zb,
        rates,
        ang_acc,
        torque: rigid_body_torque(airframe.inertia_kg_m2.map(F::splat), rates, ang_acc),
        beta_norm,
        alpha_norm,
        y_norm,
        x_norm,
        free_fall,
        y_singular,
        x_singular,
        low_thrust,
    }
}

/// Validates what [`flat_core`] assumes once for a whole series: airframe and density.
pub(crate) fn check_airframe_env(
    airframe: &Airframe,
    env: &Environment,
) -> Result<(), FlatnessError> {
    airframe.validate()?;
    if !(env.rho_kg_m3.is_finite() && env.rho_kg_m3 > 0.0) {
        return Err(FlatnessError::InvalidDensity {
            rho_kg_m3: env.rho_kg_m3,
        });
    }
    Ok(())
}

/// Reference implementation of [`flat_to_state`] by second-order jets (forward-mode
/// differentiation of every scalar operation): the same construction, kept to test
/// the closed form against (they agree to round-off). Slower; same errors.
pub fn flat_to_state_jet(
    state: &FlatState,
    airframe: &Airframe,
    env: &Environment,
) -> Result<FlatOutput, FlatnessError> {
    airframe.validate()?;
    if !(env.rho_kg_m3.is_finite() && env.rho_kg_m3 > 0.0) {
        return Err(FlatnessError::InvalidDensity {
            rho_kg_m3: env.rho_kg_m3,
        });
    }
    let finite = |v: Vec3| v.iter().all(|x| x.is_finite());
    if !(finite(state.vel_m_s)
        && finite(state.acc_m_s2)
        && finite(state.jerk_m_s3)
        && finite(state.snap_m_s4)
        && finite(env.wind_m_s)
        && state.yaw_rad.is_finite()
        && state.yaw_rate_rad_s.is_finite()
        && state.yaw_acc_rad_s2.is_finite())
    {
        return Err(FlatnessError::NonFinite);
    }
    let m = airframe.mass_kg;

    // Air-relative velocity u = v − wind (wind constant): u̇ = a, ü = j.
    let u = jvec(
        v3::sub(state.vel_m_s, env.wind_m_s),
        state.acc_m_s2,
        state.jerk_m_s3,
    );
    // a + g e_z with derivatives (j, snap).
    let mut base = jvec(state.acc_m_s2, state.jerk_m_s3, state.snap_m_s4);
    base[2] = base[2] + Jet::constant(GRAVITY_M_S2);

    // Mass-normalized specific-force vectors α (x_b ⊥ α), β (y_b ⊥ β), γ (T = m z_b·γ).
    let (alpha, beta, gamma) = match airframe.drag {
        DragModel::None => (base, base, base),
        DragModel::Quadratic { cd_area_m2 } => {
            // −f_aero/m = (½ρC_dA/m) ‖u‖ u; ‖u‖u is C¹ at u = 0 but not C²: there it is
            // taken as zero with zero derivatives (documented regularization).
            let k = 0.5 * env.rho_kg_m3 * cd_area_m2 / m;
            let speed = v3::norm(val(u));
            let t = if speed > 1e-9 && k > 0.0 {
                jadd(base, jscale(jscale_f(u, k), jnorm(u)))
            } else {
                base
            };
            (t, t, t)
        }
        DragModel::LinearRotorDrag { dx, dy, dz } => (
            jadd(base, jscale_f(u, dx)),
            jadd(base, jscale_f(u, dy)),
            jadd(base, jscale_f(u, dz)),
        ),
    };

    let beta_norm = v3::norm(val(beta));
    if beta_norm < FREE_FALL_SPECIFIC_FORCE_M_S2
        || v3::norm(val(alpha)) < FREE_FALL_SPECIFIC_FORCE_M_S2
    {
        return Err(FlatnessError::FreeFall {
            thrust_n: m * beta_norm,
        });
    }

    // Heading vector x_c = (cos ψ, sin ψ, 0) as a jet.
    let (s, c) = state.yaw_rad.sin_cos();
    let w = state.yaw_rate_rad_s;
    let wd = state.yaw_acc_rad_s2;
    let x_c = [
        Jet::new(c, -s * w, -c * w * w - s * wd),
        Jet::new(s, c * w, -s * w * w + c * wd),
        Jet::constant(0.0),
    ];

    // y_b = β × x_c / ‖·‖ (≡ z_b × x_c / ‖·‖ when β ∥ z_b).
    let y_raw = jcross(beta, x_c);
    let y_norm = jnorm(y_raw);
    if y_norm.v < HEADING_SINGULARITY_TOL * beta_norm {
        return Err(FlatnessError::HeadingSingular {
            cross_norm: y_norm.v / beta_norm,
        });
    }
    let y_b = jdiv(y_raw, y_norm);
    // x_b = y_b × α / ‖·‖ (≡ y_b × z_b).
    let x_raw = jcross(y_b, alpha);
    let x_norm = jnorm(x_raw);
    if x_norm.v < HEADING_SINGULARITY_TOL * v3::norm(val(alpha)) {
        return Err(FlatnessError::HeadingSingular {
            cross_norm: x_norm.v / v3::norm(val(alpha)),
        });
    }
    let x_b = jdiv(x_raw, x_norm);
    let z_b = jcross(x_b, y_b);
    let thrust = jdot(z_b, gamma) * m;
    if thrust.v < m * FREE_FALL_SPECIFIC_FORCE_M_S2 {
        return Err(FlatnessError::FreeFall { thrust_n: thrust.v });
    }

    let (xb, yb, zb) = (val(x_b), val(y_b), val(z_b));
    let (xd, yd, zd) = (der(x_b), der(y_b), der(z_b));
    let (xdd, ydd, zdd) = (der2(x_b), der2(y_b), der2(z_b));
    // [ω]× = RᵀṘ (antisymmetric part), [ω̇]× = skew(RᵀR̈).
    let rates = [
        0.5 * (v3::dot(zb, yd) - v3::dot(yb, zd)),
        0.5 * (v3::dot(xb, zd) - v3::dot(zb, xd)),
        0.5 * (v3::dot(yb, xd) - v3::dot(xb, yd)),
    ];
    let ang_acc = [
        0.5 * (v3::dot(zb, ydd) - v3::dot(yb, zdd)),
        0.5 * (v3::dot(xb, zdd) - v3::dot(zb, xdd)),
        0.5 * (v3::dot(yb, xdd) - v3::dot(xb, ydd)),
    ];
    let rotation = [
        [xb[0], yb[0], zb[0]],
        [xb[1], yb[1], zb[1]],
        [xb[2], yb[2], zb[2]],
    ];
    Ok(FlatOutput {
        thrust_n: thrust.v,
        thrust_rate_n_s: thrust.d,
        z_b: zb,
        rotation,
        quaternion_wxyz: quaternion_from_rotation(&rotation),
        body_rates_rad_s: rates,
        body_ang_acc_rad_s2: ang_acc,
        torque_nm: rigid_body_torque_nm(airframe.inertia_kg_m2, rates, ang_acc),
    })
}

/// Thrust and torques required by a *logged* state whose attitude and rates are
/// measured (for validation against flight logs): `T = z_bᵀ (m(a + g e_z) − f_aero)`
/// with z_b the third column of the measured `rotation`, f_aero from [`aero_force_n`]
/// at the measured attitude, and `τ = J ω̇ + ω × J ω` with the measured body rates and
/// angular acceleration. World-frame `vel_m_s`, `acc_m_s2` (kinematic acceleration,
/// gravity *not* included).
pub fn wrench_from_measured(
    airframe: &Airframe,
    env: &Environment,
    vel_m_s: Vec3,
    acc_m_s2: Vec3,
    rotation: &Mat3,
    body_rates_rad_s: Vec3,
    body_ang_acc_rad_s2: Vec3,
) -> Result<MeasuredWrench, FlatnessError> {
    airframe.validate()?;
    let z_b = v3::column(rotation, 2);
    let v_air = v3::sub(vel_m_s, env.wind_m_s);
    let f_aero = aero_force_n(airframe, env.rho_kg_m3, v_air, rotation);
    let mut t = v3::scale(acc_m_s2, airframe.mass_kg);
    t[2] += airframe.mass_kg * GRAVITY_M_S2;
    let thrust_n = v3::dot(z_b, v3::sub(t, f_aero));
    let torque_nm = rigid_body_torque_nm(
        airframe.inertia_kg_m2,
        body_rates_rad_s,
        body_ang_acc_rad_s2,
    );
    if !thrust_n.is_finite() || !torque_nm.iter().all(|x| x.is_finite()) {
        return Err(FlatnessError::NonFinite);
    }
    Ok(MeasuredWrench {
        thrust_n,
        torque_nm,
    })
}

/// Unit quaternion (w, x, y, z), Hamilton convention, of a rotation matrix
/// (Shepperd's method, numerically stable for all rotations); sign chosen so w ≥ 0.
pub fn quaternion_from_rotation(r: &Mat3) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > r[0][0].max(r[1][1]).max(r[2][2]) {
        let s = 2.0 * (1.0 + tr).sqrt();
        [
            0.25 * s,
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
        ]
    } else if r[0][0] >= r[1][1] && r[0][0] >= r[2][2] {
        let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt();
        [
            (r[2][1] - r[1][2]) / s,
            0.25 * s,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
        ]
    } else if r[1][1] >= r[2][2] {
        let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt();
        [
            (r[0][2] - r[2][0]) / s,
            (r[0][1] + r[1][0]) / s,
            0.25 * s,
            (r[1][2] + r[2][1]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt();
        [
            (r[1][0] - r[0][1]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            0.25 * s,
        ]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [
        sign * q[0] / n,
        sign * q[1] / n,
        sign * q[2] / n,
        sign * q[3] / n,
    ]
}

/// Rotation matrix of a quaternion (w, x, y, z) (Hamilton, body → world). The input
/// is normalized first; a zero quaternion gives the identity.
pub fn rotation_from_quaternion(q_wxyz: [f64; 4]) -> Mat3 {
    let n = q_wxyz.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n.is_nan() || n <= 0.0 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let [w, x, y, z] = q_wxyz.map(|c| c / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}
