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
use sortie_simd::{vec3, Lanes};
use thiserror::Error;

mod closed_form;
mod jet;

pub use closed_form::*;
pub use jet::*;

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

/// Small allocation-free 3-vector helpers: the scalar case of [`sortie_simd`]'s lane
/// vectors.
pub mod v3 {
    use super::Vec3;
    use sortie_simd::vec3;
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
