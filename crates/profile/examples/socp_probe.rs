//! One time-optimal SOCP on the benchmark's 500-point path, for profiling
//! (`valgrind --tool=callgrind`): prints the problem size, IPM iterations and time.
//!
//! `cargo run -p sortie-profile --release --features research --example socp_probe [N] [REPS]`
//! (`SOCP_TOL`, `SOCP_EQUILIBRATE`: solver tolerance and equilibration passes;
//! `PROFILE_VERBOSE`: Clarabel's log and timers)

use sortie_dynamics::flatness::GRAVITY_M_S2;
use sortie_profile::{time_optimal_with, KinematicSocp, ProfileParams};
use sortie_trajectory::{allocate_times, min_snap, PathGrid};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(500);
    let reps: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    let wps = [
        [0.0, 0.0, 5.0],
        [60.0, 0.0, 5.0],
        [60.0, 40.0, 12.0],
        [0.0, 40.0, 8.0],
        [-20.0, 10.0, 5.0],
    ];
    let times = allocate_times(&wps, 10.0, 3.0)?;
    let traj = min_snap(&wps, &times)?;
    let mut params = ProfileParams {
        v_max_mps: Some(15.0),
        a_max_mps2: Some(5.0),
        tilt_max_rad: Some(35f64.to_radians()),
        thrust_max_n: Some(2.0 * 0.752 * GRAVITY_M_S2),
        drag_kg_per_m: 0.5 * 1.225 * 0.02,
        ..ProfileParams::new(0.752)
    };
    params.solver.verbose = std::env::var_os("PROFILE_VERBOSE").is_some();
    if let Some(t) = std::env::var_os("SOCP_TOL") {
        params.solver.tol = t.to_string_lossy().parse()?;
    }
    // SOCP_EQUILIBRATE=K: K passes of Clarabel's equilibration (default 2).
    if let Some(t) = std::env::var_os("SOCP_EQUILIBRATE") {
        params.solver.equilibrate_max_iter = t.to_string_lossy().parse()?;
    }
    let grid = PathGrid::new(&traj, n);
    let k = KinematicSocp::new(&grid, &params)?;
    println!(
        "N = {n}: {} variables, {} rows, {} cones ({} second-order)",
        k.problem.n_vars(),
        k.problem.n_rows(),
        k.problem.n_cones(),
        k.problem.n_soc(),
    );
    {
        // Fill of the KKT factor [εI Gᵀ; G −H] (H: a dense block per cone of dim ≤ 4).
        use clarabel::algebra::CscMatrix;
        use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};
        let nv = k.problem.n_vars();
        let (r, c, v) = k.problem.triplets();
        let (mut ri, mut ci, mut vi) = (Vec::new(), Vec::new(), Vec::new());
        for j in 0..nv {
            ri.push(j);
            ci.push(j);
            vi.push(1e-8);
        }
        for ((&r, &c), &v) in r.iter().zip(c).zip(v) {
            ri.push(c);
            ci.push(nv + r);
            vi.push(v);
        }
        let mut row = 0;
        for (soc, dim) in k.problem.cone_dims() {
            for a in 0..dim {
                for b in 0..dim {
                    if a <= b && (a == b || soc) {
                        ri.push(nv + row + a);
                        ci.push(nv + row + b);
                        vi.push(if a == b { -2.0 } else { -0.1 });
                    }
                }
            }
            row += dim;
        }
        let nk = nv + row;
        let kkt = CscMatrix::new_from_triplets(nk, nk, ri, ci, vi);
        let mut signs = vec![1i8; nv];
        signs.extend(std::iter::repeat_n(-1i8, row));
        let t0 = Instant::now();
        let mut f = QDLDLFactorisation::new(
            &kkt,
            Some(QDLDLSettings {
                Dsigns: Some(signs),
                ..QDLDLSettings::default()
            }),
        )?;
        println!(
            "KKT {nk}×{nk}: nnz(triu KKT) = {}, nnz(L) = {} (AMD), {:.2} ms",
            kkt.nnz(),
            f.nnzL(),
            1e3 * t0.elapsed().as_secs_f64()
        );
        let t0 = Instant::now();
        for _ in 0..100 {
            f.refactor()?;
        }
        let tf = t0.elapsed().as_secs_f64() / 100.0;
        let mut rhs = vec![1.0; nk];
        let t0 = Instant::now();
        for _ in 0..100 {
            f.solve(&mut rhs);
        }
        let ts = t0.elapsed().as_secs_f64() / 100.0;
        println!("  refactor {:.3} ms, solve {:.3} ms", 1e3 * tf, 1e3 * ts);
    }
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        let (prof, sol) = time_optimal_with(&grid, &params)?;
        let dt = t0.elapsed().as_secs_f64();
        best = best.min(dt);
        println!(
            "T = {:.9} s, objective {:.9}, {} IPM iterations, Clarabel {:.2} ms, total {:.2} ms",
            prof.total_time_s,
            sol.objective,
            sol.iterations,
            1e3 * sol.solve_time_s,
            1e3 * dt
        );
    }
    println!("best of {reps}: {:.2} ms", 1e3 * best);
    if std::env::var_os("SOCP_ANALYSE").is_some() {
        analyse(&grid, &params)?;
    }
    Ok(())
}

/// Active constraints at the time-optimal solution and points where the tilt limit is
/// implied by the speed and acceleration limits (development aid).
fn analyse(grid: &PathGrid, params: &ProfileParams) -> Result<(), Box<dyn std::error::Error>> {
    let (prof, _) = time_optimal_with(grid, params)?;
    let (m, dd) = (params.mass_kg, params.drag_kg_per_m);
    let mg = m * GRAVITY_M_S2;
    let (vmax, amax, th) = (15.0f64, 5.0f64, 35f64.to_radians());
    let ni = prof.a_mps2.len();
    let (mut act_v, mut act_a, mut act_t, mut implied, mut vimp) = (0, 0, 0, 0, 0);
    for k in 0..grid.s_m.len() {
        let a = prof.a_mps2[k.min(ni - 1)];
        let b = prof.b[k];
        let rp = grid.tangent[k];
        let rpp = grid.curvature_per_m[k];
        let acc: Vec<f64> = (0..3).map(|i| rp[i] * a + rpp[i] * b).collect();
        let an = acc.iter().map(|x| x * x).sum::<f64>().sqrt();
        let t: Vec<f64> = (0..3)
            .map(|i| m * acc[i] + dd * b * rp[i] + if i == 2 { mg } else { 0.0 })
            .collect();
        let tilt = t[0].hypot(t[1]) / t[2];
        let kap = {
            let rho = rp.iter().map(|x| x * x).sum::<f64>().sqrt();
            let al = (0..3).map(|i| rp[i] * rpp[i]).sum::<f64>() / rho;
            (0..3)
                .map(|i| (rpp[i] - al * rp[i] / rho).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let bmax = (vmax * vmax).min(amax / kap);
        if amax / kap <= vmax * vmax {
            vimp += 1;
        }
        let ok =
            |p: [f64; 3]| p[2] * th.sin() - p[0].hypot(p[1]) * th.cos() >= m * amax * (1.0 + 1e-6);
        let p2 = [dd * bmax * rp[0], dd * bmax * rp[1], mg + dd * bmax * rp[2]];
        if ok([0.0, 0.0, mg]) && ok(p2) {
            implied += 1;
        }
        act_v += (b >= vmax * vmax * (1.0 - 1e-4)) as usize;
        act_a += (an >= amax * (1.0 - 1e-4)) as usize;
        act_t += (tilt >= th.tan() * (1.0 - 1e-4)) as usize;
    }
    println!("active: speed {act_v}, accel {act_a}, tilt {act_t}; tilt implied at {implied}, speed implied by curvature at {vimp}");
    Ok(())
}
