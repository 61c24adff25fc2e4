//! Control allocation ("mixer") of a quadrotor: collective thrust and body torques ↔
//! per-rotor thrusts.
//!
//! With rotor i at body position (x_i, y_i) (FLU, metres, in the rotor plane) producing
//! thrust T_i along +z_b and a yaw reaction torque s_i·c·T_i (c = Q/T, the rotor's
//! torque-to-thrust ratio in metres, from [`crate::rotor::RotorModel`]):
//!
//! ```text
//! T  = Σ T_i
//! τx = Σ  y_i T_i
//! τy = Σ −x_i T_i
//! τz = Σ  s_i c T_i,   s_i = −1 for a rotor spinning counter-clockwise seen from above
//!                      (+z_b), +1 for clockwise (the body feels the reaction torque).
//! ```
//!
//! i.e. `[T, τx, τy, τz]ᵀ = M [T_1 … T_4]ᵀ`. M is inverted once at construction
//! (nalgebra LU with partial pivoting, refused when σ_min/σ_max ≤ 1e-12); [`Mixer::allocate`] and [`Mixer::wrench`] are
//! then 4×4 matrix–vector products.
//!
//! # Default: NeuroBEM
//! Rotor order 1 back-right, 2 front-right, 3 back-left, 4 front-left (NeuroBEM's motor
//! columns, which is also Betaflight's quad-X numbering). Spin directions default to
//! Betaflight's "props in" quad-X: rotors 1 and 4 clockwise, 2 and 3 counter-clockwise,
//! seen from above. NeuroBEM's paper does not state the directions in the data we hold;
//! pass other [`SpinDirection`]s to [`Mixer::quad_x`] if your vehicle differs.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Propeller spin direction, seen from above (looking down −z_b onto the rotor).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpinDirection {
    /// Clockwise seen from above: reaction torque on the body is +Q about z_b.
    Cw,
    /// Counter-clockwise seen from above: reaction torque on the body is −Q about z_b.
    Ccw,
}

impl SpinDirection {
    /// Sign s_i of the yaw reaction torque on the body (τz_i = s_i c T_i).
    pub fn yaw_sign(self) -> f64 {
        match self {
            SpinDirection::Cw => 1.0,
            SpinDirection::Ccw => -1.0,
        }
    }
}

/// Corner of a quad-X frame (rotor on the 45° diagonals).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QuadXCorner {
    /// x > 0, y > 0.
    FrontLeft,
    /// x > 0, y < 0.
    FrontRight,
    /// x < 0, y > 0.
    BackLeft,
    /// x < 0, y < 0.
    BackRight,
}

impl QuadXCorner {
    /// Body position (x, y) (m) of a rotor at arm length `arm_length_m` from the centre.
    pub fn position_m(self, arm_length_m: f64) -> [f64; 2] {
        let d = arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
        match self {
            QuadXCorner::FrontLeft => [d, d],
            QuadXCorner::FrontRight => [d, -d],
            QuadXCorner::BackLeft => [-d, d],
            QuadXCorner::BackRight => [-d, -d],
        }
    }
}

/// NeuroBEM rotor order: 1 back-right, 2 front-right, 3 back-left, 4 front-left.
pub const NEUROBEM_ORDER: [QuadXCorner; 4] = [
    QuadXCorner::BackRight,
    QuadXCorner::FrontRight,
    QuadXCorner::BackLeft,
    QuadXCorner::FrontLeft,
];

/// Default spin directions for [`NEUROBEM_ORDER`]: 1 and 4 clockwise, 2 and 3
/// counter-clockwise (seen from above).
pub const NEUROBEM_SPIN: [SpinDirection; 4] = [
    SpinDirection::Cw,
    SpinDirection::Ccw,
    SpinDirection::Ccw,
    SpinDirection::Cw,
];

/// Aerodynamic moment on the vehicle in translational flight (N·m, body frame), at
/// body-frame air velocity v and collective rotor thrust T:
///
/// ```text
/// τ_aero = K v + τ_0                      (linear: rotor flapping, wake interaction)
///        + T (K_T v)                      (thrust × velocity: blade flapping / rotor-drag moment)
///        + T r_T                          (thrust-proportional: CG offset from the rotors'
///                                          thrust centre, rotor-to-rotor C_T spread)
///        + K_Q (|v| v)                    (quadratic: front rotors' wake on the rear ones,
///                                          body moments at speed)
/// ```
///
/// None of these is in the rigid-body torque J ω̇ + ω × Jω; the rotors must produce
/// `τ_rigid − τ_aero` ([`Mixer::allocate_in_air`]). Rotor flapping tilts each disk away
/// from the in-plane airflow by an angle ∝ μ, so its moment about the centre of gravity
/// scales with thrust × velocity (Bangura & Mahony; NeuroBEM's blade-element model has the
/// same structure); a thrust-proportional moment is what a centre of gravity off the
/// rotors' thrust centre, or rotors whose C_T differ by a constant factor, produce.
/// Vehicle files: `[airframe.aero_moment]` (`nm_per_m_s`, `offset_nm`,
/// `nm_per_n_m_s`, `nm_per_n`, `nm_per_m2_s2`); missing terms are zero.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroMoment {
    /// K (N·m per m/s), row-major: row = moment axis, column = velocity axis.
    pub nm_per_m_s: [[f64; 3]; 3],
    /// τ_0 (N·m): constant part (CG offset, rotor misalignment).
    pub offset_nm: [f64; 3],
    /// K_T (N·m per N·m/s = s): moment per unit of collective thrust × air velocity,
    /// row = moment axis, column = velocity axis.
    #[serde(default)]
    pub nm_per_n_m_s: [[f64; 3]; 3],
    /// r_T (N·m per N = m): moment per unit of collective thrust.
    #[serde(default)]
    pub nm_per_n: [f64; 3],
    /// K_Q (N·m per m²/s²): moment per component of |v|·v, row = moment axis, column =
    /// velocity axis.
    #[serde(default)]
    pub nm_per_m2_s2: [[f64; 3]; 3],
}

impl AeroMoment {
    /// No aerodynamic moment.
    pub const NONE: AeroMoment = AeroMoment {
        nm_per_m_s: [[0.0; 3]; 3],
        offset_nm: [0.0; 3],
        nm_per_n_m_s: [[0.0; 3]; 3],
        nm_per_n: [0.0; 3],
        nm_per_m2_s2: [[0.0; 3]; 3],
    };

    /// The thrust-independent part `K v + τ_0 + K_Q (|v| v)` (N·m) at body-frame air
    /// velocity `v_body_m_s`; equal to [`Self::moment_at_nm`] when K_T and r_T are zero.
    #[inline]
    pub fn moment_nm(&self, v_body_m_s: [f64; 3]) -> [f64; 3] {
        let k = &self.nm_per_m_s;
        let q = &self.nm_per_m2_s2;
        let s = (v_body_m_s[0] * v_body_m_s[0]
            + v_body_m_s[1] * v_body_m_s[1]
            + v_body_m_s[2] * v_body_m_s[2])
            .sqrt();
        std::array::from_fn(|i| {
            k[i][0] * v_body_m_s[0]
                + k[i][1] * v_body_m_s[1]
                + k[i][2] * v_body_m_s[2]
                + self.offset_nm[i]
                + s * (q[i][0] * v_body_m_s[0] + q[i][1] * v_body_m_s[1] + q[i][2] * v_body_m_s[2])
        })
    }

    /// The whole moment τ_aero (N·m) at collective rotor thrust `thrust_n` (N) and
    /// body-frame air velocity `v_body_m_s` (m/s) (the formula of the type's docs).
    #[inline]
    pub fn moment_at_nm(&self, thrust_n: f64, v_body_m_s: [f64; 3]) -> [f64; 3] {
        let base = self.moment_nm(v_body_m_s);
        let kt = &self.nm_per_n_m_s;
        std::array::from_fn(|i| {
            base[i]
                + thrust_n
                    * (kt[i][0] * v_body_m_s[0]
                        + kt[i][1] * v_body_m_s[1]
                        + kt[i][2] * v_body_m_s[2]
                        + self.nm_per_n[i])
        })
    }

    /// Whether every coefficient is zero.
    pub fn is_none(&self) -> bool {
        *self == AeroMoment::NONE
    }

    /// Whether every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.nm_per_m_s
            .iter()
            .chain(&self.nm_per_n_m_s)
            .chain(&self.nm_per_m2_s2)
            .flatten()
            .chain(&self.offset_nm)
            .chain(&self.nm_per_n)
            .all(|v| v.is_finite())
    }
}

/// One rotor of the mixer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotorPlacement {
    /// Body position (x, y) of the rotor hub (m), FLU.
    pub position_m: [f64; 2],
    /// Spin direction seen from above.
    pub spin: SpinDirection,
}

/// Errors building a mixer.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum MixerError {
    /// Geometry or torque ratio non-finite or non-positive.
    #[error("arm length / rotor positions and torque-to-thrust ratio must be finite, ratio > 0")]
    InvalidParameter,
    /// The allocation matrix is singular (e.g. all rotors spin the same way).
    #[error("the allocation matrix is singular: rotors cannot produce independent thrust and torques (check positions and spin directions)")]
    Singular,
}

/// Quadrotor allocation matrix M and its inverse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mixer {
    rotors: [RotorPlacement; 4],
    torque_to_thrust_m: f64,
    allocation: [[f64; 4]; 4],
    inverse: [[f64; 4]; 4],
    #[serde(default)]
    aero_moment: AeroMoment,
}

impl Mixer {
    /// General mixer from four rotor placements and the torque-to-thrust ratio
    /// c = Q/T (m).
    pub fn new(rotors: [RotorPlacement; 4], torque_to_thrust_m: f64) -> Result<Self, MixerError> {
        let finite = rotors
            .iter()
            .all(|r| r.position_m.iter().all(|x| x.is_finite()));
        if !(finite && torque_to_thrust_m.is_finite() && torque_to_thrust_m > 0.0) {
            return Err(MixerError::InvalidParameter);
        }
        let mut m = [[0.0; 4]; 4];
        for (i, r) in rotors.iter().enumerate() {
            m[0][i] = 1.0;
            m[1][i] = r.position_m[1];
            m[2][i] = -r.position_m[0];
            m[3][i] = r.spin.yaw_sign() * torque_to_thrust_m;
        }
        let inverse = crate::linalg::inverse(&m).ok_or(MixerError::Singular)?;
        Ok(Self {
            rotors,
            torque_to_thrust_m,
            allocation: m,
            inverse,
            aero_moment: AeroMoment::NONE,
        })
    }

    /// Quad-X mixer: rotors on the 45° diagonals at `arm_length_m` (m) from the centre,
    /// in the given order with the given spin directions.
    pub fn quad_x(
        arm_length_m: f64,
        order: [QuadXCorner; 4],
        spins: [SpinDirection; 4],
        torque_to_thrust_m: f64,
    ) -> Result<Self, MixerError> {
        if !(arm_length_m.is_finite() && arm_length_m > 0.0) {
            return Err(MixerError::InvalidParameter);
        }
        let rotors = std::array::from_fn(|i| RotorPlacement {
            position_m: order[i].position_m(arm_length_m),
            spin: spins[i],
        });
        Self::new(rotors, torque_to_thrust_m)
    }

    /// Rectangular quad mixer: rotor i at (±x, ±y) = `rotor_xy_m` (m) in the quadrant of
    /// its corner `order[i]` (a quad-X of arm l is x = y = l/√2), spins `spins`, torque
    /// ratio c = Q/T (m).
    pub fn rectangular(
        rotor_xy_m: [f64; 2],
        order: [QuadXCorner; 4],
        spins: [SpinDirection; 4],
        torque_to_thrust_m: f64,
    ) -> Result<Self, MixerError> {
        if !rotor_xy_m.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(MixerError::InvalidParameter);
        }
        let rotors = std::array::from_fn(|i| {
            let c = order[i].position_m(1.0);
            RotorPlacement {
                position_m: [c[0].signum() * rotor_xy_m[0], c[1].signum() * rotor_xy_m[1]],
                spin: spins[i],
            }
        });
        Self::new(rotors, torque_to_thrust_m)
    }

    /// This mixer with the aerodynamic moment `aero_moment` subtracted by
    /// [`Self::allocate_in_air`].
    pub fn with_aero_moment(self, aero_moment: AeroMoment) -> Self {
        Self {
            aero_moment,
            ..self
        }
    }

    /// The aerodynamic moment ([`AeroMoment::NONE`] unless set).
    pub fn aero_moment(&self) -> &AeroMoment {
        &self.aero_moment
    }

    /// Per-rotor thrusts (N) for collective thrust `thrust_n` and rigid-body torque
    /// `torque_nm` in flight at body-frame air velocity `v_air_body_m_s` (m/s): the rotors
    /// produce the torque minus the aerodynamic moment, `M⁻¹ [T, τ − τ_aero(T, v)]`
    /// ([`AeroMoment::moment_at_nm`]). Equal to [`Self::allocate`] without an
    /// aerodynamic moment.
    #[inline]
    pub fn allocate_in_air(
        &self,
        thrust_n: f64,
        torque_nm: [f64; 3],
        v_air_body_m_s: [f64; 3],
    ) -> [f64; 4] {
        let a = self.aero_moment.moment_at_nm(thrust_n, v_air_body_m_s);
        self.allocate(
            thrust_n,
            [
                torque_nm[0] - a[0],
                torque_nm[1] - a[1],
                torque_nm[2] - a[2],
            ],
        )
    }

    /// Quad-X mixer with NeuroBEM's rotor order and the default spin directions
    /// ([`NEUROBEM_ORDER`], [`NEUROBEM_SPIN`]).
    pub fn neurobem(arm_length_m: f64, torque_to_thrust_m: f64) -> Result<Self, MixerError> {
        Self::quad_x(
            arm_length_m,
            NEUROBEM_ORDER,
            NEUROBEM_SPIN,
            torque_to_thrust_m,
        )
    }

    /// The rotor placements.
    pub fn rotors(&self) -> &[RotorPlacement; 4] {
        &self.rotors
    }

    /// Torque-to-thrust ratio c = Q/T (m).
    pub fn torque_to_thrust_m(&self) -> f64 {
        self.torque_to_thrust_m
    }

    /// The allocation matrix M (rows T, τx, τy, τz; columns rotors 1..4).
    pub fn allocation_matrix(&self) -> &[[f64; 4]; 4] {
        &self.allocation
    }

    /// M⁻¹.
    pub fn inverse_matrix(&self) -> &[[f64; 4]; 4] {
        &self.inverse
    }

    /// Per-rotor thrusts (N) `[T_1..T_4] = M⁻¹ [T, τx, τy, τz]` for collective thrust
    /// `thrust_n` (N) and body torque `torque_nm` (N·m). Not clamped: a negative entry
    /// means the wrench is not achievable with non-negative rotor thrusts.
    pub fn allocate(&self, thrust_n: f64, torque_nm: [f64; 3]) -> [f64; 4] {
        let w = [thrust_n, torque_nm[0], torque_nm[1], torque_nm[2]];
        mat4_vec(&self.inverse, &w)
    }

    /// Collective thrust (N) and body torque (N·m) produced by rotor thrusts
    /// `thrusts_n` (N): `[T, τ] = M [T_1..T_4]`.
    pub fn wrench(&self, thrusts_n: &[f64; 4]) -> (f64, [f64; 3]) {
        let w = mat4_vec(&self.allocation, thrusts_n);
        (w[0], [w[1], w[2], w[3]])
    }
}

fn mat4_vec(m: &[[f64; 4]; 4], x: &[f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| m[i].iter().zip(x).map(|(a, b)| a * b).sum())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_spin_is_singular() {
        let r = Mixer::quad_x(0.1, NEUROBEM_ORDER, [SpinDirection::Cw; 4], 0.01);
        assert_eq!(r, Err(MixerError::Singular));
    }

    #[test]
    fn aero_moment_terms_add_up() {
        let am = AeroMoment {
            nm_per_m_s: [[0.0, 0.01, 0.0], [-0.02, 0.0, 0.0], [0.0, 0.0, 0.0]],
            offset_nm: [0.001, 0.0, -0.002],
            nm_per_n_m_s: [[0.0, 0.003, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.004]],
            nm_per_n: [0.0, 0.005, 0.0],
            nm_per_m2_s2: [[0.0, 0.0, 0.0], [0.0006, 0.0, 0.0], [0.0, 0.0, 0.0]],
        };
        // v = (3, 4, 0): |v| = 5; T = 8 N.
        let m = am.moment_at_nm(8.0, [3.0, 4.0, 0.0]);
        let want = [
            0.01 * 4.0 + 0.001 + 8.0 * 0.003 * 4.0,
            -0.02 * 3.0 + 0.0006 * 5.0 * 3.0 + 8.0 * 0.005,
            -0.002,
        ];
        for k in 0..3 {
            assert!((m[k] - want[k]).abs() < 1e-15, "{m:?} {want:?}");
        }
        assert!(am.is_finite() && !am.is_none());
        assert!(AeroMoment::NONE.is_none());
    }

    #[test]
    fn hover_is_equal_split() {
        let m = Mixer::neurobem(0.125, 0.012).expect("valid");
        let t = m.allocate(4.0 * 1.84, [0.0; 3]);
        for ti in t {
            assert!((ti - 1.84).abs() < 1e-12);
        }
    }
}
