//! Stage 3 of the check: the per-sample chain — flatness (steps 3), mixer (4), the rotor
//! airspeeds (5) and the momentum-theory rotors (6) — over the flight in parallel chunks
//! that each make their own yaw ([`run`]); each finished chunk's rotor rows are handed to
//! the electrical run ([`FedRun`]) while the other chunks go on.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

use rayon::prelude::*;
use sortie_energy::RowCheck;

use super::electrical::FedRun;
use super::states::{same_dynamics, write_series, SeriesCols, YawGen};
use super::verdict::Samples;
use super::{CheckError, CHUNK};
use crate::mission::Mission;
use sortie_dynamics::flatness::{
    check_airframe_env, flat_core, v3, Airframe, Environment, FlatCore, FlatState, FlatnessError,
    Vec3,
};
use sortie_dynamics::lanes::{flat_core_x4, YawTrig, L};
use sortie_dynamics::mixer::Mixer;
use sortie_dynamics::rotor::{RotorKernel, RotorModel};
use sortie_trajectory::State;

/// The flatness, mixer and rotor chain for one sample.
pub(super) struct Chain {
    airframe: Airframe,
    env: Environment,
    mixer: Mixer,
    rotor: RotorKernel,
    hubs: [[f64; 2]; 4],
}

impl Chain {
    /// The chain of `airframe` (mass = vehicle + payload) in `env`, with the vehicle's
    /// `mixer` and `rotor` at air density `rho`.
    pub(super) fn new(
        airframe: Airframe,
        env: Environment,
        mixer: Mixer,
        rotor: &RotorModel,
        rho: f64,
    ) -> Result<Self, CheckError> {
        check_airframe_env(&airframe, &env).map_err(|e| CheckError::Model {
            t_s: 0.0,
            reason: e.to_string(),
        })?;
        let hubs = std::array::from_fn(|i| mixer.rotors()[i].position_m);
        Ok(Self {
            airframe,
            env,
            mixer,
            rotor: RotorKernel::new(rotor, rho).map_err(|e| CheckError::Model {
                t_s: 0.0,
                reason: e.to_string(),
            })?,
            hubs,
        })
    }
}

/// Start of the next induced-velocity solve of one rotor: the previous two samples'
/// v_i, extrapolated linearly (the solve converges to the same root from any start).
#[derive(Debug, Clone, Copy, Default)]
struct Warm {
    last: f64,
    before: f64,
    /// How many of `last`, `before` are set (0, 1 or 2).
    seen: u8,
}

impl Warm {
    #[inline]
    fn guess(&self) -> Option<f64> {
        match self.seen {
            0 => None,
            1 => Some(self.last),
            _ => Some(2.0 * self.last - self.before),
        }
    }
    #[inline]
    fn push(&mut self, v: f64) {
        self.before = self.last;
        self.last = v;
        self.seen = (self.seen + 1).min(2);
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct SampleOut {
    tilt_deg: f64,
    thrust_n: f64,
    rotor_thrust_n: [f64; 4],
    omega: [f64; 4],
    torque: [f64; 4],
    attitude_ok: bool,
}

impl Chain {
    fn sample(
        &self,
        t_s: f64,
        st: &State,
        yaw: [f64; 3],
        warm: &mut [Warm; 4],
    ) -> Result<SampleOut, CheckError> {
        let fs = FlatState {
            pos_m: st.p,
            vel_m_s: st.v,
            acc_m_s2: st.a,
            jerk_m_s3: st.j,
            snap_m_s4: st.s,
            yaw_rad: yaw[0],
            yaw_rate_rad_s: yaw[1],
            yaw_acc_rad_s2: yaw[2],
        };
        let model_err = |reason: String| CheckError::Model { t_s, reason };
        let finite = |v: Vec3| v.iter().all(|x| x.is_finite());
        let all_finite = finite(st.v)
            && finite(st.a)
            && finite(st.j)
            && finite(st.s)
            && yaw.iter().all(|x| x.is_finite());
        if !all_finite {
            return Err(model_err(FlatnessError::NonFinite.to_string()));
        }
        let out = match flat_core(&fs, &self.airframe, &self.env) {
            Ok(o) => o,
            Err(FlatnessError::FreeFall { thrust_n }) => {
                // No attitude can produce this acceleration: an infeasible wrench.
                return Ok(SampleOut {
                    tilt_deg: 0.0,
                    thrust_n,
                    rotor_thrust_n: [0.25 * thrust_n.min(0.0); 4],
                    attitude_ok: false,
                    ..SampleOut::default()
                });
            }
            Err(FlatnessError::HeadingSingular { .. }) => {
                return Ok(SampleOut {
                    tilt_deg: 90.0,
                    attitude_ok: false,
                    ..SampleOut::default()
                });
            }
            Err(e) => return Err(model_err(e.to_string())),
        };
        let v_air = v3::sub(st.v, self.env.wind_m_s);
        let u_body = v3::mat_t_vec(&out.rotation, v_air);
        let thrusts = self
            .mixer
            .allocate_in_air(out.thrust_n, out.torque_nm, u_body);
        let w = out.body_rates_rad_s;
        let mut o = SampleOut {
            tilt_deg: out.rotation[2][2].clamp(-1.0, 1.0).acos().to_degrees(),
            thrust_n: out.thrust_n,
            rotor_thrust_n: thrusts,
            attitude_ok: true,
            ..SampleOut::default()
        };
        for (i, (hub, &t_i)) in self.hubs.iter().zip(&thrusts).enumerate() {
            let r = [hub[0], hub[1], 0.0];
            let u = v3::add(u_body, v3::cross(w, r));
            let v_par = (u[0] * u[0] + u[1] * u[1]).sqrt();
            if !(u[2].is_finite() && v_par.is_finite() && t_i.is_finite()) {
                return Err(model_err(format!(
                    "rotor {}: non-finite thrust or airspeed",
                    i + 1
                )));
            }
            let (omega, torque, v_i) =
                self.rotor
                    .omega_torque_induced(t_i.max(0.0), u[2], v_par, warm[i].guess());
            warm[i].push(v_i);
            o.omega[i] = omega;
            o.torque[i] = torque;
        }
        Ok(o)
    }
}

/// One task's share of the chain's output columns (samples `k0..k0 + len`):
/// [`Chain::chunk`] overwrites every element (or fails).
struct ChainCols<'a> {
    tilt: &'a mut [f64],
    thrust: &'a mut [f64],
    rotor_thrust: &'a mut [[f64; 4]],
    omega: &'a mut [[f64; 4]],
    torque: &'a mut [[f64; 4]],
    attitude_ok: &'a mut [bool],
    /// Ω and Q again, row-major (the energy model's inputs).
    omega_rows: &'a mut [f64],
    torque_rows: &'a mut [f64],
    /// The energy model's value test of the rows written so far
    /// ([`RotorInputs::from_rows_checked`]), made here in parallel instead of in a
    /// serial pass before the run.
    rows_check: RowCheck,
}

impl ChainCols<'_> {
    #[inline(always)]
    fn put(&mut self, i: usize, o: &SampleOut) {
        self.tilt[i] = o.tilt_deg;
        self.thrust[i] = o.thrust_n;
        self.rotor_thrust[i] = o.rotor_thrust_n;
        self.omega[i] = o.omega;
        self.torque[i] = o.torque;
        self.attitude_ok[i] = o.attitude_ok;
        for r in 0..4 {
            self.omega_rows[4 * i + r] = o.omega[r];
            self.torque_rows[4 * i + r] = o.torque[r];
        }
        for r in 0..4 {
            self.rows_check.see(o.omega[r]);
        }
        for r in 0..4 {
            self.rows_check.see(o.torque[r]);
        }
    }
}

impl Chain {
    /// Steps 4–6 of [`Self::sample`] after the flatness map `out` (already known to be
    /// regular for `st`), with the four rotor solves on lanes
    /// ([`RotorKernel::omega_torque_induced_x4`]): the same operations as the scalar
    /// loop, so the same output bit for bit.
    #[inline(always)]
    fn finish(
        &self,
        t_s: f64,
        st: &State,
        out: &FlatCore,
        warm: &mut [Warm; 4],
    ) -> Result<SampleOut, CheckError> {
        let v_air = v3::sub(st.v, self.env.wind_m_s);
        let u_body = v3::mat_t_vec(&out.rotation, v_air);
        let thrusts = self
            .mixer
            .allocate_in_air(out.thrust_n, out.torque_nm, u_body);
        let w = out.body_rates_rad_s;
        let mut v_perp = [0.0; 4];
        let mut v_par = [0.0; 4];
        for (i, hub) in self.hubs.iter().enumerate() {
            let r = [hub[0], hub[1], 0.0];
            let u = v3::add(u_body, v3::cross(w, r));
            v_perp[i] = u[2];
            v_par[i] = (u[0] * u[0] + u[1] * u[1]).sqrt();
        }
        for i in 0..4 {
            if !(v_perp[i].is_finite() && v_par[i].is_finite() && thrusts[i].is_finite()) {
                return Err(CheckError::Model {
                    t_s,
                    reason: format!("rotor {}: non-finite thrust or airspeed", i + 1),
                });
            }
        }
        let (omega, torque, v_i) = self.rotor.omega_torque_induced_x4(
            thrusts.map(|t| t.max(0.0)),
            v_perp,
            v_par,
            [
                warm[0].guess(),
                warm[1].guess(),
                warm[2].guess(),
                warm[3].guess(),
            ],
        );
        for (wm, &v) in warm.iter_mut().zip(&v_i) {
            wm.push(v);
        }
        Ok(SampleOut {
            tilt_deg: out.rotation[2][2].clamp(-1.0, 1.0).acos().to_degrees(),
            thrust_n: out.thrust_n,
            rotor_thrust_n: thrusts,
            omega,
            torque,
            attitude_ok: true,
        })
    }

    /// The chain for samples `k0..k0 + len` (one task's chunk), in order: a sample whose
    /// derivatives and yaw equal its predecessor's in the chunk reuses its output; the
    /// others go through the flatness map four at a time ([`flat_core_x4`]), then
    /// through [`Self::finish`] in sample order (the rotors' warm starts follow the
    /// samples); a sample the lanes cannot take goes through [`Self::sample`].
    fn chunk(
        &self,
        states: &[State],
        yaw0: YawGen,
        k0: usize,
        dt: f64,
        cols: ChainCols<'_>,
    ) -> Result<RowCheck, CheckError> {
        #[cfg(target_arch = "x86_64")]
        {
            if sortie_simd::avx() {
                // SAFETY: the CPU has AVX, checked just above.
                return unsafe { self.chunk_avx(states, yaw0, k0, dt, cols) };
            }
        }
        self.chunk_lanes(states, yaw0, k0, dt, cols)
    }

    /// [`Self::chunk_lanes`] compiled with AVX enabled (4-lane packed arithmetic; no
    /// FMA, so the same results as without).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn chunk_avx(
        &self,
        states: &[State],
        yaw0: YawGen,
        k0: usize,
        dt: f64,
        cols: ChainCols<'_>,
    ) -> Result<RowCheck, CheckError> {
        self.chunk_lanes(states, yaw0, k0, dt, cols)
    }

    #[inline(always)]
    fn chunk_lanes(
        &self,
        states: &[State],
        yaw0: YawGen,
        k0: usize,
        dt: f64,
        mut cols: ChainCols<'_>,
    ) -> Result<RowCheck, CheckError> {
        let len = cols.tilt.len();
        /// Samples per block: the flatness of a block's new samples is evaluated
        /// first (four at a time), then the block's outputs in order.
        const B: usize = 64;
        let flat = |k: usize, yaw: [f64; 3]| FlatState {
            pos_m: states[k].p,
            vel_m_s: states[k].v,
            acc_m_s2: states[k].a,
            jerk_m_s3: states[k].j,
            snap_m_s4: states[k].s,
            yaw_rad: yaw[0],
            yaw_rate_rad_s: yaw[1],
            yaw_acc_rad_s2: yaw[2],
        };
        let mut yaw_gen = yaw0;
        let mut yaw_prev = [0.0; 3];
        let mut last = SampleOut::default();
        // Induced velocities of the chunk's previous sample: the start of the next
        // solve (same root to 1e-13; chunks are fixed, so results do not depend on
        // the number of threads).
        let mut warm = [Warm::default(); 4];
        // sin/cos of the last yaw (most samples repeat it).
        let mut trig = YawTrig::default();
        let end = k0 + len;
        let mut k = k0;
        while k < end {
            let stop = (k + B).min(end);
            let mut idx = [0usize; B];
            let mut yaws = [[0.0; 3]; B];
            let mut nn = 0;
            for j in k..stop {
                let yaw = yaw_gen.next(&states[j]);
                if j == k0 || !(same_dynamics(&states[j - 1], &states[j]) && yaw_prev == yaw) {
                    idx[nn] = j;
                    yaws[nn] = yaw;
                    nn += 1;
                }
                yaw_prev = yaw;
            }
            let mut cores: [Option<FlatCore>; B] = [None; B];
            for g in (0..nn).step_by(L) {
                let at = |l: usize| {
                    let i = (g + l).min(nn - 1);
                    flat(idx[i], yaws[i])
                };
                let fs: [FlatState; L] = [at(0), at(1), at(2), at(3)];
                let r = flat_core_x4(&fs, &self.airframe, &self.env, &mut trig);
                for (l, c) in r.into_iter().enumerate() {
                    if g + l < nn {
                        cores[g + l] = c;
                    }
                }
            }
            let mut c = 0;
            for (j, st) in states.iter().enumerate().take(stop).skip(k) {
                let o = if c < nn && idx[c] == j {
                    let t_s = j as f64 * dt;
                    let o = match &cores[c] {
                        Some(core) => self.finish(t_s, st, core, &mut warm)?,
                        None => self.sample(t_s, st, yaws[c], &mut warm)?,
                    };
                    c += 1;
                    o
                } else {
                    // Same inputs as the previous sample (j > k0 here).
                    last
                };
                cols.put(j - k0, &o);
                last = o;
            }
            k = stop;
        }
        Ok(cols.rows_check)
    }
}

/// The energy model's inputs as the chain writes them: Ω and Q row-major, 4 per sample.
pub(super) struct Rows<'c> {
    /// Ω [rad/s].
    pub(super) omega: &'c mut [f64],
    /// Q [N·m].
    pub(super) torque: &'c mut [f64],
}

/// Everything one chunk (samples `k0..k0 + len`) writes: its share of the samples'
/// columns, of the series of the states and of the rows.
struct ChunkCols<'c> {
    chain: ChainCols<'c>,
    series: SeriesCols<'c>,
}

/// Splits the columns into the chunks' shares, in order.
fn split<'c>(samples: &'c mut Samples, rows: Rows<'c>) -> Vec<Mutex<Option<ChunkCols<'c>>>> {
    let Samples {
        t_s,
        position_m,
        speed_mps,
        accel_mps2,
        tilt_deg,
        thrust_n,
        rotor_thrust_n,
        omega_rad_s,
        torque_nm,
        attitude_ok,
    } = samples;
    let mut cols = (
        tilt_deg.chunks_mut(CHUNK),
        thrust_n.chunks_mut(CHUNK),
        rotor_thrust_n.chunks_mut(CHUNK),
        omega_rad_s.chunks_mut(CHUNK),
        torque_nm.chunks_mut(CHUNK),
        attitude_ok.chunks_mut(CHUNK),
        rows.omega.chunks_mut(4 * CHUNK),
        rows.torque.chunks_mut(4 * CHUNK),
    );
    let mut series = (
        t_s.chunks_mut(CHUNK),
        position_m.chunks_mut(CHUNK),
        speed_mps.chunks_mut(CHUNK),
        accel_mps2.chunks_mut(CHUNK),
    );
    let mut out = Vec::new();
    while let (
        (Some(tilt), Some(thrust), Some(rotor_thrust), Some(omega), Some(torque)),
        (Some(attitude_ok), Some(omega_rows), Some(torque_rows)),
        (Some(t_s), Some(position_m), Some(speed_mps), Some(accel_mps2)),
    ) = (
        (
            cols.0.next(),
            cols.1.next(),
            cols.2.next(),
            cols.3.next(),
            cols.4.next(),
        ),
        (cols.5.next(), cols.6.next(), cols.7.next()),
        (
            series.0.next(),
            series.1.next(),
            series.2.next(),
            series.3.next(),
        ),
    ) {
        out.push(Mutex::new(Some(ChunkCols {
            chain: ChainCols {
                tilt,
                thrust,
                rotor_thrust,
                omega,
                torque,
                attitude_ok,
                omega_rows,
                torque_rows,
                rows_check: RowCheck::default(),
            },
            series: SeriesCols {
                t_s,
                position_m,
                speed_mps,
                accel_mps2,
            },
        })));
    }
    out
}

/// Runs the chain over `states` (t_k = k·`dt`) into `samples` (every column already of
/// the flight's length) and `rows` (4 per sample), in parallel: the workers claim fixed
/// chunks of [`CHUNK`] samples in order; each writes its chunk's columns, the series of
/// its states (while they are in cache) and its rows, and hands the rows to `fed`.
/// Returns the energy model's value test of all rows, or the first failing sample's
/// error (chunks are combined in order, whatever the scheduling).
pub(super) fn run<'c>(
    chain: &Chain,
    mission: &Mission,
    states: &[State],
    dt: f64,
    samples: &'c mut Samples,
    rows: Rows<'c>,
    fed: &FedRun<'_, '_, 'c>,
) -> Result<RowCheck, CheckError> {
    let work = split(samples, rows);
    let chunks = work.len();
    let results: Vec<OnceLock<Result<RowCheck, CheckError>>> =
        (0..chunks).map(|_| OnceLock::new()).collect();
    let claim = AtomicUsize::new(0);
    let workers = rayon::current_num_threads().min(chunks).max(1);
    (0..workers).into_par_iter().for_each(|_| loop {
        let c = claim.fetch_add(1, Ordering::Relaxed);
        if c >= chunks {
            break;
        }
        let taken = work[c].lock().map(|mut w| w.take()).ok().flatten();
        let Some(ChunkCols {
            chain: cols,
            series,
        }) = taken
        else {
            continue;
        };
        let k0 = c * CHUNK;
        let yaw0 = YawGen::starting_at(mission, states, k0);
        let ChainCols {
            tilt,
            thrust,
            rotor_thrust,
            omega,
            torque,
            attitude_ok,
            omega_rows,
            torque_rows,
            rows_check,
        } = cols;
        // The rows are lent to the chain, then shared with the run.
        let cols = ChainCols {
            tilt,
            thrust,
            rotor_thrust,
            omega,
            torque,
            attitude_ok,
            omega_rows: &mut *omega_rows,
            torque_rows: &mut *torque_rows,
            rows_check,
        };
        let r = chain.chunk(states, yaw0, k0, dt, cols);
        write_series(states, k0, dt, series);
        if r.is_ok() {
            // The chunk wrote every row of its share; the run may read them now.
            fed.chunk_done(c, omega_rows, torque_rows);
        }
        let _ = results[c].set(r);
    });
    results
        .into_iter()
        .map(|r| {
            r.into_inner().unwrap_or_else(|| {
                Err(CheckError::Model {
                    t_s: 0.0,
                    reason: "a chunk of the chain was not evaluated".to_owned(),
                })
            })
        })
        .try_fold(RowCheck::default(), |acc, r| r.map(|c| acc.and(c)))
}
