//! The per-sample rotor solve: the kernel with the per-density constants of the Glauert
//! Newton solve, written once over lanes (one or four rotors) and compiled for AVX at run
//! time, and the scalar entries of the Glauert solve.

use super::*;

/// [`RotorModel::evaluate_warm`] with everything that depends only on the model and
/// the air density computed once (for evaluating one rotor at many samples, as
/// `sortie_planner::check` does): the same equations and the same result to round-off
/// (≤ 1e-12 relative), without the per-call input validation — thrust must be finite
/// and ≥ 0, the airspeed components finite.
#[derive(Debug, Clone, Copy)]
pub struct RotorKernel {
    model: RotorModel,
    rho: f64,
    area: f64,
    radius: f64,
    /// 2π / √(C_T ρ D⁴): Ω = this · √T (static law).
    omega_per_sqrt_t: f64,
    /// ρA σC_d0 / 8.
    profile: f64,
    /// ln T_ref of the κ(T) law.
    ln_ref: f64,
}

impl RotorKernel {
    /// Precomputes the constants of `model` at density `rho_kg_m3` (validated).
    pub fn new(model: &RotorModel, rho_kg_m3: f64) -> Result<Self, RotorError> {
        model.validate()?;
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(RotorError::InvalidDensity { rho_kg_m3 });
        }
        let area = model.disk_area_m2();
        let d2 = model.diameter_m * model.diameter_m;
        Ok(Self {
            model: *model,
            rho: rho_kg_m3,
            area,
            radius: model.radius_m(),
            omega_per_sqrt_t: 2.0 * PI / (model.thrust_coefficient * rho_kg_m3 * d2 * d2).sqrt(),
            profile: rho_kg_m3 * area * model.sigma_cd0 / 8.0,
            ln_ref: fast_ln(model.kappa_ref_thrust_n),
        })
    }

    /// Rotor speed Ω (rad/s), shaft torque Q (N·m) and induced velocity v_i (m/s) at
    /// thrust `thrust_n` (finite, ≥ 0) and airspeed (`v_perp_mps` into the disk,
    /// `v_par_mps` in plane), starting the v_i solve from `induced_guess_mps`.
    #[inline]
    pub fn omega_torque_induced(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        induced_guess_mps: Option<f64>,
    ) -> (f64, f64, f64) {
        let v_i = glauert_induced_velocity_warm_mps(
            thrust_n,
            self.area,
            self.rho,
            v_perp_mps,
            v_par_mps,
            induced_guess_mps,
        );
        let (omega, torque) = self.omega_torque(thrust_n, v_perp_mps, v_par_mps, v_i);
        (omega, torque, v_i)
    }

    /// [`Self::omega_torque_induced`] for four rotors at once: lane `l` is bit-for-bit
    /// `omega_torque_induced(thrust_n[l], v_perp_mps[l], v_par_mps[l], guess[l])` (the
    /// same generic code on [`F4`] lanes). The Glauert Newton iteration runs on all
    /// lanes with a per-lane certified stop ([`glauert_induced_velocity_x4`]).
    #[inline(always)]
    pub fn omega_torque_induced_x4(
        &self,
        thrust_n: [f64; 4],
        v_perp_mps: [f64; 4],
        v_par_mps: [f64; 4],
        induced_guess_mps: [Option<f64>; 4],
    ) -> ([f64; 4], [f64; 4], [f64; 4]) {
        let v_i = glauert_induced_velocity_x4(
            thrust_n,
            self.area,
            self.rho,
            v_perp_mps,
            v_par_mps,
            induced_guess_mps,
        );
        let (omega, torque) = self.omega_torque(
            F4::new(thrust_n),
            F4::new(v_perp_mps),
            F4::new(v_par_mps),
            F4::new(v_i),
        );
        (omega.to_array(), torque.to_array(), v_i)
    }

    /// Ω and Q = P/Ω (0 where Ω = 0) given the induced velocity `v_i`, on any lanes:
    /// the power law of the module docs with κ(T) by [`fast_ln`].
    #[inline(always)]
    fn omega_torque<F: Lanes>(&self, thrust_n: F, v_perp_mps: F, v_par_mps: F, v_i: F) -> (F, F) {
        let m = &self.model;
        let zero = F::splat(0.0);
        let omega = if m.inflow.is_static() {
            F::splat(self.omega_per_sqrt_t) * thrust_n.max(zero).sqrt()
        } else {
            F::from_fn(|l| {
                let t = thrust_n.lane(l);
                let v_h = (t / (2.0 * self.rho * self.area)).sqrt();
                m.omega_inflow_rad_s(
                    t,
                    v_perp_mps.lane(l),
                    v_par_mps.lane(l),
                    v_i.lane(l),
                    v_h,
                    self.rho,
                )
            })
        };
        let kappa = if m.kappa1 == 0.0 && m.kappa2 == 0.0 {
            F::splat(m.kappa0)
        } else {
            // lo ≤ hi: `RotorKernel::new` validated the model.
            let [lo, hi] = m.kappa_log_range.map(F::splat);
            let c = (fast_ln_lanes(thrust_n) - F::splat(self.ln_ref)).clamp(lo, hi);
            let x = F::select(thrust_n.gt(zero), c, lo);
            F::splat(m.kappa0) + x * (F::splat(m.kappa1) + x * F::splat(m.kappa2))
        };
        let tip = omega * F::splat(self.radius);
        let induced = kappa * thrust_n * (v_perp_mps + v_i).max(zero);
        let profile =
            F::splat(self.profile) * tip * (tip * tip + F::splat(m.k_mu) * v_par_mps * v_par_mps);
        let power = induced + profile;
        let torque = F::select(omega.gt(zero), power / omega, zero);
        (omega, torque)
    }
}

/// [`fast_ln`] on four lanes (lanes that `fast_ln` sends to `f64::ln` make the whole
/// call take the scalar function per lane).
#[inline(always)]
pub fn fast_ln_x4(x: [f64; 4]) -> [f64; 4] {
    fast_ln_lanes(F4::new(x)).to_array()
}

/// Whether [`fast_ln`] takes its series for `x` (positive, normal, finite).
#[inline(always)]
pub(super) fn fast_ln_regular(x: f64) -> bool {
    let exp = (x.to_bits() >> 52) & 0x7ff;
    !(x.is_sign_negative() || exp == 0 || exp == 0x7ff)
}

/// [`fast_ln`] on any lanes: the series where every lane is regular, else per lane.
#[inline(always)]
pub(super) fn fast_ln_lanes<F: Lanes>(x: F) -> F {
    if !F::all(F::mask_from_fn(|l| fast_ln_regular(x.lane(l)))) {
        return F::from_fn(|l| {
            let x = x.lane(l);
            if fast_ln_regular(x) {
                fast_ln_series(x)
            } else {
                x.ln()
            }
        });
    }
    fast_ln_series(x)
}

/// The series of [`fast_ln`] for regular lanes: x = 2^e·m, m ∈ [√½, √2),
/// ln x = e ln 2 + 2 atanh((m − 1)/(m + 1)).
#[inline(always)]
pub(super) fn fast_ln_series<F: Lanes>(x: F) -> F {
    let bits = |l: usize| x.lane(l).to_bits();
    let e = F::from_fn(|l| (((bits(l) >> 52) & 0x7ff) as i64 - 1023) as f64);
    let m =
        F::from_fn(|l| f64::from_bits((bits(l) & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000));
    let big = m.gt(F::splat(std::f64::consts::SQRT_2));
    let m = F::select(big, m * F::splat(0.5), m);
    let e = F::select(big, e + F::splat(1.0), e);
    let one = F::splat(1.0);
    let f = (m - one) / (m + one);
    let f2 = f * f;
    let mut p = F::splat(1.0 / 19.0);
    for k in (0..9).rev() {
        p = p * f2 + F::splat(1.0 / (2 * k + 1) as f64);
    }
    e * F::splat(std::f64::consts::LN_2) + F::splat(2.0) * f * p
}

/// [`glauert_induced_velocity_warm_mps`] for four rotors: lane `l` is bit-for-bit the
/// scalar result. When every lane is in the normal working state at positive thrust,
/// the Newton iteration (`glauert_normal`) runs on the lanes together, each lane
/// stopping by the scalar rule (its certified error bound) and keeping its value while
/// the others go on; otherwise each lane takes the scalar function. Compiled for AVX
/// where the CPU has it ([`sortie_simd::avx`]), the same code either way.
#[inline(always)]
pub fn glauert_induced_velocity_x4(
    thrust_n: [f64; 4],
    disk_area_m2: f64,
    rho_kg_m3: f64,
    v_perp_mps: [f64; 4],
    v_par_mps: [f64; 4],
    guess_mps: [Option<f64>; 4],
) -> [f64; 4] {
    #[cfg(target_arch = "x86_64")]
    {
        if sortie_simd::avx() {
            // SAFETY: the CPU has AVX, checked just above.
            return unsafe {
                glauert_x4_avx(
                    thrust_n,
                    disk_area_m2,
                    rho_kg_m3,
                    v_perp_mps,
                    v_par_mps,
                    guess_mps,
                )
            };
        }
    }
    glauert_x4(
        thrust_n,
        disk_area_m2,
        rho_kg_m3,
        v_perp_mps,
        v_par_mps,
        guess_mps,
    )
}

/// [`glauert_x4`] compiled with AVX enabled.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
pub(super) unsafe fn glauert_x4_avx(
    thrust_n: [f64; 4],
    disk_area_m2: f64,
    rho_kg_m3: f64,
    v_perp_mps: [f64; 4],
    v_par_mps: [f64; 4],
    guess_mps: [Option<f64>; 4],
) -> [f64; 4] {
    glauert_x4(
        thrust_n,
        disk_area_m2,
        rho_kg_m3,
        v_perp_mps,
        v_par_mps,
        guess_mps,
    )
}

/// The body of [`glauert_induced_velocity_x4`].
#[inline(always)]
pub(super) fn glauert_x4(
    thrust_n: [f64; 4],
    disk_area_m2: f64,
    rho_kg_m3: f64,
    v_perp_mps: [f64; 4],
    v_par_mps: [f64; 4],
    guess_mps: [Option<f64>; 4],
) -> [f64; 4] {
    let lanes = glauert_normal(
        F4::new(thrust_n),
        F4::splat(2.0 * rho_kg_m3 * disk_area_m2),
        F4::new(v_perp_mps),
        F4::new(v_par_mps),
        F4::from_fn(|l| guess_mps[l].unwrap_or(0.0)),
        F4::mask_from_fn(|l| guess_mps[l].is_some()),
    );
    match lanes {
        Some(v) => v.to_array(),
        None => std::array::from_fn(|l| {
            glauert_induced_velocity_warm_mps(
                thrust_n[l],
                disk_area_m2,
                rho_kg_m3,
                v_perp_mps[l],
                v_par_mps[l],
                guess_mps[l],
            )
        }),
    }
}

/// The normal-working-state solve of [`glauert_induced_velocity_warm_mps`] on any
/// lanes: `None` unless every lane is in the normal working state at positive thrust
/// (0 < v_h² < ∞, and V_⊥ ≥ 0 or g(v_lo) ≤ 0), else the root of
/// g(v) = v √(V_∥² + (V_⊥ + v)²) − v_h² by Newton from the start (the guess where one
/// is given (`has_guess`) inside (v_lo, cap), else an upper bound of the root). Each
/// lane stops by the scalar rule and keeps its value while the others go on; on one
/// lane this is the scalar loop. `two_rho_area` is 2ρA.
#[inline(always)]
pub(super) fn glauert_normal<F: Lanes>(
    thrust_n: F,
    two_rho_area: F,
    v_perp_mps: F,
    v_par_mps: F,
    guess_mps: F,
    has_guess: F::Mask,
) -> Option<F> {
    let zero = F::splat(0.0);
    let vh2 = thrust_n / two_rho_area;
    let vpar2 = v_par_mps * v_par_mps;
    let v_lo = (-v_perp_mps).max(zero);
    let vh = vh2.sqrt();
    let climb = v_perp_mps.ge(zero);
    let mut normal = vh2.gt(zero) & vh2.lt(F::splat(f64::INFINITY));
    // In descent, the normal working state needs g(v_lo) ≤ 0 (in climb v_lo = 0 and
    // g(0) = −v_h² < 0).
    if !F::all(climb) {
        let w = v_perp_mps + v_lo;
        let s = (vpar2 + w * w).sqrt();
        normal = normal & (climb | (v_lo * s - vh2).le(zero));
    }
    if !F::all(normal) {
        return None;
    }
    // Upper bounds of the root: v_lo + v_h, and v_h in climb; a guess inside
    // (v_lo, bound) is taken as it is (from below, the first step lands above the
    // root, capped at the bound; from above the iteration decreases monotonically).
    let cap = F::select(climb, vh, v_lo + vh);
    let take = has_guess & guess_mps.gt(v_lo) & guess_mps.lt(cap);
    let mut v = guess_mps;
    if !F::all(take) {
        // Cold start: the bound, or v_h²/|V_∥| (a bound too) when that is smaller.
        let vpar_abs = v_par_mps.abs();
        let edge = (vh2 / vpar_abs).max(v_lo).min(cap);
        let cold = F::select(vpar_abs.gt(zero), edge, cap);
        v = F::select(take, guess_mps, cold);
    }
    let mut from_below = take;
    let tol = F::splat(1e-13) * vh;
    let two = F::splat(2.0);
    // A lane that has stopped keeps `out` and stays stopped; the others take the
    // scalar loop's step.
    let mut done = F::mask_from_fn(|_| false);
    let mut out = zero;
    for _ in 0..60 {
        let w = v_perp_mps + v;
        let s2 = vpar2 + w * w;
        let s = s2.sqrt();
        let f = v * s - vh2;
        // g' = s + v w / s = (s² + v w)/s: one division per step.
        let den = s2 + v * w;
        let q = F::splat(1.0) / den;
        let step = f * s * q;
        let next = (v - step).max(v_lo).min(cap);
        // Newton's error after the step is g''(ξ)/(2g') e² with e ≈ step, and
        // g'' = 2w/s + v V_∥²/s³ ≤ 2 + v/s on this branch (|w| ≤ s, V_∥ ≤ s): stop
        // when that bound, 2(2 + v/s) e²/g' = 2(2s + v) e²/(s² + v w) (a factor 4
        // of margin), is below the tolerance.
        let bound = two * (two * s + v) * step * step * q;
        // The scalar loop's exits, in its order: the value is already the root (or
        // above it after a step from below), g' is not positive (or NaN), the step is
        // certified.
        let at_root = f.eq(zero) | (f.lt(zero) & !from_below);
        let flat = den.is_nan() | den.le(zero);
        let certified = step.abs().le(tol) | bound.le(tol) | next.eq(v);
        let keep = at_root | flat;
        let stop = keep | certified;
        let value = F::select(keep, v, next);
        // Active lanes that stop take `value`; active lanes that go on take `next`.
        out = F::select(!done & stop, value, out);
        v = F::select(!(done | stop), next, v);
        done = done | stop;
        from_below = F::mask_from_fn(|_| false);
        if F::all(done) {
            return Some(out);
        }
    }
    Some(F::select(done, out, v))
}

/// Natural logarithm to within a few ulp without a library call: x = 2^e·m with
/// m ∈ [√½, √2), ln m = 2 atanh(f), f = (m − 1)/(m + 1), |f| ≤ 0.172, by its series to
/// f¹⁹ (truncation < 1e-17 relative). Falls back to `f64::ln` for zero, negative,
/// subnormal and non-finite x.
#[inline]
pub fn fast_ln(x: f64) -> f64 {
    fast_ln_lanes(x)
}

/// Glauert induced velocity v_i (m/s): root of
/// `v_i √(V_∥² + (V_⊥ + v_i)²) = v_h²`, v_h² = T/(2ρA). Picks the normal-working-state
/// root (V_⊥ + v_i ≥ 0) when it exists, else the windmill-state root (see module docs).
/// Returns 0 for T ≤ 0. Converges to ~1e-13 relative.
///
/// Normal working state: g(v) = v √(V_∥² + (V_⊥ + v)²) − v_h² is increasing and convex
/// on [max(0, −V_⊥), ∞), so Newton started from an upper bound of the root (the least of
/// v_lo + v_h, v_h when V_⊥ ≥ 0, and v_h²/V_∥) decreases monotonically to it without a
/// safeguard (typically 3–5 steps, one square root each). Windmill state: safeguarded
/// Newton inside a bracket (bisection fallback).
pub fn glauert_induced_velocity_mps(
    thrust_n: f64,
    disk_area_m2: f64,
    rho_kg_m3: f64,
    v_perp_mps: f64,
    v_par_mps: f64,
) -> f64 {
    glauert_induced_velocity_warm_mps(
        thrust_n,
        disk_area_m2,
        rho_kg_m3,
        v_perp_mps,
        v_par_mps,
        None,
    )
}

/// [`glauert_induced_velocity_mps`] with an optional starting value `guess_mps` for the
/// normal-working-state Newton iteration (e.g. the previous time step's v_i). g is
/// increasing and convex there, so Newton converges from any start > max(0, −V_⊥)
/// (other guesses are ignored): a
/// start below the root lands above it after one step and then decreases monotonically.
/// The root is the same (to the ~1e-13 tolerance) whatever the guess.
pub fn glauert_induced_velocity_warm_mps(
    thrust_n: f64,
    disk_area_m2: f64,
    rho_kg_m3: f64,
    v_perp_mps: f64,
    v_par_mps: f64,
    guess_mps: Option<f64>,
) -> f64 {
    let vh2 = thrust_n / (2.0 * rho_kg_m3 * disk_area_m2);
    if !vh2.is_finite() || vh2 <= 0.0 {
        return 0.0;
    }
    // Normal working state: the lane solve on one lane.
    if let Some(v) = glauert_normal(
        thrust_n,
        2.0 * rho_kg_m3 * disk_area_m2,
        v_perp_mps,
        v_par_mps,
        guess_mps.unwrap_or(0.0),
        guess_mps.is_some(),
    ) {
        return v;
    }
    let vpar2 = v_par_mps * v_par_mps;
    let s_at = |v: f64| {
        let w = v_perp_mps + v;
        (vpar2 + w * w).sqrt()
    };
    let v_lo = (-v_perp_mps).max(0.0);
    let vh = vh2.sqrt();
    // Windmill state: the root lies in [0, v_lo].
    let (mut lo, mut hi) = (0.0, v_lo);
    let mut v = vh.clamp(lo, hi);
    for _ in 0..100 {
        let s = s_at(v);
        let f = v * s - vh2;
        if f == 0.0 {
            return v;
        }
        if f > 0.0 {
            hi = v;
        } else {
            lo = v;
        }
        let df = s + if s > 0.0 {
            v * (v_perp_mps + v) / s
        } else {
            0.0
        };
        let mut next = if df > 0.0 { v - f / df } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        let done = (next - v).abs() <= 1e-15 * vh || hi - lo <= 1e-15 * vh;
        v = next;
        if done {
            break;
        }
    }
    v
}
