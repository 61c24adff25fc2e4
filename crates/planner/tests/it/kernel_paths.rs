//! The lane kernels' two builds (issue #16): the AVX build that run-time dispatch takes
//! on an AVX machine and the portable build, forced here by
//! [`force_portable_path_for_tests`], give the same bits — the four-rotor kernel
//! against the scalar one on random operating points, trajectory sampling, and the whole
//! check of shipped missions (flatness, rotor and sampling kernels together).

use std::path::PathBuf;
use std::sync::Mutex;

use sortie_dynamics::rotor::{
    glauert_induced_velocity_warm_mps, glauert_induced_velocity_x4, InflowThrust, RotorKernel,
    RotorModel,
};
use sortie_planner::check::evaluate;
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::FlightVehicle;
use sortie_simd::{avx, force_portable_path_for_tests};
use sortie_trajectory::{allocate_times, min_snap, State};

/// Serialises this module's tests: one of them forcing the portable build must not be
/// switched back by another half-way (results would still agree, but a run could then
/// compare the AVX build with itself).
static SWITCH: Mutex<()> = Mutex::new(());

/// `f` on the AVX build (where the CPU has it) and on the portable build.
fn both<T>(f: impl Fn() -> T) -> (T, T) {
    let _g = SWITCH.lock().unwrap_or_else(|e| e.into_inner());
    if !avx() {
        eprintln!("note: this CPU has no AVX, both runs take the portable build");
    }
    let native = f();
    force_portable_path_for_tests(true);
    assert!(!avx(), "the switch forces the portable build");
    let portable = f();
    force_portable_path_for_tests(false);
    (native, portable)
}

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
}

/// Thrust (N), axial and in-plane airspeed (m/s), warm start of one rotor.
type Point = (f64, f64, f64, Option<f64>);

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn rotor_kernel_builds_agree_bit_for_bit_with_each_other_and_the_scalar_kernel() {
    let d = 5.0 * 0.0254;
    let rho = 1.1;
    let plain = RotorModel::new(d, 0.25, 1.15, 0.009).expect("valid");
    let mut curved = plain;
    (curved.kappa1, curved.kappa2) = (0.04, -0.01);
    curved.kappa_ref_thrust_n = 2.0;
    curved.kappa_log_range = [-2.5, 2.0];
    let mut inflow = curved;
    inflow.inflow = InflowThrust {
        ct_per_j: -0.08,
        ct_per_mu2: 0.05,
        induced: true,
    };
    let mut r = Rng(0x51_7cc1_b727_220a);
    let mut all_lanes = 0;
    for m in [plain, curved, inflow] {
        let k = RotorKernel::new(&m, rho).expect("valid");
        let area = m.disk_area_m2();
        // Hover to fast flight, climb and descent (some in the windmill state), zero
        // thrust, cold starts and warm starts good or out of range.
        let pts: Vec<[Point; 4]> = (0..4000)
            .map(|_| {
                std::array::from_fn(|_| {
                    let t = if r.range(0.0, 1.0) < 0.03 {
                        0.0
                    } else {
                        r.range(0.05, 30.0)
                    };
                    let vp = if r.range(0.0, 1.0) < 0.1 {
                        r.range(-25.0, -5.0)
                    } else {
                        r.range(-3.0, 8.0)
                    };
                    let vq = r.range(0.0, 25.0);
                    let g = match r.range(0.0, 1.0) {
                        x if x < 0.3 => None,
                        x if x < 0.5 => Some(r.range(0.0, 20.0)),
                        _ => Some(
                            glauert_induced_velocity_warm_mps(t, area, rho, vp, vq, None)
                                * r.range(0.98, 1.02),
                        ),
                    };
                    (t, vp, vq, g)
                })
            })
            .collect();
        all_lanes += pts
            .iter()
            .filter(|p| p.iter().all(|q| q.0 > 0.0 && q.1 >= 0.0))
            .count();
        let run = || {
            let mut out = Vec::new();
            for p in &pts {
                let (t, vp, vq, g) = (
                    p.map(|x| x.0),
                    p.map(|x| x.1),
                    p.map(|x| x.2),
                    p.map(|x| x.3),
                );
                let (w, q, v) = k.omega_torque_induced_x4(t, vp, vq, g);
                out.extend(w.into_iter().chain(q).chain(v));
                out.extend(glauert_induced_velocity_x4(t, area, rho, vp, vq, g));
            }
            bits(&out)
        };
        let (native, portable) = both(run);
        assert_eq!(native, portable, "AVX and portable builds differ");
        // Lane by lane the scalar kernel (no dispatch: one lane of the same code).
        let mut scalar = Vec::new();
        for p in &pts {
            let s: [(f64, f64, f64); 4] =
                p.map(|(t, vp, vq, g)| k.omega_torque_induced(t, vp, vq, g));
            scalar.extend(
                s.iter()
                    .map(|x| x.0)
                    .chain(s.iter().map(|x| x.1))
                    .chain(s.iter().map(|x| x.2)),
            );
            scalar.extend(
                p.map(|(t, vp, vq, g)| glauert_induced_velocity_warm_mps(t, area, rho, vp, vq, g)),
            );
        }
        assert_eq!(native, bits(&scalar), "four lanes differ from one lane");
    }
    // The lane solve itself (every lane in the normal working state) was exercised.
    assert!(all_lanes > 1500, "{all_lanes}");
}

fn state_bits(states: &[State]) -> Vec<u64> {
    states
        .iter()
        .flat_map(|s| [s.p, s.v, s.a, s.j, s.s])
        .flatten()
        .map(f64::to_bits)
        .collect()
}

#[test]
fn trajectory_sampling_builds_agree_bit_for_bit() {
    let wps: Vec<[f64; 3]> = (0..30)
        .map(|i| {
            let x = i as f64;
            [
                40.0 * (0.3 * x).sin(),
                25.0 * x,
                10.0 + 3.0 * (0.7 * x).cos(),
            ]
        })
        .collect();
    let times = allocate_times(&wps, 8.0, 4.0).expect("valid waypoints");
    let traj = min_snap(&wps, &times).expect("solves");
    let (native, portable) = both(|| state_bits(&traj.sample(0.01)));
    assert!(native.len() > 1000 * 15);
    assert_eq!(native, portable);
    // `eval` at the same times (one Taylor expansion per call) gives the same bits.
    let ts = traj.sample_times_s(0.01);
    let evals: Vec<State> = ts.iter().map(|&t| traj.eval(t)).collect();
    assert_eq!(state_bits(&evals), native);
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn check_of_shipped_missions_is_bit_identical_on_both_builds() {
    // The figure eight (heading along the track, turns), the inspection (climbs,
    // descents, holds) and the delivery.
    for name in ["figure8.toml", "inspection.toml", "delivery.toml"] {
        let path = repo().join("missions").join(name);
        let m = Mission::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let v = FlightVehicle::load(&m.vehicle_path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (native, portable) = both(|| format!("{:?}", evaluate(&m, &v).expect("evaluates")));
        assert!(native.len() > 10_000, "{name}: {}", native.len());
        // `{:?}` prints every f64 in its shortest round-trip form: equal text is equal bits.
        assert!(native == portable, "{name}: the builds differ");
    }
}
