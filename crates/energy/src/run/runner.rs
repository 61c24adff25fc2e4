//! A run fed its rows in pieces: [`Runner`] and its per-kind streams.

use super::*;

/// A run whose input rows arrive in pieces, in order ([`Runner::feed`]), e.g. while
/// they are still being computed: the same steps, stop conditions, observer calls and
/// summary as one [`run`] over all the rows (bit for bit, however they are split), and
/// the same refusals. The run may end before the last row (cut-off, collapse, floor):
/// later rows are then checked and ignored. A fed run cannot repeat its inputs, and
/// takes no per-step auxiliary currents (the vehicle's constant I_P + I_FCS).
pub struct Runner<'a, O: Observer> {
    pub(super) feed: Box<dyn Feed<O> + Send + 'a>,
    pub(super) obs: O,
    pub(super) rotors: usize,
    pub(super) rows: usize,
    pub(super) fed: usize,
}

impl<O: Observer> std::fmt::Debug for Runner<'_, O> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("rotors", &self.rotors)
            .field("rows", &self.rows)
            .field("fed", &self.fed)
            .finish_non_exhaustive()
    }
}

impl<'a, O: Observer> Runner<'a, O> {
    /// A run of `pt` over `rows` input rows of `rotors` rotors with step `dt_s`, under
    /// `opts`, seen by `obs`. Refuses what [`RotorInputs::new`] and [`run`] refuse of
    /// these (Δt, no rows, rotor count, options), and `opts.repeat`.
    pub fn new(
        pt: &'a Powertrain,
        dt_s: f64,
        rotors: usize,
        rows: usize,
        opts: &'a RunOptions,
        obs: O,
    ) -> Result<Self, InputError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(InputError::BadTimeStep(dt_s));
        }
        if rotors == 0 || rows == 0 {
            return Err(InputError::Empty);
        }
        if rotors != pt.rotors {
            return Err(InputError::RotorCount {
                expected: pt.rotors,
                found: rotors,
            });
        }
        opts.check()?;
        if opts.repeat {
            return Err(InputError::Option {
                field: "repeat",
                reason: "a run fed in pieces cannot repeat its inputs".to_owned(),
            });
        }
        struct Make<'a, O, const N: usize> {
            pt: &'a Powertrain,
            dt: f64,
            rows: usize,
            opts: &'a RunOptions,
            obs: std::marker::PhantomData<fn(&mut O)>,
        }
        impl<'a, O: Observer, const N: usize> WithPack<'a> for Make<'a, O, N> {
            type Out = Box<dyn Feed<O> + Send + 'a>;
            fn call<P: Pack + 'a>(self, pack: P) -> Self::Out {
                Box::new(Stream::<P, N> {
                    lane: Lane::new(self.pt, self.dt, self.rows, self.opts, pack),
                    carry_om: Vec::with_capacity(BLOCK * self.pt.rotors),
                    carry_tq: Vec::with_capacity(BLOCK * self.pt.rotors),
                    summary: None,
                })
            }
        }
        fn make<'a, O: Observer, const N: usize>(
            pt: &'a Powertrain,
            dt: f64,
            rows: usize,
            opts: &'a RunOptions,
        ) -> Box<dyn Feed<O> + Send + 'a> {
            with_pack(
                pt,
                opts.model,
                Make::<O, N> {
                    pt,
                    dt,
                    rows,
                    opts,
                    obs: std::marker::PhantomData,
                },
            )
        }
        let feed = match rotors {
            4 => make::<O, 4>(pt, dt_s, rows, opts),
            6 => make::<O, 6>(pt, dt_s, rows, opts),
            8 => make::<O, 8>(pt, dt_s, rows, opts),
            _ => make::<O, 0>(pt, dt_s, rows, opts),
        };
        Ok(Self {
            feed,
            obs,
            rotors,
            rows,
            fed: 0,
        })
    }

    /// The next rows (row-major speeds [rad/s] and torques [N·m], the same number of
    /// rows in each), stepped at once. Refuses, as [`RotorInputs::new`] would name them,
    /// values that are not finite and ≥ 0 (the step counted from the run's first row),
    /// lengths that do not make whole rows, and rows beyond the announced number; a
    /// refused piece is not stepped.
    pub fn feed(&mut self, omega_rad_s: &[f64], torque_nm: &[f64]) -> Result<(), InputError> {
        let r = self.rotors;
        let m = whole_rows(omega_rad_s, torque_nm, r)?;
        if self.fed + m > self.rows {
            return Err(InputError::Length {
                what: "rotor speeds",
                expected: self.rows * r,
                found: (self.fed + m) * r,
            });
        }
        if !(all_finite_non_negative(omega_rad_s) && all_finite_non_negative(torque_nm)) {
            if let Some(e) = first_bad_value(omega_rad_s, torque_nm, r, self.fed) {
                return Err(e);
            }
        }
        let rows = Rows {
            base: self.fed,
            rotors: r,
            om: omega_rad_s,
            tq: torque_nm,
            aux: None,
        };
        self.fed += m;
        if m > 0 {
            self.feed.feed(rows, &mut self.obs);
        }
        Ok(())
    }

    /// Rows fed so far.
    pub fn fed(&self) -> usize {
        self.fed
    }

    /// Whether the run has ended (its summary is known).
    pub fn ended(&self) -> bool {
        self.feed.summary().is_some()
    }

    /// The summary and the observer, once every announced row has been fed (what
    /// [`run`] returns for these rows); before that, the rows missing as a
    /// [`InputError::Length`].
    pub fn finish(self) -> Result<(RunSummary, O), InputError> {
        match self.feed.summary() {
            Some(s) if self.fed == self.rows => Ok((s, self.obs)),
            _ => Err(InputError::Length {
                what: "rotor speeds",
                expected: self.rows * self.rotors,
                found: self.fed * self.rotors,
            }),
        }
    }
}

/// A [`Runner`]'s run loop for one pack type and rotor count.
pub(super) trait Feed<O> {
    /// Steps the rows `rows` (checked, the next ones in order).
    fn feed(&mut self, rows: Rows<'_>, obs: &mut O);
    /// The summary once the run has ended.
    fn summary(&self) -> Option<RunSummary>;
}

/// The state of a [`Runner`]: the lane, and a copy of the rows of the 32-step block in
/// progress when a piece ends inside it (its flush sums the block's rows in one flat
/// pass, as [`run`] does, so they must be contiguous).
pub(super) struct Stream<'a, P, const N: usize> {
    pub(super) lane: Lane<'a, P>,
    pub(super) carry_om: Vec<f64>,
    pub(super) carry_tq: Vec<f64>,
    pub(super) summary: Option<RunSummary>,
}

impl<P: Pack, const N: usize> Stream<'_, P, N> {
    /// Steps rows `inputs.base + from..inputs.base + to` with `inputs`; `true` when the
    /// run ended (its summary is then stored).
    #[inline(always)]
    pub(super) fn steps<O: Observer>(&mut self, inputs: &Rows<'_>, to: usize, obs: &mut O) -> bool {
        let mut branches = [Branch::default(); MAX_ROTORS];
        let mut cur = self.lane.cur;
        let end_row = inputs.base + to;
        let mut end = None;
        while cur.row < end_row {
            if let Some(e) = self.lane.step::<O, N>(&mut cur, inputs, obs, &mut branches) {
                end = Some(e);
                break;
            }
        }
        self.lane.cur = cur;
        match end {
            Some(e) => {
                self.summary = Some(self.lane.finish::<N, O>(e, inputs, obs));
                true
            }
            None => false,
        }
    }
}

impl<P: Pack, const N: usize, O: Observer> Feed<O> for Stream<'_, P, N> {
    fn feed(&mut self, rows: Rows<'_>, obs: &mut O) {
        if self.summary.is_some() {
            return;
        }
        let r = rows.rotors;
        let m = rows.om.len() / r;
        let mut carry_om = std::mem::take(&mut self.carry_om);
        let mut carry_tq = std::mem::take(&mut self.carry_tq);
        let mut from = 0;
        if !carry_om.is_empty() {
            // The block in progress began in an earlier piece: complete it from one
            // contiguous copy of its rows.
            let held = carry_om.len() / r;
            let take = (BLOCK - held).min(m);
            carry_om.extend_from_slice(&rows.om[..take * r]);
            carry_tq.extend_from_slice(&rows.tq[..take * r]);
            let joined = Rows {
                base: rows.base - held,
                rotors: r,
                om: &carry_om,
                tq: &carry_tq,
                aux: None,
            };
            let ended = self.steps(&joined, held + take, obs);
            if ended || held + take < BLOCK {
                self.carry_om = carry_om;
                self.carry_tq = carry_tq;
                return;
            }
            carry_om.clear();
            carry_tq.clear();
            from = take;
        }
        debug_assert!(self.lane.cur.row == rows.base + from);
        if self.steps(&rows, m, obs) {
            self.carry_om = carry_om;
            self.carry_tq = carry_tq;
            return;
        }
        // Keep the rows of the block in progress for the next piece.
        let n = self.lane.acc.n;
        carry_om.extend_from_slice(&rows.om[(m - n) * r..]);
        carry_tq.extend_from_slice(&rows.tq[(m - n) * r..]);
        self.carry_om = carry_om;
        self.carry_tq = carry_tq;
    }

    fn summary(&self) -> Option<RunSummary> {
        self.summary
    }
}
