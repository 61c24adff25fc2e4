//! The four-lane rotor kernel ([`RotorKernel::omega_torque_induced_x4`],
//! [`glauert_induced_velocity_x4`], [`fast_ln_x4`]) against the scalar functions it
//! vectorises: lane by lane the same value, over random operating points spanning
//! hover, climb, descent (including the windmill branch), zero thrust and cold or
//! warm starts, for the static, the curved-κ and the inflow-thrust rotor laws.

use sortie_dynamics::rotor::{
    fast_ln, fast_ln_x4, glauert_induced_velocity_warm_mps, glauert_induced_velocity_x4,
    InflowThrust, RotorKernel, RotorModel,
};

const D_M: f64 = 5.0 * 0.0254;
const RHO: f64 = 1.1;

/// xorshift64*: a fixed, reproducible stream of uniforms in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn models() -> [RotorModel; 3] {
    let plain = RotorModel::new(D_M, 0.25, 1.15, 0.009).expect("valid");
    let mut curved = plain;
    curved.kappa1 = 0.04;
    curved.kappa2 = -0.01;
    curved.kappa_ref_thrust_n = 2.0;
    curved.kappa_log_range = [-2.5, 2.0];
    let mut inflow = curved;
    inflow.inflow = InflowThrust {
        ct_per_j: -0.08,
        ct_per_mu2: 0.05,
        induced: true,
    };
    [plain, curved, inflow]
}

/// |a − b| ≤ 1e-12 relative (they are in fact equal: the same operations per lane).
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * b.abs().max(1e-12)
}

/// Random rotor inputs: mostly a flying envelope, sometimes zero thrust or a steep
/// descent, and warm starts that are absent, good, poor or out of range.
fn inputs(r: &mut Rng) -> (f64, f64, f64, Option<f64>) {
    let t = if r.next() < 0.03 {
        0.0
    } else {
        r.range(0.05, 30.0)
    };
    let vp = if r.next() < 0.1 {
        r.range(-25.0, -5.0)
    } else {
        r.range(-3.0, 8.0)
    };
    let vq = if r.next() < 0.1 {
        0.0
    } else {
        r.range(0.0, 25.0)
    };
    let g = r.next();
    let guess = if g < 0.25 {
        None
    } else if g < 0.5 {
        Some(r.range(0.0, 20.0))
    } else {
        let vi = glauert_induced_velocity_warm_mps(
            t,
            std::f64::consts::PI * 0.25 * D_M * D_M,
            RHO,
            vp,
            vq,
            None,
        );
        Some(vi * r.range(0.98, 1.02))
    };
    (t, vp, vq, guess)
}

#[test]
fn lane_kernel_equals_scalar_kernel_on_random_operating_points() {
    let mut r = Rng(0x9e37_79b9_7f4a_7c15);
    let mut lanes_taken = 0;
    for m in models() {
        let k = RotorKernel::new(&m, RHO).expect("valid");
        let area = m.disk_area_m2();
        for _ in 0..5000 {
            let pts: [(f64, f64, f64, Option<f64>); 4] = std::array::from_fn(|_| inputs(&mut r));
            let t = pts.map(|p| p.0);
            let vp = pts.map(|p| p.1);
            let vq = pts.map(|p| p.2);
            let g = pts.map(|p| p.3);
            let (w4, q4, v4) = k.omega_torque_induced_x4(t, vp, vq, g);
            let vi4 = glauert_induced_velocity_x4(t, area, RHO, vp, vq, g);
            if vp.iter().all(|&v| v >= 0.0) && t.iter().all(|&t| t > 0.0) {
                lanes_taken += 1;
            }
            for l in 0..4 {
                let (w, q, vi) = k.omega_torque_induced(t[l], vp[l], vq[l], g[l]);
                let vi_s = glauert_induced_velocity_warm_mps(t[l], area, RHO, vp[l], vq[l], g[l]);
                assert!(close(w4[l], w), "omega {} vs {w} at {:?}", w4[l], pts[l]);
                assert!(close(q4[l], q), "torque {} vs {q} at {:?}", q4[l], pts[l]);
                assert!(close(v4[l], vi), "v_i {} vs {vi} at {:?}", v4[l], pts[l]);
                assert!(
                    close(vi4[l], vi_s),
                    "glauert {} vs {vi_s} at {:?}",
                    vi4[l],
                    pts[l]
                );
                assert!(w4[l].is_finite() && q4[l].is_finite() && v4[l].is_finite());
            }
        }
    }
    // The lane path itself (all four lanes in the normal working state) was exercised.
    assert!(lanes_taken > 1000, "{lanes_taken}");
}

#[test]
fn lane_ln_equals_scalar_ln() {
    let mut r = Rng(12345);
    for _ in 0..20000 {
        let x: [f64; 4] = std::array::from_fn(|_| 10f64.powf(r.range(-8.0, 8.0)));
        let y = fast_ln_x4(x);
        for l in 0..4 {
            assert_eq!(y[l].to_bits(), fast_ln(x[l]).to_bits(), "{}", x[l]);
            assert!((y[l] - x[l].ln()).abs() <= 4.0 * f64::EPSILON * x[l].ln().abs().max(1.0));
        }
    }
    // A lane the scalar function sends to `f64::ln` (zero, negative, subnormal, ∞).
    let y = fast_ln_x4([0.0, -1.0, 2.0, f64::INFINITY]);
    assert_eq!(y[0], f64::NEG_INFINITY);
    assert!(y[1].is_nan());
    assert_eq!(y[2].to_bits(), fast_ln(2.0).to_bits());
    assert_eq!(y[3], f64::INFINITY);
}

/// The lanes are not just close to the scalar kernel but equal to it, bit for bit (on
/// an AVX machine this is the AVX build of `glauert_induced_velocity_x4`), over
/// the random points above and over a smooth sweep with warm starts extrapolated from
/// the two previous samples, as `check` drives it.
#[test]
fn lane_kernel_is_bit_identical_to_the_scalar_kernel() {
    let bits = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    let mut r = Rng(0x2545_f491_4f6c_dd1d);
    for m in models() {
        let k = RotorKernel::new(&m, RHO).expect("valid");
        let area = m.disk_area_m2();
        for _ in 0..5000 {
            let pts: [(f64, f64, f64, Option<f64>); 4] = std::array::from_fn(|_| inputs(&mut r));
            let (t, vp, vq, g) = (
                pts.map(|p| p.0),
                pts.map(|p| p.1),
                pts.map(|p| p.2),
                pts.map(|p| p.3),
            );
            let (w4, q4, v4) = k.omega_torque_induced_x4(t, vp, vq, g);
            let vi4 = glauert_induced_velocity_x4(t, area, RHO, vp, vq, g);
            for l in 0..4 {
                let (w, q, vi) = k.omega_torque_induced(t[l], vp[l], vq[l], g[l]);
                let vi_s = glauert_induced_velocity_warm_mps(t[l], area, RHO, vp[l], vq[l], g[l]);
                assert!(bits(w4[l], w) && bits(q4[l], q), "{:?}", pts[l]);
                assert!(bits(v4[l], vi) && bits(vi4[l], vi_s), "{:?}", pts[l]);
            }
        }
        // A cruise-like sweep: thrust and airspeeds varying smoothly, warm starts
        // 2·v_{k−1} − v_{k−2} per rotor.
        let mut hist: [[Option<f64>; 2]; 4] = [[None; 2]; 4];
        for i in 0..4000 {
            let x = i as f64 * 0.01;
            let t: [f64; 4] = std::array::from_fn(|l| 3.0 + (x + l as f64).sin());
            let vp: [f64; 4] = std::array::from_fn(|l| 0.8 * (0.7 * x + l as f64).cos());
            let vq: [f64; 4] = std::array::from_fn(|l| 6.0 + 5.0 * (0.3 * x + l as f64).sin());
            let g: [Option<f64>; 4] = std::array::from_fn(|l| match hist[l] {
                [Some(a), Some(b)] => Some(2.0 * a - b),
                [a, _] => a,
            });
            let (_, _, v4) = k.omega_torque_induced_x4(t, vp, vq, g);
            for l in 0..4 {
                let (_, _, vi) = k.omega_torque_induced(t[l], vp[l], vq[l], g[l]);
                assert!(bits(v4[l], vi), "sample {i} rotor {l}");
                hist[l] = [Some(v4[l]), hist[l][0]];
            }
        }
    }
}
