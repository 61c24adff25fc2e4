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

/// Small allocation-free 3-vector helpers.
pub mod v3 {
    use super::Vec3;
    /// a + b
    #[inline]
    pub fn add(a: Vec3, b: Vec3) -> Vec3 {
        [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
    }
    /// a − b
    #[inline]
    pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }
    /// k·a
    #[inline]
    pub fn scale(a: Vec3, k: f64) -> Vec3 {
        [k * a[0], k * a[1], k * a[2]]
    }
    /// a·b
    #[inline]
    pub fn dot(a: Vec3, b: Vec3) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    /// a × b
    #[inline]
    pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    /// ‖a‖
    #[inline]
    pub fn norm(a: Vec3) -> f64 {
        dot(a, a).sqrt()
    }
    /// Elementwise product (diagonal matrix times vector).
    #[inline]
    pub fn mul_elem(a: Vec3, b: Vec3) -> Vec3 {
        [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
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
    let jw = v3::mul_elem(inertia_kg_m2, body_rates_rad_s);
    v3::add(
        v3::mul_elem(inertia_kg_m2, body_ang_acc_rad_s2),
        v3::cross(body_rates_rad_s, jw),
    )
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

/// A world vector and its first two time derivatives.
#[derive(Debug, Clone, Copy)]
struct VJet {
    v: Vec3,
    d: Vec3,
    dd: Vec3,
}

impl VJet {
    #[inline(always)]
    fn add_scaled(self, o: VJet, k: f64) -> VJet {
        VJet {
            v: v3::add(self.v, v3::scale(o.v, k)),
            d: v3::add(self.d, v3::scale(o.d, k)),
            dd: v3::add(self.dd, v3::scale(o.dd, k)),
        }
    }
}

/// (a × b) with derivatives: (a×b)˙ = ȧ×b + a×ḃ, (a×b)¨ = ä×b + 2ȧ×ḃ + a×b̈.
#[inline(always)]
fn vj_cross(a: &VJet, b: &VJet) -> VJet {
    VJet {
        v: v3::cross(a.v, b.v),
        d: v3::add(v3::cross(a.d, b.v), v3::cross(a.v, b.d)),
        dd: v3::add(
            v3::add(v3::cross(a.dd, b.v), v3::cross(a.v, b.dd)),
            v3::scale(v3::cross(a.d, b.d), 2.0),
        ),
    }
}

/// u/‖u‖ with derivatives, and ‖u‖: with s = ‖u‖, n = u/s, ṡ = n·u̇,
/// ṅ = (u̇ − ṡ n)/s, s̈ = n·ü + s‖ṅ‖², n̈ = (ü − s̈ n − 2ṡ ṅ)/s.
#[inline(always)]
fn vj_normalize(u: &VJet) -> (VJet, f64) {
    let s = v3::norm(u.v);
    let inv = 1.0 / s;
    let n = v3::scale(u.v, inv);
    let sd = v3::dot(n, u.d);
    let nd = v3::scale(v3::sub(u.d, v3::scale(n, sd)), inv);
    let sdd = v3::dot(n, u.dd) + s * v3::dot(nd, nd);
    let ndd = v3::scale(
        v3::sub(v3::sub(u.dd, v3::scale(n, sdd)), v3::scale(nd, 2.0 * sd)),
        inv,
    );
    (
        VJet {
            v: n,
            d: nd,
            dd: ndd,
        },
        s,
    )
}

/// The closed-form flatness map without input validation (callers check the
/// airframe, density and finiteness once; see [`flat_to_state`]).
#[inline]
pub(crate) fn flat_core(
    state: &FlatState,
    airframe: &Airframe,
    env: &Environment,
) -> Result<FlatCore, FlatnessError> {
    let m = airframe.mass_kg;
    // Air-relative velocity u = v − wind (wind constant): u̇ = a, ü = j.
    let u = VJet {
        v: v3::sub(state.vel_m_s, env.wind_m_s),
        d: state.acc_m_s2,
        dd: state.jerk_m_s3,
    };
    // a + g e_z with derivatives (j, snap).
    let mut base = VJet {
        v: state.acc_m_s2,
        d: state.jerk_m_s3,
        dd: state.snap_m_s4,
    };
    base.v[2] += GRAVITY_M_S2;

    let (alpha, beta, gamma) = match airframe.drag {
        DragModel::None => (base, base, base),
        DragModel::Quadratic { cd_area_m2 } => {
            // −f_aero/m = k ‖u‖u, k = ½ρC_dA/m; ‖u‖u is C¹ at u = 0 but not C²: there
            // it is taken as zero with zero derivatives (documented regularization).
            let k = 0.5 * env.rho_kg_m3 * cd_area_m2 / m;
            let speed = v3::norm(u.v);
            let t = if speed > 1e-9 && k > 0.0 {
                // s = ‖u‖: ṡ = u·u̇/s, s̈ = (u̇·u̇ + u·ü − ṡ²)/s; (s u)˙ = ṡu + su̇,
                // (s u)¨ = s̈u + 2ṡu̇ + sü.
                let sd = v3::dot(u.v, u.d) / speed;
                let sdd = (v3::dot(u.d, u.d) + v3::dot(u.v, u.dd) - sd * sd) / speed;
                let f = VJet {
                    v: v3::scale(u.v, speed),
                    d: v3::add(v3::scale(u.v, sd), v3::scale(u.d, speed)),
                    dd: v3::add(
                        v3::add(v3::scale(u.v, sdd), v3::scale(u.d, 2.0 * sd)),
                        v3::scale(u.dd, speed),
                    ),
                };
                base.add_scaled(f, k)
            } else {
                base
            };
            (t, t, t)
        }
        DragModel::LinearRotorDrag { dx, dy, dz } => (
            base.add_scaled(u, dx),
            base.add_scaled(u, dy),
            base.add_scaled(u, dz),
        ),
    };

    let beta_norm = v3::norm(beta.v);
    let alpha_norm = v3::norm(alpha.v);
    if beta_norm < FREE_FALL_SPECIFIC_FORCE_M_S2 || alpha_norm < FREE_FALL_SPECIFIC_FORCE_M_S2 {
        return Err(FlatnessError::FreeFall {
            thrust_n: m * beta_norm,
        });
    }

    // Heading vector x_c = (cos ψ, sin ψ, 0) with derivatives.
    let (sn, cs) = state.yaw_rad.sin_cos();
    let w = state.yaw_rate_rad_s;
    let wd = state.yaw_acc_rad_s2;
    let x_c = VJet {
        v: [cs, sn, 0.0],
        d: [-sn * w, cs * w, 0.0],
        dd: [-cs * w * w - sn * wd, -sn * w * w + cs * wd, 0.0],
    };

    // y_b = β × x_c / ‖·‖ (≡ z_b × x_c / ‖·‖ when β ∥ z_b).
    let y_raw = vj_cross(&beta, &x_c);
    let y_norm = v3::norm(y_raw.v);
    if y_norm < HEADING_SINGULARITY_TOL * beta_norm {
        return Err(FlatnessError::HeadingSingular {
            cross_norm: y_norm / beta_norm,
        });
    }
    let (y_b, _) = vj_normalize(&y_raw);
    let (x_b, z_b) = if matches!(airframe.drag, DragModel::LinearRotorDrag { .. }) {
        // x_b = y_b × α / ‖·‖ (≡ y_b × z_b).
        let x_raw = vj_cross(&y_b, &alpha);
        let x_norm = v3::norm(x_raw.v);
        if x_norm < HEADING_SINGULARITY_TOL * alpha_norm {
            return Err(FlatnessError::HeadingSingular {
                cross_norm: x_norm / alpha_norm,
            });
        }
        let (x_b, _) = vj_normalize(&x_raw);
        (x_b, vj_cross(&x_b, &y_b))
    } else {
        // α = β: y_b ⊥ α, so y_b × α / ‖·‖ = y_b × z_b with z_b = α/‖α‖ (the same
        // frame, one cross product fewer; ‖y_b × α‖ = ‖α‖ is never singular).
        let (z_b, _) = vj_normalize(&alpha);
        (vj_cross(&y_b, &z_b), z_b)
    };
    let thrust = m * v3::dot(z_b.v, gamma.v);
    if thrust < m * FREE_FALL_SPECIFIC_FORCE_M_S2 {
        return Err(FlatnessError::FreeFall { thrust_n: thrust });
    }
    let thrust_rate = m * (v3::dot(z_b.d, gamma.v) + v3::dot(z_b.v, gamma.d));

    let (xb, yb, zb) = (x_b.v, y_b.v, z_b.v);
    let (xd, yd, zd) = (x_b.d, y_b.d, z_b.d);
    let (xdd, ydd, zdd) = (x_b.dd, y_b.dd, z_b.dd);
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
    Ok(FlatCore {
        thrust_n: thrust,
        thrust_rate_n_s: thrust_rate,
        rotation,
        body_rates_rad_s: rates,
        body_ang_acc_rad_s2: ang_acc,
        torque_nm: rigid_body_torque_nm(airframe.inertia_kg_m2, rates, ang_acc),
    })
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
