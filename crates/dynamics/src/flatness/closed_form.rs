//! The closed-form flatness map that the check runs on every sample, written once over
//! lanes (one sample, or four at once) and compiled for AVX at run time.

use super::*;

/// [`flat_to_state`] without the quaternion (for the per-sample chain of
/// `sortie_planner::check`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatCore {
    /// Collective thrust T, N (docs/planner.md §2).
    pub thrust_n: f64,
    /// Its time derivative Ṫ, N/s.
    pub thrust_rate_n_s: f64,
    /// Body-to-world rotation R (columns x_b, y_b, z_b).
    pub rotation: Mat3,
    /// Body rates ω, rad/s (from the jerk).
    pub body_rates_rad_s: Vec3,
    /// Body angular acceleration ω̇, rad/s² (from the snap).
    pub body_ang_acc_rad_s2: Vec3,
    /// Rigid-body torque τ = Jω̇ + ω × Jω, N·m.
    pub torque_nm: Vec3,
}

/// A world vector and its first two time derivatives, on lanes.
#[derive(Debug, Clone, Copy)]
pub(super) struct VJet<F> {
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
pub(super) fn vj_cross<F: Lanes>(a: &VJet<F>, b: &VJet<F>) -> VJet<F> {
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
pub(super) fn vj_normalize<F: Lanes>(u: &VJet<F>) -> VJet<F> {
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
pub struct FlatLanes<F> {
    /// Velocity, m/s (world ENU).
    pub vel_m_s: [F; 3],
    /// Acceleration, m/s².
    pub acc_m_s2: [F; 3],
    /// Jerk, m/s³.
    pub jerk_m_s3: [F; 3],
    /// Snap, m/s⁴.
    pub snap_m_s4: [F; 3],
    /// sin ψ of the yaw ψ.
    pub sin_yaw: F,
    /// cos ψ.
    pub cos_yaw: F,
    /// Yaw rate ψ̇, rad/s.
    pub yaw_rate_rad_s: F,
    /// Yaw acceleration ψ̈, rad/s².
    pub yaw_acc_rad_s2: F,
}

/// The outputs of [`flat_core_lanes`] and the quantities of its regularity tests.
#[derive(Debug, Clone, Copy)]
pub struct CoreLanes<F: Lanes> {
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
    /// x_b undefined (the heading along the thrust axis, x-first construction).
    pub x_singular: F::Mask,
    /// Thrust below m·[`FREE_FALL_SPECIFIC_FORCE_M_S2`].
    pub low_thrust: F::Mask,
}

impl<F: Lanes> CoreLanes<F> {
    /// Lane `l`'s outputs (meaningful where no test of that lane failed).
    #[inline(always)]
    pub fn lane(&self, l: usize) -> FlatCore {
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
    pub fn irregular(&self, l: usize) -> bool {
        F::mask_lane(
            self.free_fall | self.y_singular | self.x_singular | self.low_thrust,
            l,
        )
    }
}

/// The closed-form flatness map without input validation (callers check the
/// airframe, density and finiteness once; see [`flat_to_state`]).
#[inline]
pub fn flat_core(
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
pub fn flat_core_lanes<F: Lanes>(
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
pub fn check_airframe_env(airframe: &Airframe, env: &Environment) -> Result<(), FlatnessError> {
    airframe.validate()?;
    if !(env.rho_kg_m3.is_finite() && env.rho_kg_m3 > 0.0) {
        return Err(FlatnessError::InvalidDensity {
            rho_kg_m3: env.rho_kg_m3,
        });
    }
    Ok(())
}
