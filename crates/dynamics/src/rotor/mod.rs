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
//! rotor speeds (`sortie validate`, `sortie_validate::rotor_speeds`).
//!
//! # Descent
//! The Newton solve always picks the *normal working state* branch (V_⊥ + v_i ≥ 0) when
//! that branch has a root, which is the momentum-theory continuation from hover. In the
//! vortex-ring region (−2v_h < V_⊥ < 0, small V_∥) real rotors need more power than this
//! predicts — momentum theory is not valid there and the model is optimistic; planned
//! descents steeper than ≈ v_h should be flagged by the caller. When only a windmill-state
//! root exists (fast descent with in-plane speed), that root is taken and the induced
//! power term κT(V_⊥ + v_i) is clamped at 0: no energy is regenerated.

use serde::{Deserialize, Serialize};
use sortie_simd::{Lanes, F4};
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
}

/// The torque the motor must deliver to its shaft \[N·m\]: the rotor's aerodynamic
/// torque `aero_torque_nm` plus the torque that changes its speed, J·dΩ/dt, for a rotor
/// (propeller and motor bell) of polar inertia `inertia_kg_m2` \[kg·m²\] accelerating at
/// `omega_dot_rad_s2` \[rad/s²\]; no less than 0. The paper's motor, eq. (10), takes this
/// shaft torque as its input Q_F (the paper leaves Q_F to the mechanical model and
/// writes it as the aerodynamic torque alone). A rotor slowing faster than its drag
/// would slow it needs a braking torque, and the energy model takes no negative torque
/// (the ESC of eq. (5)–(9) is not modelled regenerating): the shaft torque is then 0
/// and the rotor coasts.
#[inline]
pub fn shaft_torque_nm(aero_torque_nm: f64, inertia_kg_m2: f64, omega_dot_rad_s2: f64) -> f64 {
    (aero_torque_nm + inertia_kg_m2 * omega_dot_rad_s2).max(0.0)
}

mod calibration;
mod kernel;

pub use calibration::*;
pub use kernel::*;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaft_torque_adds_the_inertia_torque_and_never_brakes() {
        // A 5-inch rotor, J = 3e-6 kg·m², spinning up at 5000 rad/s² adds 0.015 N·m.
        assert!((shaft_torque_nm(0.02, 3e-6, 5000.0) - 0.035).abs() < 1e-15);
        assert_eq!(shaft_torque_nm(0.02, 0.0, 5000.0), 0.02);
        assert!((shaft_torque_nm(0.02, 3e-6, -5000.0) - 0.005).abs() < 1e-15);
        assert_eq!(shaft_torque_nm(0.02, 3e-6, -10000.0), 0.0);
    }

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
