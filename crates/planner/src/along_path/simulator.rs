//! The full nonlinear simulation of a candidate profile ([`Simulator`]), the SCP's true
//! charge.

use super::*;

/// Profile limits from the mission's effective limits (acceleration and tilt at
/// [`LIMIT_FRACTION`]); drag from a quadratic drag model.
pub fn profile_params(
    mission: &Mission,
    vehicle: &FlightVehicle,
    limits: &EffectiveLimits,
) -> ProfileParams {
    let mass = vehicle.airframe.mass_kg + mission.file.payload_mass_kg;
    let rho = mission.environment.rho_kg_m3;
    let drag = match vehicle.airframe.drag {
        DragModel::Quadratic { cd_area_m2 } => 0.5 * rho * cd_area_m2,
        _ => 0.0,
    };
    ProfileParams {
        drag_kg_per_m: drag,
        v_max_mps: Some(limits.max_speed_mps * (1.0 - 1e-4)),
        a_max_mps2: Some(limits.max_accel_mps2 * LIMIT_FRACTION),
        tilt_max_rad: Some((limits.max_tilt_deg * LIMIT_FRACTION).to_radians()),
        ..ProfileParams::new(mass)
    }
}

/// Flies profiles through the full simulation.
pub struct Simulator<'a> {
    /// The mission.
    pub mission: &'a Mission,
    /// The vehicle.
    pub vehicle: &'a FlightVehicle,
    /// The path.
    pub path: &'a MissionPath,
    /// Smoothing kernel support, s.
    pub smoothing_s: f64,
    pub(super) mass_kg: f64,
    pub(super) cd_area_m2: f64,
}

impl<'a> Simulator<'a> {
    /// A simulator of `mission` on `vehicle` along `path`.
    pub fn new(
        mission: &'a Mission,
        vehicle: &'a FlightVehicle,
        path: &'a MissionPath,
        smoothing_s: f64,
    ) -> Self {
        Self {
            mission,
            vehicle,
            path,
            smoothing_s,
            mass_kg: vehicle.airframe.mass_kg + mission.file.payload_mass_kg,
            cd_area_m2: match vehicle.airframe.drag {
                DragModel::Quadratic { cd_area_m2 } => cd_area_m2,
                _ => 0.0,
            },
        }
    }

    /// Flies `prof` and simulates it ([`crate::check::evaluate_states`]).
    pub fn run(&self, prof: &SpeedProfile) -> Result<Candidate, OptimizeError> {
        self.run_in(&mut CheckWorkspace::new(), prof)
    }

    /// [`Self::run`] in the buffers of `ws` (the same candidate whatever `ws` held): a
    /// caller that evaluates many candidates hands each one it is done with back to `ws`
    /// ([`CheckWorkspace::recycle`]) instead of allocating the next one's columns.
    pub fn run_in(
        &self,
        ws: &mut CheckWorkspace,
        prof: &SpeedProfile,
    ) -> Result<Candidate, OptimizeError> {
        let flight = self.path.fly(prof, self.mission.dt_s, self.smoothing_s)?;
        let result = evaluate_states_in(
            ws,
            self.mission,
            self.vehicle,
            &CheckOptions::default(),
            &flight.states,
            flight.duration_s,
        )?;
        Ok(Candidate {
            profile: prof.clone(),
            flight,
            result,
        })
    }

    /// Shaft power of steady flight along unit direction `dir` at ground speed `v`
    /// (the rotor model's level-flight power at the airspeed, plus the climb power
    /// m g v_z), W; floored at a fifth of the hover power.
    pub(super) fn power_w(&self, v: f64, dir: [f64; 3]) -> f64 {
        let env = &self.mission.environment;
        let w = env.wind_m_s;
        let air = [v * dir[0] - w[0], v * dir[1] - w[1], v * dir[2] - w[2]];
        let va = (air[0] * air[0] + air[1] * air[1] + air[2] * air[2]).sqrt();
        let level = |va: f64| {
            self.vehicle
                .rotor
                .level_flight_power_w(self.mass_kg, self.cd_area_m2, env.rho_kg_m3, va, 4)
                .unwrap_or(f64::NAN)
        };
        let p = level(va) + self.mass_kg * GRAVITY_M_S2 * v * dir[2];
        p.max(0.2 * level(0.0))
    }

    /// The SCP's view of a simulated candidate: charge, feasibility, and per interval
    /// the mean simulated battery current, its slope ∂I/∂b from the power curve
    /// (`I · (∂P/∂b)/P`, the electrical efficiency and voltage held at their simulated
    /// values) and the lowest terminal voltage.
    pub fn charge_eval(&self, c: &Candidate) -> ChargeEval {
        let n_int = c.profile.s_m.len() - 1;
        let tr = &c.result.trace;
        let mut sum = vec![0.0; n_int];
        let mut cnt = vec![0usize; n_int];
        let mut vmin = vec![f64::INFINITY; n_int];
        for k in 0..tr.len() {
            let row = tr.input_row[k];
            if let Some(Some(j)) = c.flight.interval.get(row) {
                sum[*j] += tr.i_b[k];
                cnt[*j] += 1;
                vmin[*j] = vmin[*j].min(tr.v_b[k]);
            }
        }
        // Intervals without a sample (finer than v·Δt) take the previous interval's
        // value (the first one's for a leading gap).
        let fill = |x: &mut [f64], have: &dyn Fn(usize) -> bool, dflt: f64| {
            let first = (0..x.len()).find(|&j| have(j));
            let mut lastv = first.map_or(dflt, |j| x[j]);
            for (j, xj) in x.iter_mut().enumerate() {
                if have(j) {
                    lastv = *xj;
                } else {
                    *xj = lastv;
                }
            }
        };
        let mut cur: Vec<f64> = (0..n_int)
            .map(|j| {
                if cnt[j] > 0 {
                    sum[j] / cnt[j] as f64
                } else {
                    f64::NAN
                }
            })
            .collect();
        let s = &c.result.summary;
        fill(&mut cur, &|j| cnt[j] > 0, s.i_b_mean_a);
        fill(&mut vmin, &|j| cnt[j] > 0, s.v_b_min_v);
        let vbar = c.profile.interval_speeds_mps();
        let grid = self.path.grid();
        let di: Vec<f64> = (0..n_int)
            .map(|j| {
                let dir = grid.tangent[j];
                let v = vbar[j].max(0.05);
                let h = 1e-3 * v.max(0.1);
                let p = self.power_w(v, dir);
                let dp_dv = (self.power_w(v + h, dir) - self.power_w(v - h, dir)) / (2.0 * h);
                let r = cur[j] * dp_dv / (2.0 * v) / p;
                if r.is_finite() {
                    r
                } else {
                    0.0
                }
            })
            .collect();
        let violation = c
            .result
            .constraints
            .iter()
            .filter(|x| !x.satisfied)
            .map(|x| (-x.margin).max(0.0) / x.limit.abs().max(1e-3))
            .sum::<f64>()
            + if c.result.feasible { 0.0 } else { 1e-9 };
        ChargeEval {
            charge_ah: s.charge_ah,
            feasible: c.result.feasible,
            v_b_min_v: s.v_b_min_v,
            interval_current_a: cur,
            interval_dcurrent_db: di,
            interval_v_b_min_v: vmin,
            violation,
        }
    }
}

pub(super) fn better(a: &Candidate, b: &Candidate, sim: &Simulator<'_>) -> bool {
    match (a.result.feasible, b.result.feasible) {
        (true, false) => true,
        (false, true) => false,
        (true, true) => a.result.summary.charge_ah < b.result.summary.charge_ah,
        (false, false) => sim.charge_eval(a).violation < sim.charge_eval(b).violation,
    }
}
