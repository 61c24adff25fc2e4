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

/// sin ψ and cos ψ of the last yaw seen: consecutive samples mostly share their yaw
/// (a constant heading, or along a straight leg), and `sin_cos` is a library call. A
/// yaw with the same bits as the previous one gets the same values back, so the result
/// is that of `sin_cos` whatever the sequence.
#[derive(Clone, Copy, Debug)]
pub(crate) struct YawTrig {
    yaw_bits: u64,
    sin: f64,
    cos: f64,
}

impl Default for YawTrig {
    fn default() -> Self {
        // sin 0 = 0, cos 0 = 1 exactly.
        YawTrig {
            yaw_bits: 0.0_f64.to_bits(),
            sin: 0.0,
            cos: 1.0,
        }
    }
}

impl YawTrig {
    /// `yaw_rad.sin_cos()`, from the cache when `yaw_rad` is the previous yaw.
    #[inline(always)]
    pub(crate) fn sin_cos(&mut self, yaw_rad: f64) -> (f64, f64) {
        if yaw_rad.to_bits() != self.yaw_bits {
            (self.sin, self.cos) = yaw_rad.sin_cos();
            self.yaw_bits = yaw_rad.to_bits();
        }
        (self.sin, self.cos)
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
    trig: &mut YawTrig,
) -> [Option<FlatCore>; L] {
    let mut bad = [false; L];
    for (b, s) in bad.iter_mut().zip(states) {
        let mut finite =
            s.yaw_rad.is_finite() && s.yaw_rate_rad_s.is_finite() && s.yaw_acc_rad_s2.is_finite();
        for c in 0..3 {
            finite &= s.vel_m_s[c].is_finite()
                && s.acc_m_s2[c].is_finite()
                && s.jerk_m_s3[c].is_finite()
                && s.snap_m_s4[c].is_finite();
        }
        *b = !finite;
    }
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
    for (l, s) in states.iter().enumerate() {
        (sn.0[l], cs.0[l]) = trig.sin_cos(s.yaw_rad);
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
    let out = |l: usize| {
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
    };
    [out(0), out(1), out(2), out(3)]
}

#[cfg(test)]
mod tests {
    //! The lanes against the scalar `flat_core` on thousands of random flat states,
    //! for every drag model, plus the exceptional lanes.
    use super::*;
    use crate::flatness::flat_core;

    /// xorshift64*: reproducible uniforms in [lo, hi).
    struct Rng(u64);
    impl Rng {
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let u = (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64;
            lo + (hi - lo) * u
        }
        fn v3(&mut self, a: f64) -> [f64; 3] {
            [self.range(-a, a), self.range(-a, a), self.range(-a, a)]
        }
    }

    fn random_state(r: &mut Rng) -> FlatState {
        FlatState {
            pos_m: r.v3(100.0),
            vel_m_s: r.v3(15.0),
            acc_m_s2: r.v3(6.0),
            jerk_m_s3: r.v3(20.0),
            snap_m_s4: r.v3(80.0),
            yaw_rad: r.range(-4.0, 4.0),
            yaw_rate_rad_s: r.range(-2.0, 2.0),
            yaw_acc_rad_s2: r.range(-5.0, 5.0),
        }
    }

    fn rel_close(a: f64, b: f64) -> bool {
        a == b || (a - b).abs() <= 1e-12 * b.abs().max(1e-12)
    }

    fn assert_same(lane: &FlatCore, scalar: &FlatCore) {
        let mut a = vec![lane.thrust_n, lane.thrust_rate_n_s];
        let mut b = vec![scalar.thrust_n, scalar.thrust_rate_n_s];
        for (x, y) in [
            (lane.body_rates_rad_s, scalar.body_rates_rad_s),
            (lane.body_ang_acc_rad_s2, scalar.body_ang_acc_rad_s2),
            (lane.torque_nm, scalar.torque_nm),
        ]
        .into_iter()
        .chain(lane.rotation.into_iter().zip(scalar.rotation))
        {
            a.extend(x);
            b.extend(y);
        }
        for (x, y) in a.iter().zip(&b) {
            assert!(rel_close(*x, *y), "lane {lane:?}\nscalar {scalar:?}");
        }
    }

    #[test]
    fn lanes_equal_scalar_flatness_for_every_drag_model() {
        let drags = [
            DragModel::None,
            DragModel::Quadratic { cd_area_m2: 0.04 },
            DragModel::Quadratic { cd_area_m2: 0.0 },
            DragModel::LinearRotorDrag {
                dx: 0.3,
                dy: 0.25,
                dz: 0.05,
            },
        ];
        let env = Environment {
            wind_m_s: [3.0, -1.5, 0.2],
            rho_kg_m3: 1.15,
        };
        let mut r = Rng(0x2545_f491_4f6c_dd1d);
        for drag in drags {
            let airframe = Airframe {
                mass_kg: 1.4,
                inertia_kg_m2: [0.012, 0.013, 0.022],
                drag,
            };
            let mut regular = 0;
            for i in 0..3000 {
                let mut st: [FlatState; L] = std::array::from_fn(|_| random_state(&mut r));
                // Hover-like and still-air lanes (‖u‖ = 0 for the quadratic drag).
                if i % 7 == 0 {
                    st[1].vel_m_s = env.wind_m_s;
                    st[2] = FlatState {
                        pos_m: st[2].pos_m,
                        ..FlatState::default()
                    };
                }
                let lanes = flat_core_x4(&st, &airframe, &env, &mut YawTrig::default());
                for l in 0..L {
                    match (lanes[l], flat_core(&st[l], &airframe, &env)) {
                        (Some(a), Ok(b)) => {
                            assert_same(&a, &b);
                            regular += 1;
                        }
                        (None, Err(_)) => {}
                        (a, b) => panic!("lane {a:?} vs scalar {b:?} for {:?}", st[l]),
                    }
                }
            }
            assert!(regular > 11_000, "{drag:?}: {regular}");
        }
    }

    #[test]
    fn exceptional_lanes_are_left_to_the_scalar_path() {
        let airframe = Airframe::neurobem(DragModel::None);
        let env = Environment::default();
        let hover = FlatState::default();
        // Free fall (a = −g e_z), a non-finite input, a thrust axis along the heading.
        let mut fall = hover;
        fall.acc_m_s2 = [0.0, 0.0, -GRAVITY_M_S2];
        let mut nan = hover;
        nan.jerk_m_s3[1] = f64::NAN;
        let mut sideways = hover;
        sideways.acc_m_s2 = [GRAVITY_M_S2 * 1e3, 0.0, -GRAVITY_M_S2];
        let out = flat_core_x4(
            &[hover, fall, nan, sideways],
            &airframe,
            &env,
            &mut YawTrig::default(),
        );
        assert!(out[0].is_some());
        assert!(out[1].is_none() && out[2].is_none() && out[3].is_none());
        assert!(flat_core(&fall, &airframe, &env).is_err());
        assert!(flat_core(&sideways, &airframe, &env).is_err());
        let h = out[0].expect("hover");
        assert!((h.thrust_n - airframe.mass_kg * GRAVITY_M_S2).abs() < 1e-12);
    }
}
