//! The flatness map of [`crate::flatness`] on four samples at once, for the per-sample
//! chain of [`crate::check`]: `[f64; 4]` lanes that the compiler turns into packed SIMD
//! (two `f64` per SSE2 instruction, four per AVX instruction where
//! [`crate::check`] runs its chain under an AVX target feature). No FMA and no
//! reassociation: every lane performs exactly the operations of the scalar
//! [`flat_core`](crate::flatness) in the same order (IEEE addition and multiplication
//! are commutative, so only the grouping has to match), so each lane's result is
//! bit-for-bit the scalar one. A lane whose sample leaves the regular case (non-finite
//! inputs, free fall, singular heading) is reported as `None` and the caller evaluates
//! that sample with the scalar path, which produces its outcome or error.
//!
//! The rotor side of the chain is vectorised over the four rotors of one sample instead
//! ([`crate::rotor::RotorKernel::omega_torque_induced_x4`]): each rotor's induced-velocity
//! solve starts from that rotor's previous samples, a dependency along the samples.

use crate::flatness::{
    Airframe, DragModel, Environment, FlatCore, FlatState, FREE_FALL_SPECIFIC_FORCE_M_S2,
    GRAVITY_M_S2, HEADING_SINGULARITY_TOL,
};

/// Lanes.
pub(crate) const L: usize = 4;

/// One `f64` per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct F4(pub [f64; L]);

impl F4 {
    #[inline(always)]
    pub(crate) fn splat(x: f64) -> F4 {
        F4([x; L])
    }
    #[inline(always)]
    fn sqrt(self) -> F4 {
        let a = self.0;
        F4([a[0].sqrt(), a[1].sqrt(), a[2].sqrt(), a[3].sqrt()])
    }
    /// Per lane: `self < o`.
    #[inline(always)]
    fn lt(self, o: F4) -> [bool; L] {
        let (a, b) = (self.0, o.0);
        [a[0] < b[0], a[1] < b[1], a[2] < b[2], a[3] < b[3]]
    }
    /// Per lane: `if m { a } else { b }`.
    #[inline(always)]
    fn select(m: [bool; L], a: F4, b: F4) -> F4 {
        let (a, b) = (a.0, b.0);
        F4([
            if m[0] { a[0] } else { b[0] },
            if m[1] { a[1] } else { b[1] },
            if m[2] { a[2] } else { b[2] },
            if m[3] { a[3] } else { b[3] },
        ])
    }
}

// Written out lane by lane (an `array::from_fn` is not always inlined in a large
// caller, and then every operation is a call).
macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl std::ops::$tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, o: F4) -> F4 {
                let (a, b) = (self.0, o.0);
                F4([a[0] $op b[0], a[1] $op b[1], a[2] $op b[2], a[3] $op b[3]])
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl std::ops::Neg for F4 {
    type Output = F4;
    #[inline(always)]
    fn neg(self) -> F4 {
        let a = self.0;
        F4([-a[0], -a[1], -a[2], -a[3]])
    }
}

/// A vector on lanes.
type V = [F4; 3];

// The `v3` operations of `flatness`, grouped the same way.
#[inline(always)]
fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
fn scale(a: V, k: F4) -> V {
    [k * a[0], k * a[1], k * a[2]]
}
#[inline(always)]
fn dot(a: V, b: V) -> F4 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline(always)]
fn norm(a: V) -> F4 {
    dot(a, a).sqrt()
}
#[inline(always)]
fn mul_elem(a: V, b: V) -> V {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}
#[inline(always)]
fn splat3(v: [f64; 3]) -> V {
    v.map(F4::splat)
}

/// A world vector and its first two time derivatives, on lanes.
#[derive(Clone, Copy)]
struct VJet {
    v: V,
    d: V,
    dd: V,
}

impl VJet {
    #[inline(always)]
    fn add_scaled(self, o: VJet, k: F4) -> VJet {
        VJet {
            v: add(self.v, scale(o.v, k)),
            d: add(self.d, scale(o.d, k)),
            dd: add(self.dd, scale(o.dd, k)),
        }
    }
    #[inline(always)]
    fn select(m: [bool; L], a: VJet, b: VJet) -> VJet {
        let s = |x: V, y: V| -> V {
            [
                F4::select(m, x[0], y[0]),
                F4::select(m, x[1], y[1]),
                F4::select(m, x[2], y[2]),
            ]
        };
        VJet {
            v: s(a.v, b.v),
            d: s(a.d, b.d),
            dd: s(a.dd, b.dd),
        }
    }
}

#[inline(always)]
fn vj_cross(a: &VJet, b: &VJet) -> VJet {
    VJet {
        v: cross(a.v, b.v),
        d: add(cross(a.d, b.v), cross(a.v, b.d)),
        dd: add(
            add(cross(a.dd, b.v), cross(a.v, b.dd)),
            scale(cross(a.d, b.d), F4::splat(2.0)),
        ),
    }
}

#[inline(always)]
fn vj_normalize(u: &VJet) -> VJet {
    let s = norm(u.v);
    let inv = F4::splat(1.0) / s;
    let n = scale(u.v, inv);
    let sd = dot(n, u.d);
    let nd = scale(sub(u.d, scale(n, sd)), inv);
    let sdd = dot(n, u.dd) + s * dot(nd, nd);
    let ndd = scale(
        sub(sub(u.dd, scale(n, sdd)), scale(nd, F4::splat(2.0) * sd)),
        inv,
    );
    VJet {
        v: n,
        d: nd,
        dd: ndd,
    }
}

/// The scalar `flat_core` on four flat states at once (airframe and density validated
/// by the caller): lane `l` is bit-for-bit `flat_core(&states[l], ..)` when that
/// returns `Ok`; `None` where a lane's inputs are not finite or the scalar map would
/// return an error (free fall, singular heading), to be evaluated by the scalar path.
#[inline(always)]
pub(crate) fn flat_core_x4(
    states: &[FlatState; L],
    airframe: &Airframe,
    env: &Environment,
) -> [Option<FlatCore>; L] {
    let mut bad: [bool; L] = std::array::from_fn(|l| {
        let s = &states[l];
        !(s.vel_m_s
            .iter()
            .chain(&s.acc_m_s2)
            .chain(&s.jerk_m_s3)
            .chain(&s.snap_m_s4)
            .chain(&[s.yaw_rad, s.yaw_rate_rad_s, s.yaw_acc_rad_s2])
            .all(|x| x.is_finite()))
    });
    let mut vel = [F4::splat(0.0); 3];
    let mut acc = vel;
    let mut jerk = vel;
    let mut snap = vel;
    for (l, s) in states.iter().enumerate() {
        for c in 0..3 {
            vel[c].0[l] = s.vel_m_s[c];
            acc[c].0[l] = s.acc_m_s2[c];
            jerk[c].0[l] = s.jerk_m_s3[c];
            snap[c].0[l] = s.snap_m_s4[c];
        }
    }
    let m = F4::splat(airframe.mass_kg);
    let u = VJet {
        v: sub(vel, splat3(env.wind_m_s)),
        d: acc,
        dd: jerk,
    };
    let mut base = VJet {
        v: acc,
        d: jerk,
        dd: snap,
    };
    base.v[2] = base.v[2] + F4::splat(GRAVITY_M_S2);

    let (alpha, beta, gamma) = match airframe.drag {
        DragModel::None => (base, base, base),
        DragModel::Quadratic { cd_area_m2 } => {
            let k = 0.5 * env.rho_kg_m3 * cd_area_m2 / airframe.mass_kg;
            let t = if k > 0.0 {
                let speed = norm(u.v);
                let sd = dot(u.v, u.d) / speed;
                let sdd = (dot(u.d, u.d) + dot(u.v, u.dd) - sd * sd) / speed;
                let f = VJet {
                    v: scale(u.v, speed),
                    d: add(scale(u.v, sd), scale(u.d, speed)),
                    dd: add(
                        add(scale(u.v, sdd), scale(u.d, F4::splat(2.0) * sd)),
                        scale(u.dd, speed),
                    ),
                };
                let moving = F4::splat(1e-9).lt(speed);
                VJet::select(moving, base.add_scaled(f, F4::splat(k)), base)
            } else {
                base
            };
            (t, t, t)
        }
        DragModel::LinearRotorDrag { dx, dy, dz } => (
            base.add_scaled(u, F4::splat(dx)),
            base.add_scaled(u, F4::splat(dy)),
            base.add_scaled(u, F4::splat(dz)),
        ),
    };

    let ff = F4::splat(FREE_FALL_SPECIFIC_FORCE_M_S2);
    let beta_norm = norm(beta.v);
    let alpha_norm = norm(alpha.v);
    let (b_ff, a_ff) = (beta_norm.lt(ff), alpha_norm.lt(ff));

    let mut sn = F4::splat(0.0);
    let mut cs = F4::splat(0.0);
    for l in 0..L {
        (sn.0[l], cs.0[l]) = states[l].yaw_rad.sin_cos();
    }
    let mut w = F4::splat(0.0);
    let mut wd = F4::splat(0.0);
    for (l, s) in states.iter().enumerate() {
        w.0[l] = s.yaw_rate_rad_s;
        wd.0[l] = s.yaw_acc_rad_s2;
    }
    let zero = F4::splat(0.0);
    let x_c = VJet {
        v: [cs, sn, zero],
        d: [-sn * w, cs * w, zero],
        dd: [-cs * w * w - sn * wd, -sn * w * w + cs * wd, zero],
    };

    let y_raw = vj_cross(&beta, &x_c);
    let y_norm = norm(y_raw.v);
    let tol = F4::splat(HEADING_SINGULARITY_TOL);
    let y_sing = y_norm.lt(tol * beta_norm);
    let y_b = vj_normalize(&y_raw);
    let mut x_sing = [false; L];
    let (x_b, z_b) = if matches!(airframe.drag, DragModel::LinearRotorDrag { .. }) {
        let x_raw = vj_cross(&y_b, &alpha);
        let x_norm = norm(x_raw.v);
        x_sing = x_norm.lt(tol * alpha_norm);
        let x_b = vj_normalize(&x_raw);
        (x_b, vj_cross(&x_b, &y_b))
    } else {
        let z_b = vj_normalize(&alpha);
        (vj_cross(&y_b, &z_b), z_b)
    };
    let thrust = m * dot(z_b.v, gamma.v);
    let t_ff = thrust.lt(m * ff);
    let thrust_rate = m * (dot(z_b.d, gamma.v) + dot(z_b.v, gamma.d));

    let (xb, yb, zb) = (x_b.v, y_b.v, z_b.v);
    let (xd, yd, zd) = (x_b.d, y_b.d, z_b.d);
    let (xdd, ydd, zdd) = (x_b.dd, y_b.dd, z_b.dd);
    let half = F4::splat(0.5);
    let rates = [
        half * (dot(zb, yd) - dot(yb, zd)),
        half * (dot(xb, zd) - dot(zb, xd)),
        half * (dot(yb, xd) - dot(xb, yd)),
    ];
    let ang_acc = [
        half * (dot(zb, ydd) - dot(yb, zdd)),
        half * (dot(xb, zdd) - dot(zb, xdd)),
        half * (dot(yb, xdd) - dot(xb, ydd)),
    ];
    // Euler's equation, as `rigid_body_torque_nm`.
    let j = splat3(airframe.inertia_kg_m2);
    let jw = mul_elem(j, rates);
    let torque = add(mul_elem(j, ang_acc), cross(rates, jw));
    for l in 0..L {
        bad[l] |= b_ff[l] || a_ff[l] || y_sing[l] || x_sing[l] || t_ff[l];
    }
    let lane = |v: V, l: usize| -> [f64; 3] { [v[0].0[l], v[1].0[l], v[2].0[l]] };
    std::array::from_fn(|l| {
        if bad[l] {
            return None;
        }
        let (xb, yb, zb) = (lane(xb, l), lane(yb, l), lane(zb, l));
        Some(FlatCore {
            thrust_n: thrust.0[l],
            thrust_rate_n_s: thrust_rate.0[l],
            rotation: [
                [xb[0], yb[0], zb[0]],
                [xb[1], yb[1], zb[1]],
                [xb[2], yb[2], zb[2]],
            ],
            body_rates_rad_s: lane(rates, l),
            body_ang_acc_rad_s2: lane(ang_acc, l),
            torque_nm: lane(torque, l),
        })
    })
}
