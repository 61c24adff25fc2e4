//! The flatness map of [`crate::flatness`] on four samples at once, for the per-sample
//! chain of `sortie_planner::check`: the samples are gathered into [`F4`] lanes and go through
//! the one generic map, [`flat_core_lanes`] (compiled for AVX where `sortie_planner::check`
//! runs its chain under an AVX target feature), so each lane's result is bit-for-bit
//! the scalar [`flat_core`](crate::flatness) one. A lane whose sample leaves the regular
//! case (non-finite inputs, free fall, singular heading) is reported as `None` and the
//! caller evaluates that sample with the scalar path, which produces its outcome or
//! error.
//!
//! The rotor side of the chain is vectorised over the four rotors of one sample instead
//! ([`crate::rotor::RotorKernel::omega_torque_induced_x4`]): each rotor's induced-velocity
//! solve starts from that rotor's previous samples, a dependency along the samples.

use crate::flatness::{flat_core_lanes, Airframe, Environment, FlatCore, FlatLanes, FlatState};
use sortie_simd::{Lanes, F4};

/// Lanes.
pub const L: usize = 4;

/// sin ψ and cos ψ of the last yaw seen: consecutive samples mostly share their yaw
/// (a constant heading, or along a straight leg), and `sin_cos` is a library call. A
/// yaw with the same bits as the previous one gets the same values back, so the result
/// is that of `sin_cos` whatever the sequence.
#[derive(Clone, Copy, Debug)]
pub struct YawTrig {
    yaw_bits: u64,
    sin: f64,
    cos: f64,
}

impl Default for YawTrig {
    fn default() -> Self {
        // sin 0 = 0, cos 0 = 1 exactly.
        YawTrig {
            yaw_bits: 0.0_f64.to_bits(),
            sin: 0.0,
            cos: 1.0,
        }
    }
}

impl YawTrig {
    /// `yaw_rad.sin_cos()`, from the cache when `yaw_rad` is the previous yaw.
    #[inline(always)]
    pub fn sin_cos(&mut self, yaw_rad: f64) -> (f64, f64) {
        if yaw_rad.to_bits() != self.yaw_bits {
            (self.sin, self.cos) = yaw_rad.sin_cos();
            self.yaw_bits = yaw_rad.to_bits();
        }
        (self.sin, self.cos)
    }
}

/// The scalar `flat_core` on four flat states at once (airframe and density validated
/// by the caller): lane `l` is bit-for-bit `flat_core(&states[l], ..)` when that
/// returns `Ok`; `None` where a lane's inputs are not finite or the scalar map would
/// return an error (free fall, singular heading), to be evaluated by the scalar path.
#[inline(always)]
pub fn flat_core_x4(
    states: &[FlatState; L],
    airframe: &Airframe,
    env: &Environment,
    trig: &mut YawTrig,
) -> [Option<FlatCore>; L] {
    let finite = |s: &FlatState| {
        let mut finite =
            s.yaw_rad.is_finite() && s.yaw_rate_rad_s.is_finite() && s.yaw_acc_rad_s2.is_finite();
        for c in 0..3 {
            finite &= s.vel_m_s[c].is_finite()
                && s.acc_m_s2[c].is_finite()
                && s.jerk_m_s3[c].is_finite()
                && s.snap_m_s4[c].is_finite();
        }
        finite
    };
    let v = |f: fn(&FlatState) -> [f64; 3]| -> [F4; 3] {
        std::array::from_fn(|c| F4::from_fn(|l| f(&states[l])[c]))
    };
    let mut sin_yaw = [0.0; L];
    let mut cos_yaw = [0.0; L];
    for (l, s) in states.iter().enumerate() {
        (sin_yaw[l], cos_yaw[l]) = trig.sin_cos(s.yaw_rad);
    }
    let core = flat_core_lanes(
        &FlatLanes {
            vel_m_s: v(|s| s.vel_m_s),
            acc_m_s2: v(|s| s.acc_m_s2),
            jerk_m_s3: v(|s| s.jerk_m_s3),
            snap_m_s4: v(|s| s.snap_m_s4),
            sin_yaw: F4::new(sin_yaw),
            cos_yaw: F4::new(cos_yaw),
            yaw_rate_rad_s: F4::from_fn(|l| states[l].yaw_rate_rad_s),
            yaw_acc_rad_s2: F4::from_fn(|l| states[l].yaw_acc_rad_s2),
        },
        airframe,
        env,
    );
    std::array::from_fn(|l| (finite(&states[l]) && !core.irregular(l)).then(|| core.lane(l)))
}

#[cfg(test)]
mod tests {
    //! The lanes against the scalar `flat_core` on thousands of random flat states,
    //! bit for bit, for every drag model, plus the exceptional lanes.
    use super::*;
    use crate::flatness::{flat_core, DragModel, GRAVITY_M_S2};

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
        fn v3(&mut self, a: f64) -> [f64; 3] {
            [self.range(-a, a), self.range(-a, a), self.range(-a, a)]
        }
    }

    fn random_state(r: &mut Rng) -> FlatState {
        FlatState {
            pos_m: r.v3(100.0),
            vel_m_s: r.v3(15.0),
            acc_m_s2: r.v3(6.0),
            jerk_m_s3: r.v3(20.0),
            snap_m_s4: r.v3(80.0),
            yaw_rad: r.range(-4.0, 4.0),
            yaw_rate_rad_s: r.range(-2.0, 2.0),
            yaw_acc_rad_s2: r.range(-5.0, 5.0),
        }
    }

    fn assert_same(lane: &FlatCore, scalar: &FlatCore) {
        let mut a = vec![lane.thrust_n, lane.thrust_rate_n_s];
        let mut b = vec![scalar.thrust_n, scalar.thrust_rate_n_s];
        for (x, y) in [
            (lane.body_rates_rad_s, scalar.body_rates_rad_s),
            (lane.body_ang_acc_rad_s2, scalar.body_ang_acc_rad_s2),
            (lane.torque_nm, scalar.torque_nm),
        ]
        .into_iter()
        .chain(lane.rotation.into_iter().zip(scalar.rotation))
        {
            a.extend(x);
            b.extend(y);
        }
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.to_bits(), y.to_bits(), "lane {lane:?}\nscalar {scalar:?}");
        }
    }

    #[test]
    fn lanes_equal_scalar_flatness_for_every_drag_model() {
        let drags = [
            DragModel::None,
            DragModel::Quadratic { cd_area_m2: 0.04 },
            DragModel::Quadratic { cd_area_m2: 0.0 },
            DragModel::LinearRotorDrag {
                dx: 0.3,
                dy: 0.25,
                dz: 0.05,
            },
        ];
        let env = Environment {
            wind_m_s: [3.0, -1.5, 0.2],
            rho_kg_m3: 1.15,
        };
        let mut r = Rng(0x2545_f491_4f6c_dd1d);
        for drag in drags {
            let airframe = Airframe {
                mass_kg: 1.4,
                inertia_kg_m2: [0.012, 0.013, 0.022],
                drag,
            };
            let mut regular = 0;
            for i in 0..3000 {
                let mut st: [FlatState; L] = std::array::from_fn(|_| random_state(&mut r));
                // Hover-like and still-air lanes (‖u‖ = 0 for the quadratic drag).
                if i % 7 == 0 {
                    st[1].vel_m_s = env.wind_m_s;
                    st[2] = FlatState {
                        pos_m: st[2].pos_m,
                        ..FlatState::default()
                    };
                }
                let lanes = flat_core_x4(&st, &airframe, &env, &mut YawTrig::default());
                for l in 0..L {
                    match (lanes[l], flat_core(&st[l], &airframe, &env)) {
                        (Some(a), Ok(b)) => {
                            assert_same(&a, &b);
                            regular += 1;
                        }
                        (None, Err(_)) => {}
                        (a, b) => panic!("lane {a:?} vs scalar {b:?} for {:?}", st[l]),
                    }
                }
            }
            assert!(regular > 11_000, "{drag:?}: {regular}");
        }
    }

    #[test]
    fn exceptional_lanes_are_left_to_the_scalar_path() {
        let airframe = Airframe::neurobem(DragModel::None);
        let env = Environment::default();
        let hover = FlatState::default();
        // Free fall (a = −g e_z), a non-finite input, a thrust axis along the heading.
        let mut fall = hover;
        fall.acc_m_s2 = [0.0, 0.0, -GRAVITY_M_S2];
        let mut nan = hover;
        nan.jerk_m_s3[1] = f64::NAN;
        let mut sideways = hover;
        sideways.acc_m_s2 = [GRAVITY_M_S2 * 1e3, 0.0, -GRAVITY_M_S2];
        let out = flat_core_x4(
            &[hover, fall, nan, sideways],
            &airframe,
            &env,
            &mut YawTrig::default(),
        );
        assert!(out[0].is_some());
        assert!(out[1].is_none() && out[2].is_none() && out[3].is_none());
        assert!(flat_core(&fall, &airframe, &env).is_err());
        assert!(flat_core(&sideways, &airframe, &env).is_err());
        let h = out[0].expect("hover");
        assert!((h.thrust_n - airframe.mass_kg * GRAVITY_M_S2).abs() < 1e-12);
    }
}
