//! Per-rotor model from momentum theory (docs/planner.md#rotor-model; Leishman, *Principles of
//! Helicopter Aerodynamics*, ch. 2–5), calibrated to static propeller data.
//!
//! For a rotor of diameter D (radius R, disk area A = πR²) producing thrust T in air of
//! density ρ, with airspeed components relative to the disk V_⊥ (along the rotor axis,
//! positive *into* the disk, as in climb) and V_∥ (in the disk plane):
//!
//! - induced velocity, Glauert: `v_i = T / (2ρA √(V_∥² + (V_⊥ + v_i)²))`, hover value
//!   `v_h = √(T / (2ρA))`;
//! - rotor speed from the static thrust coefficient: `T = C_T ρ n² D⁴`,
//!   `Ω = 2π n = 2π √(T / (C_T ρ D⁴))`;
//! - power `P = κ(T) · T · (V_⊥ + v_i) + P_0`, profile power
//!   `P_0 = ρA (ΩR)³ σC_d0 / 8 · (1 + K μ²)`, μ = V_∥ / (ΩR), K = 4.6;
//! - shaft torque `Q = P / Ω`.
//!
//! κ(T) is the induced-power factor. Pure momentum theory has a constant κ; calibrated to
//! the APC static tables a constant κ leaves ≈ ±3.6 % power error (the tables' C_P/C_T^{3/2}
//! is not constant with rpm: Reynolds/Mach effects and a step near 16 000 rpm), so the
//! calibrated model uses
//! `κ(T) = κ₀ + κ₁ ℓ + κ₂ ℓ²`, ℓ = ln(T / T_ref) clamped to the calibration range.
//! See [`RotorModel::calibrate`].
//!
//! # Thrust in forward flight and climb (optional)
//! The static law `T = C_T ρ n² D⁴` ignores the airspeed. [`InflowThrust`] (all zero by
//! default) adds the linearized blade-element terms
//! `C_T = C_T0 + k_J·J + k_μ·μ²` with `J = V_in/(nD)` and `μ = V_∥/(ΩR)`, V_in the change
//! of the total inflow through the disk from hover (`V_⊥ + v_i − v_h` with the Glauert
//! v_i, or `V_⊥` alone). Blade-element theory, `C_T ∝ θ(1/3 + μ²/2) − λ/2`, predicts
//! k_J < 0. With them, Ω for a given T is the positive root of a quadratic in n
//! ([`RotorModel::omega_for_thrust_rad_s`]); the power law above is unchanged and
//! evaluated at that Ω. The NeuroBEM vehicle file carries coefficients fitted to logged
//! rotor speeds (`sortie validate`, [`crate::validate::rotor_speeds`]).
//!
//! # Descent
//! The Newton solve always picks the *normal working state* branch (V_⊥ + v_i ≥ 0) when
//! that branch has a root, which is the momentum-theory continuation from hover. In the
//! vortex-ring region (−2v_h < V_⊥ < 0, small V_∥) real rotors need more power than this
//! predicts — momentum theory is not valid there and the model is optimistic; planned
//! descents steeper than ≈ v_h should be flagged by the caller. When only a windmill-state
//! root exists (fast descent with in-plane speed), that root is taken and the induced
//! power term κT(V_⊥ + v_i) is clamped at 0: no energy is regenerated.

use crate::simd::{Lanes, F4};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// Advance-ratio factor K of the profile power (1 + K μ²) (Leishman; 4.6–4.7 is usual).
pub const PROFILE_POWER_K: f64 = 4.6;
/// Induced-power factor used as κ₀ when the static data cannot identify κ and σC_d0
/// separately (they are nearly collinear in hover): the middle of the usual 1.1–1.2.
pub const KAPPA_PRIOR: f64 = 1.15;
/// Iterations of Lawson's algorithm (minimax fit of the relative power error).
const LAWSON_ITERATIONS: usize = 200;

/// Errors of the rotor model.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RotorError {
    /// Thrust negative or not finite.
    #[error("rotor thrust {thrust_n} N must be finite and non-negative")]
    InvalidThrust {
        /// The offending thrust (N).
        thrust_n: f64,
    },
    /// Air density not positive and finite.
    #[error("air density {rho_kg_m3} kg/m³ must be positive and finite")]
    InvalidDensity {
        /// The offending density (kg/m³).
        rho_kg_m3: f64,
    },
    /// Airspeed components not finite.
    #[error("rotor airspeed components must be finite")]
    InvalidAirspeed,
    /// A model parameter not positive and finite.
    #[error("rotor parameter `{name}` = {value} must be positive and finite")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Too few calibration points in the thrust range.
    #[error("calibration needs at least {needed} static points with thrust in [{lo_n}, {hi_n}] N, found {found}")]
    TooFewPoints {
        /// Points needed.
        needed: usize,
        /// Points found.
        found: usize,
        /// Lower thrust bound (N).
        lo_n: f64,
        /// Upper thrust bound (N).
        hi_n: f64,
    },
    /// The least-squares system is singular or gives a non-physical model.
    #[error("calibration failed: {reason}")]
    CalibrationFailed {
        /// What went wrong.
        reason: String,
    },
}

/// One row of a static (V = 0) propeller table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StaticPoint {
    /// Rotor speed (rev/min).
    pub rpm: f64,
    /// Thrust (N).
    pub thrust_n: f64,
    /// Shaft power (W).
    pub power_w: f64,
}

/// Operating point of one rotor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotorOperatingPoint {
    /// Rotor speed Ω (rad/s).
    pub omega_rad_s: f64,
    /// Rotor speed (rev/min).
    pub rpm: f64,
    /// Shaft torque Q = P/Ω (N·m); 0 when Ω = 0.
    pub torque_nm: f64,
    /// Shaft power P (W).
    pub power_w: f64,
    /// Induced velocity v_i (m/s).
    pub induced_velocity_mps: f64,
}

/// Airspeed dependence of the thrust coefficient, the linearized blade-element form
/// `C_T = C_T0 + k_J·J + k_μ·μ²` with the inflow advance ratio `J = V_in/(nD)` and the
/// in-plane advance ratio `μ = V_∥/(ΩR)`; C_T0 is [`RotorModel::thrust_coefficient`].
/// V_in is the *change of the total inflow through the disk from hover*:
/// `V_in = V_⊥ + v_i − v_h` with the Glauert induced velocity v_i and its hover value v_h
/// at the same thrust (`induced = true`), or `V_in = V_⊥` alone (`induced = false`).
/// Blade-element theory gives `C_T ∝ θ(1/3 + μ²/2) − λ/2`, λ the total inflow ratio,
/// i.e. k_J < 0 (inflow unloads the blades). Thrust at speed n (rev/s):
/// `T = ρD⁴ (C_T0 n² + k_J (V_in/D) n + k_μ V_∥²/(π²D²))`; for a given T (so given v_i)
/// n is the positive root of that quadratic; for a given n, T is found by a fixed-point
/// iteration on v_i(T). [`InflowThrust::STATIC`] (the default): the static law alone.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct InflowThrust {
    /// k_J = ∂C_T/∂J (–), negative in blade-element theory.
    pub ct_per_j: f64,
    /// k_μ = ∂C_T/∂(μ²) (–).
    pub ct_per_mu2: f64,
    /// Whether the inflow includes the change of the induced velocity (v_i − v_h).
    pub induced: bool,
}

impl InflowThrust {
    /// No airspeed correction.
    pub const STATIC: InflowThrust = InflowThrust {
        ct_per_j: 0.0,
        ct_per_mu2: 0.0,
        induced: false,
    };

    /// Whether both coefficients are zero.
    #[inline]
    pub fn is_static(&self) -> bool {
        self.ct_per_j == 0.0 && self.ct_per_mu2 == 0.0
    }
}

/// Momentum-theory rotor model (see the module docs for the equations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotorModel {
    /// Rotor diameter D (m).
    pub diameter_m: f64,
    /// Static thrust coefficient C_T = T / (ρ n² D⁴) (n in rev/s).
    pub thrust_coefficient: f64,
    /// Induced-power factor κ₀ at T = T_ref.
    pub kappa0: f64,
    /// Slope κ₁ of κ in ℓ = ln(T/T_ref).
    pub kappa1: f64,
    /// Curvature κ₂ of κ in ℓ.
    pub kappa2: f64,
    /// Reference thrust T_ref of the κ(T) law (N).
    pub kappa_ref_thrust_n: f64,
    /// Range [ℓ_min, ℓ_max] to which ℓ is clamped (the calibration range).
    pub kappa_log_range: [f64; 2],
    /// Solidity times profile drag coefficient σC_d0 (–).
    pub sigma_cd0: f64,
    /// Advance-ratio factor K of the profile power (–).
    pub k_mu: f64,
    /// Airspeed terms of the thrust coefficient ([`InflowThrust::STATIC`]: none).
    #[serde(default)]
    pub inflow: InflowThrust,
}

impl RotorModel {
    /// Model with a constant induced-power factor `kappa` (κ₁ = κ₂ = 0) and K = 4.6.
    pub fn new(
        diameter_m: f64,
        thrust_coefficient: f64,
        kappa: f64,
        sigma_cd0: f64,
    ) -> Result<Self, RotorError> {
        let m = Self {
            diameter_m,
            thrust_coefficient,
            kappa0: kappa,
            kappa1: 0.0,
            kappa2: 0.0,
            kappa_ref_thrust_n: 1.0,
            kappa_log_range: [0.0, 0.0],
            sigma_cd0,
            k_mu: PROFILE_POWER_K,
            inflow: InflowThrust::STATIC,
        };
        m.validate()?;
        Ok(m)
    }

    /// Check that the parameters are physical.
    pub fn validate(&self) -> Result<(), RotorError> {
        let pos = |name: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(RotorError::InvalidParameter { name, value })
            }
        };
        pos("diameter_m", self.diameter_m)?;
        pos("thrust_coefficient", self.thrust_coefficient)?;
        pos("kappa0", self.kappa0)?;
        pos("kappa_ref_thrust_n", self.kappa_ref_thrust_n)?;
        pos("sigma_cd0", self.sigma_cd0)?;
        for (name, value) in [
            ("kappa1", self.kappa1),
            ("kappa2", self.kappa2),
            ("k_mu", self.k_mu),
            ("kappa_log_range", self.kappa_log_range[0]),
            ("kappa_log_range", self.kappa_log_range[1]),
            ("ct_per_j", self.inflow.ct_per_j),
            ("ct_per_mu2", self.inflow.ct_per_mu2),
        ] {
            if !value.is_finite() {
                return Err(RotorError::InvalidParameter { name, value });
            }
        }
        // κ's ℓ range must be ordered (it is a clamp range).
        if self.kappa_log_range[0] > self.kappa_log_range[1] {
            return Err(RotorError::InvalidParameter {
                name: "kappa_log_range",
                value: self.kappa_log_range[0],
            });
        }
        Ok(())
    }

    /// Rotor radius R (m).
    pub fn radius_m(&self) -> f64 {
        0.5 * self.diameter_m
    }

    /// Disk area A = πR² (m²).
    pub fn disk_area_m2(&self) -> f64 {
        PI * self.radius_m() * self.radius_m()
    }

    /// Induced-power factor κ(T) = κ₀ + κ₁ℓ + κ₂ℓ², ℓ = ln(T/T_ref) clamped to
    /// `kappa_log_range`; κ₀ for T = 0.
    #[inline]
    pub fn induced_power_factor(&self, thrust_n: f64) -> f64 {
        if self.kappa1 == 0.0 && self.kappa2 == 0.0 {
            return self.kappa0;
        }
        let [lo, hi] = self.kappa_log_range;
        let l = if thrust_n > 0.0 {
            (thrust_n / self.kappa_ref_thrust_n).ln().clamp(lo, hi)
        } else {
            lo
        };
        self.kappa0 + l * (self.kappa1 + l * self.kappa2)
    }

    /// Rotor speed Ω (rad/s) for thrust `thrust_n` from the static thrust coefficient:
    /// `Ω = 2π √(T / (C_T ρ D⁴))`.
    #[inline]
    pub fn omega_from_thrust_rad_s(&self, thrust_n: f64, rho_kg_m3: f64) -> f64 {
        let d2 = self.diameter_m * self.diameter_m;
        2.0 * PI * (thrust_n.max(0.0) / (self.thrust_coefficient * rho_kg_m3 * d2 * d2)).sqrt()
    }

    /// Static thrust (N) at rotor speed `omega_rad_s`: `T = C_T ρ n² D⁴`.
    pub fn thrust_from_omega_n(&self, omega_rad_s: f64, rho_kg_m3: f64) -> f64 {
        let n = omega_rad_s / (2.0 * PI);
        let d2 = self.diameter_m * self.diameter_m;
        self.thrust_coefficient * rho_kg_m3 * n * n * d2 * d2
    }

    /// Inflow change V_in (m/s) of [`InflowThrust`] for a rotor producing `thrust_n`
    /// (N): `V_⊥ + v_i − v_h` when `inflow.induced`, else `V_⊥`.
    pub fn inflow_change_mps(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        rho_kg_m3: f64,
    ) -> f64 {
        if !self.inflow.induced || thrust_n <= 0.0 {
            return v_perp_mps;
        }
        let area = self.disk_area_m2();
        let v_i = glauert_induced_velocity_mps(thrust_n, area, rho_kg_m3, v_perp_mps, v_par_mps);
        let v_h = (thrust_n / (2.0 * rho_kg_m3 * area)).sqrt();
        v_perp_mps + v_i - v_h
    }

    /// Ω of the [`InflowThrust`] law for thrust `thrust_n` given v_i and v_h.
    #[inline]
    fn omega_inflow_rad_s(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        v_i: f64,
        v_h: f64,
        rho_kg_m3: f64,
    ) -> f64 {
        let v_in = if self.inflow.induced && thrust_n > 0.0 {
            v_perp_mps + v_i - v_h
        } else {
            v_perp_mps
        };
        let d = self.diameter_m;
        let d2 = d * d;
        let a = self.thrust_coefficient;
        let b = self.inflow.ct_per_j * v_in / d;
        let c = self.inflow.ct_per_mu2 * v_par_mps * v_par_mps / (PI * PI * d2)
            - thrust_n.max(0.0) / (rho_kg_m3 * d2 * d2);
        let disc = (b * b - 4.0 * a * c).max(0.0);
        2.0 * PI * ((-b + disc.sqrt()) / (2.0 * a)).max(0.0)
    }

    /// Rotor speed Ω (rad/s) producing thrust `thrust_n` (N, ≥ 0) at the airspeed
    /// (`v_perp_mps` into the disk, `v_par_mps` in plane): the static law
    /// ([`Self::omega_from_thrust_rad_s`]) plus the [`InflowThrust`] terms, positive root
    /// of `T = ρD⁴ (C_T0 n² + k_J (V_in/D) n + k_μ V_∥²/(π²D²))`; 0 when the airspeed
    /// terms alone exceed the demand. This is [`Self::evaluate`]'s Ω.
    pub fn omega_for_thrust_rad_s(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        rho_kg_m3: f64,
    ) -> f64 {
        if self.inflow.is_static() {
            return self.omega_from_thrust_rad_s(thrust_n, rho_kg_m3);
        }
        let area = self.disk_area_m2();
        let v_i = glauert_induced_velocity_mps(thrust_n, area, rho_kg_m3, v_perp_mps, v_par_mps);
        let v_h = (thrust_n.max(0.0) / (2.0 * rho_kg_m3 * area)).sqrt();
        self.omega_inflow_rad_s(thrust_n, v_perp_mps, v_par_mps, v_i, v_h, rho_kg_m3)
    }

    /// Thrust (N) of the [`InflowThrust`] law at speed `n_rev_s` (rev/s) for a given
    /// inflow change `v_in_mps`; never negative.
    pub fn thrust_law_n(&self, n_rev_s: f64, v_in_mps: f64, v_par_mps: f64, rho_kg_m3: f64) -> f64 {
        let d = self.diameter_m;
        let d2 = d * d;
        let t = rho_kg_m3
            * d2
            * d2
            * (self.thrust_coefficient * n_rev_s * n_rev_s
                + self.inflow.ct_per_j * (v_in_mps / d) * n_rev_s
                + self.inflow.ct_per_mu2 * v_par_mps * v_par_mps / (PI * PI * d2));
        t.max(0.0)
    }

    /// Thrust (N) at rotor speed `omega_rad_s` with airspeed components `v_perp_mps`
    /// (into the disk) and `v_par_mps` (in plane): the inverse of
    /// [`Self::omega_for_thrust_rad_s`] (fixed-point iteration on v_i(T) when
    /// `inflow.induced`); the static [`Self::thrust_from_omega_n`] without airspeed terms.
    pub fn thrust_at_omega_n(
        &self,
        omega_rad_s: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        rho_kg_m3: f64,
    ) -> f64 {
        let static_t = self.thrust_from_omega_n(omega_rad_s, rho_kg_m3);
        if self.inflow.is_static() {
            return static_t;
        }
        let n = omega_rad_s / (2.0 * PI);
        let mut t = static_t;
        let iterations = if self.inflow.induced { 8 } else { 1 };
        for _ in 0..iterations {
            let v_in = self.inflow_change_mps(t, v_perp_mps, v_par_mps, rho_kg_m3);
            t = self.thrust_law_n(n, v_in, v_par_mps, rho_kg_m3);
        }
        t
    }

    /// Glauert induced velocity (m/s) of this rotor; see [`glauert_induced_velocity_mps`].
    #[inline]
    pub fn induced_velocity_mps(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        rho_kg_m3: f64,
    ) -> f64 {
        glauert_induced_velocity_mps(
            thrust_n,
            self.disk_area_m2(),
            rho_kg_m3,
            v_perp_mps,
            v_par_mps,
        )
    }

    /// Operating point for thrust `thrust_n` (N) with inflow `v_perp_mps` (along the axis,
    /// positive into the disk) and in-plane airspeed `v_par_mps` (m/s) in air of density
    /// `rho_kg_m3`. Allocation-free; a few Newton steps.
    pub fn evaluate(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        rho_kg_m3: f64,
    ) -> Result<RotorOperatingPoint, RotorError> {
        self.evaluate_warm(thrust_n, v_perp_mps, v_par_mps, rho_kg_m3, None)
    }

    /// [`Self::evaluate`] with a starting value for the induced-velocity solve (e.g. the
    /// previous sample's [`RotorOperatingPoint::induced_velocity_mps`]); the result is
    /// the same to ~1e-13 relative, only faster for slowly varying inputs.
    #[inline]
    pub fn evaluate_warm(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
        rho_kg_m3: f64,
        induced_guess_mps: Option<f64>,
    ) -> Result<RotorOperatingPoint, RotorError> {
        if !(thrust_n.is_finite() && thrust_n >= 0.0) {
            return Err(RotorError::InvalidThrust { thrust_n });
        }
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(RotorError::InvalidDensity { rho_kg_m3 });
        }
        if !(v_perp_mps.is_finite() && v_par_mps.is_finite()) {
            return Err(RotorError::InvalidAirspeed);
        }
        let area = self.disk_area_m2();
        let v_i = glauert_induced_velocity_warm_mps(
            thrust_n,
            area,
            rho_kg_m3,
            v_perp_mps,
            v_par_mps,
            induced_guess_mps,
        );
        let omega = if self.inflow.is_static() {
            self.omega_from_thrust_rad_s(thrust_n, rho_kg_m3)
        } else {
            let v_h = (thrust_n / (2.0 * rho_kg_m3 * area)).sqrt();
            self.omega_inflow_rad_s(thrust_n, v_perp_mps, v_par_mps, v_i, v_h, rho_kg_m3)
        };
        let tip = omega * self.radius_m();
        let induced = self.induced_power_factor(thrust_n) * thrust_n * (v_perp_mps + v_i).max(0.0);
        // P₀ = ρA σC_d0/8 ((ΩR)³ + K (ΩR) V_∥²)  ≡ ρA(ΩR)³σC_d0/8 (1 + Kμ²).
        let profile = rho_kg_m3 * area * self.sigma_cd0 / 8.0
            * (tip * tip * tip + self.k_mu * tip * v_par_mps * v_par_mps);
        let power = induced + profile;
        Ok(RotorOperatingPoint {
            omega_rad_s: omega,
            rpm: omega * 60.0 / (2.0 * PI),
            torque_nm: if omega > 0.0 { power / omega } else { 0.0 },
            power_w: power,
            induced_velocity_mps: v_i,
        })
    }

    /// Hover torque-to-thrust ratio c = Q/T (m) at thrust `thrust_n`, for the mixer.
    pub fn torque_to_thrust_m(&self, thrust_n: f64, rho_kg_m3: f64) -> Result<f64, RotorError> {
        if thrust_n.is_nan() || thrust_n <= 0.0 {
            return Err(RotorError::InvalidThrust { thrust_n });
        }
        Ok(self.evaluate(thrust_n, 0.0, 0.0, rho_kg_m3)?.torque_nm / thrust_n)
    }

    /// Shaft power (W) of the whole vehicle in steady level flight at airspeed
    /// `airspeed_mps` with `n_rotors` identical rotors: body drag D = ½ρC_dA V²,
    /// disk tilt α = atan2(D, mg), total thrust √((mg)² + D²) shared equally,
    /// per-rotor inflow V_⊥ = V sin α (freestream enters the forward-tilted disk),
    /// V_∥ = V cos α. Rotor–rotor interference is neglected.
    pub fn level_flight_power_w(
        &self,
        mass_kg: f64,
        cd_area_m2: f64,
        rho_kg_m3: f64,
        airspeed_mps: f64,
        n_rotors: usize,
    ) -> Result<f64, RotorError> {
        if !(mass_kg.is_finite() && mass_kg > 0.0) {
            return Err(RotorError::InvalidParameter {
                name: "mass_kg",
                value: mass_kg,
            });
        }
        if !(cd_area_m2.is_finite() && cd_area_m2 >= 0.0) {
            return Err(RotorError::InvalidParameter {
                name: "cd_area_m2",
                value: cd_area_m2,
            });
        }
        if n_rotors == 0 {
            return Err(RotorError::InvalidParameter {
                name: "n_rotors",
                value: 0.0,
            });
        }
        let weight = mass_kg * crate::flatness::GRAVITY_M_S2;
        let v = airspeed_mps.abs();
        let drag = 0.5 * rho_kg_m3 * cd_area_m2 * v * v;
        let tilt = drag.atan2(weight);
        let thrust = weight.hypot(drag) / n_rotors as f64;
        let op = self.evaluate(thrust, v * tilt.sin(), v * tilt.cos(), rho_kg_m3)?;
        Ok(op.power_w * n_rotors as f64)
    }

    /// Calibrate C_T, κ(T) and σC_d0 to static propeller data measured at density
    /// `rho_kg_m3`, using the points whose thrust lies in `thrust_range_n` = [lo, hi] N.
    ///
    /// 1. C_T: least squares of T_i against ρ n_i² D⁴ (closed form).
    /// 2. Pure momentum theory, as docs/planner.md#calibration-to-the-apc-table states it: in hover
    ///    `P = κ T v_h + ρA(ΩR)³ σC_d0/8` is linear in (κ, σC_d0); solved in closed form
    ///    (2×2 normal equations, relative residuals, measured Ω). Reported in
    ///    [`CalibrationReport::momentum_only`]. On APC tables it is ill-conditioned (both
    ///    regressors scale ≈ n³) and can give κ < 1.
    /// 3. κ₀ = the step-2 κ if it is physical (1 ≤ κ ≤ 2, σC_d0 > 0), else
    ///    [`KAPPA_PRIOR`]. With κ₀ fixed, (σC_d0, κ₁, κ₂) are fitted — linear in them — to
    ///    the relative power error with Ω from the fitted C_T as [`Self::evaluate`] uses
    ///    it, minimizing the *maximum* relative error (Lawson's iteratively reweighted
    ///    least squares, each step a closed-form 3×3 solve). T_ref = geometric mean of
    ///    the thrusts used.
    ///
    /// The report's errors come from calling [`Self::evaluate`] at each point.
    pub fn calibrate(
        points: &[StaticPoint],
        diameter_m: f64,
        rho_kg_m3: f64,
        thrust_range_n: [f64; 2],
    ) -> Result<(RotorModel, CalibrationReport), RotorError> {
        Self::calibrate_impl(points, diameter_m, rho_kg_m3, thrust_range_n, None)
    }

    /// [`Self::calibrate`] with the static thrust coefficient C_T *given* (step 1
    /// skipped), e.g. identified from logged rotor speeds of a vehicle whose propeller
    /// differs from the table's: κ(T) and σC_d0 are then fitted so that the power at a
    /// given *thrust* matches the table, with Ω from the given C_T.
    pub fn calibrate_with_thrust_coefficient(
        points: &[StaticPoint],
        diameter_m: f64,
        rho_kg_m3: f64,
        thrust_range_n: [f64; 2],
        thrust_coefficient: f64,
    ) -> Result<(RotorModel, CalibrationReport), RotorError> {
        if !(thrust_coefficient.is_finite() && thrust_coefficient > 0.0) {
            return Err(RotorError::InvalidParameter {
                name: "thrust_coefficient",
                value: thrust_coefficient,
            });
        }
        Self::calibrate_impl(
            points,
            diameter_m,
            rho_kg_m3,
            thrust_range_n,
            Some(thrust_coefficient),
        )
    }

    fn calibrate_impl(
        points: &[StaticPoint],
        diameter_m: f64,
        rho_kg_m3: f64,
        thrust_range_n: [f64; 2],
        fixed_thrust_coefficient: Option<f64>,
    ) -> Result<(RotorModel, CalibrationReport), RotorError> {
        if !(diameter_m.is_finite() && diameter_m > 0.0) {
            return Err(RotorError::InvalidParameter {
                name: "diameter_m",
                value: diameter_m,
            });
        }
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(RotorError::InvalidDensity { rho_kg_m3 });
        }
        let [lo, hi] = thrust_range_n;
        let used: Vec<StaticPoint> = points
            .iter()
            .copied()
            .filter(|p| {
                p.rpm.is_finite()
                    && p.rpm > 0.0
                    && p.power_w.is_finite()
                    && p.power_w > 0.0
                    && p.thrust_n.is_finite()
                    && p.thrust_n > 0.0
                    && p.thrust_n >= lo
                    && p.thrust_n <= hi
            })
            .collect();
        const NEEDED: usize = 4;
        if used.len() < NEEDED {
            return Err(RotorError::TooFewPoints {
                needed: NEEDED,
                found: used.len(),
                lo_n: lo,
                hi_n: hi,
            });
        }
        let d4 = diameter_m.powi(4);
        let radius = 0.5 * diameter_m;
        let area = PI * radius * radius;
        let n_rev_s = |p: &StaticPoint| p.rpm / 60.0;

        // 1. C_T.
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for p in &used {
            let x = rho_kg_m3 * n_rev_s(p).powi(2) * d4;
            sxy += x * p.thrust_n;
            sxx += x * x;
        }
        let c_t = fixed_thrust_coefficient.unwrap_or(sxy / sxx);

        let profile_regressor = |omega: f64| rho_kg_m3 * area * (omega * radius).powi(3) / 8.0;
        let induced_regressor = |t: f64| t * (t / (2.0 * rho_kg_m3 * area)).sqrt();

        // 2. Two-parameter momentum theory with the measured Ω.
        let rows2: Vec<[f64; 2]> = used
            .iter()
            .map(|p| {
                [
                    induced_regressor(p.thrust_n) / p.power_w,
                    profile_regressor(2.0 * PI * n_rev_s(p)) / p.power_w,
                ]
            })
            .collect();
        let ones = vec![1.0; used.len()];
        let sol2 =
            least_squares::<2>(&rows2, &ones).ok_or_else(|| RotorError::CalibrationFailed {
                reason: "singular 2-parameter (kappa, sigma_cd0) system".into(),
            })?;
        let (k2_kappa, k2_sigma) = (sol2[0], sol2[1]);
        let errs2: Vec<f64> = rows2
            .iter()
            .map(|r| r[0] * k2_kappa + r[1] * k2_sigma - 1.0)
            .collect();
        let physical = (1.0..=2.0).contains(&k2_kappa) && k2_sigma > 0.0;
        let momentum_only = TwoParameterFit {
            kappa: k2_kappa,
            sigma_cd0: k2_sigma,
            physical,
            max_abs_rel_err: errs2.iter().fold(0.0_f64, |m, e| m.max(e.abs())),
            rms_rel_err: rms(&errs2),
        };

        // 3. κ₀ fixed; fit (σC_d0, κ₁, κ₂) with the model's Ω.
        let kappa0 = if physical { k2_kappa } else { KAPPA_PRIOR };
        let log_t: Vec<f64> = used.iter().map(|p| p.thrust_n.ln()).collect();
        let mean_log = log_t.iter().sum::<f64>() / log_t.len() as f64;
        let t_ref = mean_log.exp();
        let ells: Vec<f64> = log_t.iter().map(|l| l - mean_log).collect();
        let ell_min = ells.iter().fold(f64::INFINITY, |m, &x| m.min(x));
        let ell_max = ells.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x));
        let mut rows3 = Vec::with_capacity(used.len());
        let mut rhs3 = Vec::with_capacity(used.len());
        for (p, &l) in used.iter().zip(&ells) {
            let omega = 2.0 * PI * (p.thrust_n / (c_t * rho_kg_m3 * d4)).sqrt();
            let a = induced_regressor(p.thrust_n) / p.power_w;
            rows3.push([profile_regressor(omega) / p.power_w, l * a, l * l * a]);
            rhs3.push(1.0 - kappa0 * a);
        }
        // Lawson's iteratively reweighted least squares → minimax relative error.
        let mut weights = vec![1.0 / used.len() as f64; used.len()];
        let mut sol3 = [0.0; 3];
        for _ in 0..LAWSON_ITERATIONS {
            let wrows: Vec<[f64; 3]> = rows3
                .iter()
                .zip(&weights)
                .map(|(r, w)| r.map(|x| x * w.sqrt()))
                .collect();
            let wrhs: Vec<f64> = rhs3
                .iter()
                .zip(&weights)
                .map(|(y, w)| y * w.sqrt())
                .collect();
            sol3 =
                least_squares::<3>(&wrows, &wrhs).ok_or_else(|| RotorError::CalibrationFailed {
                    reason: "singular (sigma_cd0, kappa1, kappa2) system".into(),
                })?;
            let mut total = 0.0;
            for ((r, y), w) in rows3.iter().zip(&rhs3).zip(weights.iter_mut()) {
                let e = (r[0] * sol3[0] + r[1] * sol3[1] + r[2] * sol3[2] - y).abs();
                *w *= e.max(1e-12);
                total += *w;
            }
            for w in weights.iter_mut() {
                *w /= total;
            }
        }
        let model = RotorModel {
            diameter_m,
            thrust_coefficient: c_t,
            kappa0,
            kappa1: sol3[1],
            kappa2: sol3[2],
            kappa_ref_thrust_n: t_ref,
            kappa_log_range: [ell_min, ell_max],
            sigma_cd0: sol3[0],
            k_mu: PROFILE_POWER_K,
            inflow: InflowThrust::STATIC,
        };
        model
            .validate()
            .map_err(|e| RotorError::CalibrationFailed {
                reason: format!("fitted model is not physical: {e}"),
            })?;

        let mut per_point = Vec::with_capacity(used.len());
        for p in &used {
            let op = model.evaluate(p.thrust_n, 0.0, 0.0, rho_kg_m3)?;
            per_point.push(PointError {
                rpm: p.rpm,
                thrust_n: p.thrust_n,
                power_w: p.power_w,
                model_rpm: op.rpm,
                model_power_w: op.power_w,
                rel_power_err: op.power_w / p.power_w - 1.0,
            });
        }
        let errs: Vec<f64> = per_point.iter().map(|e| e.rel_power_err).collect();
        let report = CalibrationReport {
            thrust_range_n,
            n_points: used.len(),
            thrust_coefficient: c_t,
            kappa0,
            kappa1: model.kappa1,
            kappa2: model.kappa2,
            kappa_ref_thrust_n: t_ref,
            sigma_cd0: model.sigma_cd0,
            max_abs_rel_power_err: errs.iter().fold(0.0_f64, |m, e| m.max(e.abs())),
            rms_rel_power_err: rms(&errs),
            per_point,
            momentum_only,
        };
        Ok((model, report))
    }
}

/// [`RotorModel::evaluate_warm`] with everything that depends only on the model and
/// the air density computed once (for evaluating one rotor at many samples, as
/// [`crate::check`] does): the same equations and the same result to round-off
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
fn fast_ln_regular(x: f64) -> bool {
    let exp = (x.to_bits() >> 52) & 0x7ff;
    !(x.is_sign_negative() || exp == 0 || exp == 0x7ff)
}

/// [`fast_ln`] on any lanes: the series where every lane is regular, else per lane.
#[inline(always)]
fn fast_ln_lanes<F: Lanes>(x: F) -> F {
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
fn fast_ln_series<F: Lanes>(x: F) -> F {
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
/// the Newton iteration ([`glauert_normal`]) runs on the lanes together, each lane
/// stopping by the scalar rule (its certified error bound) and keeping its value while
/// the others go on; otherwise each lane takes the scalar function. Compiled for AVX
/// where the CPU has it ([`crate::simd::avx`]), the same code either way.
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
        if crate::simd::avx() {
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
unsafe fn glauert_x4_avx(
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
fn glauert_x4(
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
fn glauert_normal<F: Lanes>(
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

/// The plain two-parameter momentum-theory fit (constant κ) of [`RotorModel::calibrate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwoParameterFit {
    /// κ.
    pub kappa: f64,
    /// σC_d0.
    pub sigma_cd0: f64,
    /// Whether 1 ≤ κ ≤ 2 and σC_d0 > 0.
    pub physical: bool,
    /// Max |relative power error| of this fit (measured Ω).
    pub max_abs_rel_err: f64,
    /// RMS relative power error of this fit.
    pub rms_rel_err: f64,
}

/// Per-point result of a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointError {
    /// Table rotor speed (rev/min).
    pub rpm: f64,
    /// Table thrust (N).
    pub thrust_n: f64,
    /// Table power (W).
    pub power_w: f64,
    /// Model rotor speed at the table thrust (rev/min).
    pub model_rpm: f64,
    /// Model power at the table thrust (W).
    pub model_power_w: f64,
    /// model / table − 1.
    pub rel_power_err: f64,
}

/// Outcome of [`RotorModel::calibrate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// Thrust range requested (N).
    pub thrust_range_n: [f64; 2],
    /// Number of points used.
    pub n_points: usize,
    /// Fitted C_T.
    pub thrust_coefficient: f64,
    /// κ₀.
    pub kappa0: f64,
    /// κ₁.
    pub kappa1: f64,
    /// κ₂.
    pub kappa2: f64,
    /// T_ref (N).
    pub kappa_ref_thrust_n: f64,
    /// σC_d0.
    pub sigma_cd0: f64,
    /// Max |relative power error| of the calibrated model over the points used.
    pub max_abs_rel_power_err: f64,
    /// RMS relative power error.
    pub rms_rel_power_err: f64,
    /// Per-point errors.
    pub per_point: Vec<PointError>,
    /// The pure (constant-κ) momentum-theory fit, for reference.
    pub momentum_only: TwoParameterFit,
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

fn rms(e: &[f64]) -> f64 {
    if e.is_empty() {
        return 0.0;
    }
    (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
}

/// Least squares min ‖X b − y‖ (small N) by `linalg::lstsq` (column-pivoted QR of the
/// column-scaled design matrix); None if singular or too few rows.
fn least_squares<const N: usize>(rows: &[[f64; N]], y: &[f64]) -> Option<[f64; N]> {
    let data: Vec<(Vec<f64>, f64)> = rows
        .iter()
        .zip(y)
        .map(|(r, &yi)| (r.to_vec(), yi))
        .collect();
    let (b, _) = crate::linalg::lstsq(&data)?;
    Some(std::array::from_fn(|j| b[j]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_exact_fit() {
        let rows = [
            [1.0, 0.0, 1.0],
            [1.0, 1.0, 0.0],
            [1.0, 2.0, 4.0],
            [1.0, 3.0, 1.0],
        ];
        let truth = [0.5, -1.0, 2.0];
        let y: Vec<f64> = rows
            .iter()
            .map(|r| r.iter().zip(&truth).map(|(a, b)| a * b).sum())
            .collect();
        let x = least_squares::<3>(&rows, &y).expect("solvable");
        for (a, b) in x.iter().zip(&truth) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn zero_thrust_is_zero() {
        let m = RotorModel::new(0.127, 0.24, 1.15, 0.01).expect("valid");
        let op = m.evaluate(0.0, 3.0, 4.0, 1.225).expect("valid");
        assert_eq!(op.omega_rad_s, 0.0);
        assert_eq!(op.power_w, 0.0);
        assert_eq!(op.torque_nm, 0.0);
        assert_eq!(op.induced_velocity_mps, 0.0);
    }
}
