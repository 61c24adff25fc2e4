//! The reference flatness map on jets (value, first and second derivative carried through
//! every operation): slow and obviously right, what the tests compare the closed form
//! with.

use std::ops::{Add, Div, Mul, Sub};

use super::*;

/// (value, first, second time derivative).
#[derive(Debug, Clone, Copy)]
pub(super) struct Jet {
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

pub(super) type JVec = [Jet; 3];

#[inline(always)]
pub(super) fn jvec(v: Vec3, d: Vec3, dd: Vec3) -> JVec {
    [
        Jet::new(v[0], d[0], dd[0]),
        Jet::new(v[1], d[1], dd[1]),
        Jet::new(v[2], d[2], dd[2]),
    ]
}
#[inline(always)]
pub(super) fn jadd(a: JVec, b: JVec) -> JVec {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub(super) fn jscale(a: JVec, k: Jet) -> JVec {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline(always)]
pub(super) fn jscale_f(a: JVec, k: f64) -> JVec {
    [a[0] * k, a[1] * k, a[2] * k]
}
#[inline(always)]
pub(super) fn jdiv(a: JVec, k: Jet) -> JVec {
    // One division: a · (1/k), with 1/k = (q, −k̇q², 2k̇²q³ − k̈q²), q = 1/k.
    let q = 1.0 / k.v;
    let q2 = q * q;
    let r = Jet::new(q, -k.d * q2, (2.0 * k.d * k.d * q - k.dd) * q2);
    [a[0] * r, a[1] * r, a[2] * r]
}
#[inline(always)]
pub(super) fn jdot(a: JVec, b: JVec) -> Jet {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub(super) fn jcross(a: JVec, b: JVec) -> JVec {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline(always)]
pub(super) fn jnorm(a: JVec) -> Jet {
    jdot(a, a).sqrt()
}
#[inline(always)]
pub(super) fn val(a: JVec) -> Vec3 {
    [a[0].v, a[1].v, a[2].v]
}
#[inline(always)]
pub(super) fn der(a: JVec) -> Vec3 {
    [a[0].d, a[1].d, a[2].d]
}
#[inline(always)]
pub(super) fn der2(a: JVec) -> Vec3 {
    [a[0].dd, a[1].dd, a[2].dd]
}

// ---------------------------------------------------------------------------------------

/// Reference implementation of [`flat_to_state`] by second-order jets (forward-mode
/// differentiation of every scalar operation): the same construction, kept to test
/// the closed form against (they agree to round-off). Slower; same errors.
pub fn flat_to_state_jet(
    state: &FlatState,
    airframe: &Airframe,
    env: &Environment,
) -> Result<FlatOutput, FlatnessError> {
    super::check_inputs(state, airframe, env)?;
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
