//! The pack kinds a run loop is compiled for ([`Pack`]) and the loop over all rows
//! (`run_n`).

use super::*;

/// How the pack advances in a run loop: the battery model, and for the Thévenin model
/// the OCV curve already matched to its kind, so that the loop is compiled once per
/// kind with no per-step dispatch.
pub(super) trait Pack: Copy + Send {
    /// Thévenin (chemical energy Σ V_OC·I_B and the RC terms) or constant voltage.
    const THEVENIN: bool;
    /// Advances the state by one step under `i_b` (eq. 1–4, or eq. 1 alone).
    fn advance(&self, st: &mut BatteryState, d: &Discrete, i_b: f64);
}

/// The constant-voltage baseline.
#[derive(Clone, Copy)]
pub(super) struct ConstantPack;

impl Pack for ConstantPack {
    const THEVENIN: bool = false;
    #[inline(always)]
    fn advance(&self, st: &mut BatteryState, d: &Discrete, i_b: f64) {
        st.advance_constant(d, i_b);
    }
}

/// The Thévenin pack with its OCV as a function of SoC (clamping to [0, 1] included).
#[derive(Clone, Copy)]
pub(super) struct TheveninPack<F>(pub(super) F);

impl<F: Fn(f64) -> f64 + Copy + Send> Pack for TheveninPack<F> {
    const THEVENIN: bool = true;
    #[inline(always)]
    fn advance(&self, st: &mut BatteryState, d: &Discrete, i_b: f64) {
        st.advance_thevenin_with(d, self.0, i_b);
    }
}

/// Something to do with a [`Pack`] of whatever type the vehicle and model call for.
pub(super) trait WithPack<'p> {
    type Out;
    fn call<P: Pack + 'p>(self, pack: P) -> Self::Out;
}

/// Calls `f` with the pack of `pt` under `model`. The OCV closures give the same values
/// as [`crate::Ocv::eval`].
#[inline(always)]
pub(super) fn with_pack<'p, W: WithPack<'p>>(
    pt: &'p Powertrain,
    model: BatteryModel,
    f: W,
) -> W::Out {
    match model {
        BatteryModel::Constant => f.call(ConstantPack),
        BatteryModel::Thevenin => match pt.battery.ocv.kernel() {
            Kernel::Grid(t) => {
                let m = t.grid_m();
                f.call(TheveninPack(move |s: f64| t.eval_grid(unit(s) * m - 0.5)))
            }
            Kernel::Search(t) => f.call(TheveninPack(move |s: f64| t.eval_search(unit(s)))),
            Kernel::Poly8(p) => f.call(TheveninPack(move |s: f64| estrin8(&p, unit(s)))),
            Kernel::Poly(c) => f.call(TheveninPack(move |s: f64| horner(c, unit(s)))),
        },
    }
}

/// The run loop for `N` rotors (`N = 0`: any number).
pub(super) fn run_n<O: Observer, const N: usize>(
    pt: &Powertrain,
    inputs: &RotorInputs,
    opts: &RunOptions,
    obs: &mut O,
) -> RunSummary {
    struct Single<'a, 'o, O, const N: usize> {
        pt: &'a Powertrain,
        inputs: &'a RotorInputs,
        opts: &'a RunOptions,
        obs: &'o mut O,
    }
    impl<'p, O: Observer, const N: usize> WithPack<'p> for Single<'_, '_, O, N> {
        type Out = RunSummary;
        #[inline(always)]
        fn call<P: Pack + 'p>(self, pack: P) -> RunSummary {
            let inputs = self.inputs;
            let mut lane = Lane::new(self.pt, inputs.dt_s(), inputs.len(), self.opts, pack);
            let rows = Rows::of(inputs);
            let mut branches = [Branch::default(); MAX_ROTORS];
            let mut cur = lane.cur;
            let end = loop {
                if let Some(end) = lane.step::<O, N>(&mut cur, &rows, self.obs, &mut branches) {
                    break end;
                }
            };
            lane.cur = cur;
            lane.finish::<N, O>(end, &rows, self.obs)
        }
    }
    with_pack(
        pt,
        opts.model,
        Single::<O, N> {
            pt,
            inputs,
            opts,
            obs,
        },
    )
}
