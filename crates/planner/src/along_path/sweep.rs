//! The best constant cruise speed on the path ([`constant_speed_sweep`]).

use super::*;

/// The best constant cruise speed: the time-optimal profile under a speed cap v (so
/// accelerations, turns and the tilt limit are respected) for `n_speeds` speeds evenly
/// from 2 m/s to the speed limit, then four golden-section steps around the best;
/// "best" = least charge among the flyable, else the least violation.
pub fn constant_speed_sweep(
    sim: &Simulator<'_>,
    params: &ProfileParams,
    n_speeds: usize,
    deadline_s: Option<f64>,
) -> Result<(Vec<SweepPoint>, BestConstant), OptimizeError> {
    constant_speed_sweep_observed(sim, params, n_speeds, deadline_s, &NoProgress)
}

/// [`constant_speed_sweep`], reporting the speeds flown to `progress` (stage
/// [`SWEEP_STAGE`]; the total counts the golden-section steps, skipped when no speed is
/// flyable).
pub fn constant_speed_sweep_observed(
    sim: &Simulator<'_>,
    params: &ProfileParams,
    n_speeds: usize,
    deadline_s: Option<f64>,
    progress: &dyn Progress,
) -> Result<(Vec<SweepPoint>, BestConstant), OptimizeError> {
    let count = Counter::new(
        progress,
        SWEEP_STAGE,
        (n_speeds.max(2) + 2 * GOLDEN_STEPS) as u64,
    );
    let vmax = params.v_max_mps.unwrap_or(15.0);
    let grid = sim.path.grid();
    let mut pts = Vec::new();
    let mut best: Option<(f64, Candidate)> = None;
    // Speeds are flown in parallel (rayon), results kept in speed order: deterministic.
    let fly = |v: f64| -> Result<Candidate, OptimizeError> {
        let p = ProfileParams {
            v_max_mps: Some(v),
            ..*params
        };
        let prof = time_optimal(grid, &p)?;
        let c = sim.run(&prof);
        count.add(1);
        c
    };
    let take = |vs: &[f64],
                pts: &mut Vec<SweepPoint>,
                best: &mut Option<(f64, Candidate)>|
     -> Result<Vec<SweepPoint>, OptimizeError> {
        let cs: Vec<Candidate> = vs.par_iter().map(|&v| fly(v)).collect::<Result<_, _>>()?;
        let mut new = Vec::with_capacity(vs.len());
        for (&v, c) in vs.iter().zip(cs) {
            let ft = c.result.summary.flight_time_s;
            let meets = deadline_s.is_none_or(|d| ft <= d);
            let sp = SweepPoint {
                speed_mps: v,
                charge_ah: c.result.summary.charge_ah,
                flight_time_s: ft,
                feasible: c.result.feasible,
                violated: c.result.violated(),
            };
            pts.push(sp.clone());
            new.push(sp);
            if meets && best.as_ref().is_none_or(|(_, b)| better(&c, b, sim)) {
                *best = Some((v, c));
            }
        }
        Ok(new)
    };
    let v_lo = 2.0f64.min(vmax);
    let n = n_speeds.max(2);
    let step = (vmax - v_lo) / (n - 1) as f64;
    let speeds: Vec<f64> = (0..n)
        .map(|i| {
            if i + 1 == n {
                vmax
            } else {
                v_lo + i as f64 * step
            }
        })
        .collect();
    take(&speeds, &mut pts, &mut best)?;
    if let Some(vb) = best.as_ref().map(|(v, _)| *v) {
        let (mut lo, mut hi) = ((vb - step).max(1.0), (vb + step).min(vmax));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..GOLDEN_STEPS {
            let c1 = hi - g * (hi - lo);
            let c2 = lo + g * (hi - lo);
            let q = take(&[c1, c2], &mut pts, &mut best)?;
            let key = |p: &SweepPoint| {
                if p.feasible {
                    p.charge_ah
                } else {
                    f64::INFINITY
                }
            };
            if key(&q[0]) <= key(&q[1]) {
                hi = c2;
            } else {
                lo = c1;
            }
        }
    }
    count.finish();
    pts.sort_by(|a, b| a.speed_mps.total_cmp(&b.speed_mps));
    Ok((pts, best))
}
