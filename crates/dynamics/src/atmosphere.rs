//! International Standard Atmosphere (ISA, ISO 2533 / ICAO Doc 7488) air density.
//!
//! Altitudes are geometric (m above mean sea level, as GPS and maps give them) and are
//! converted to geopotential altitude H = r₀h/(r₀ + h) (r₀ = 6 356 766 m) for the ISA
//! layers. Pressure follows the ISA profile with altitude (troposphere with lapse rate
//! 6.5 K/km up to 11 km, isothermal stratosphere above, valid to 20 km); density then
//! comes from the ideal-gas law with the *actual* air temperature the caller gives:
//! `ρ = p_ISA(h) / (R_air · T)`. At 0 m and 15 °C this is 1.225 kg/m³.

use thiserror::Error;

/// Sea-level standard pressure p₀ (Pa).
pub const SEA_LEVEL_PRESSURE_PA: f64 = 101_325.0;
/// Sea-level standard temperature T₀ (K).
pub const SEA_LEVEL_TEMPERATURE_K: f64 = 288.15;
/// Sea-level standard density ρ₀ (kg/m³); the APC tables were computed at this value.
pub const SEA_LEVEL_DENSITY_KG_M3: f64 = 1.225;
/// Tropospheric temperature lapse rate L (K/m).
pub const LAPSE_RATE_K_M: f64 = 0.0065;
/// Specific gas constant of dry air R (J/(kg·K)).
pub const GAS_CONSTANT_AIR_J_KG_K: f64 = 287.052_87;
/// Standard gravity g₀ (m/s²) used by the ISA barometric formula.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;
/// Earth radius r₀ used for geopotential altitude (m), US Standard Atmosphere 1976.
pub const EARTH_RADIUS_M: f64 = 6_356_766.0;
/// Geopotential altitude of the tropopause (m).
pub const TROPOPAUSE_ALTITUDE_M: f64 = 11_000.0;
/// Highest altitude this model accepts (m): top of the ISA isothermal layer.
pub const MAX_ALTITUDE_M: f64 = 20_000.0;
/// Lowest altitude this model accepts (m) (Dead Sea shore ≈ −430 m).
pub const MIN_ALTITUDE_M: f64 = -1_000.0;

/// Errors of the atmosphere model.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum AtmosphereError {
    /// Altitude outside the ISA range this model covers.
    #[error("altitude {altitude_m} m is outside the supported ISA range [-1000, 20000] m")]
    AltitudeOutOfRange {
        /// The offending altitude (m).
        altitude_m: f64,
    },
    /// Temperature is not a finite value above absolute zero.
    #[error("air temperature {temperature_c} °C is not a finite temperature above absolute zero")]
    InvalidTemperature {
        /// The offending temperature (°C).
        temperature_c: f64,
    },
}

/// Geopotential altitude H = r₀h/(r₀ + h) (m) of geometric altitude `altitude_m`.
pub fn geopotential_altitude_m(altitude_m: f64) -> f64 {
    EARTH_RADIUS_M * altitude_m / (EARTH_RADIUS_M + altitude_m)
}

/// ISA temperature at geometric altitude `altitude_m` (°C): 15 °C − L·H in the
/// troposphere, −56.5 °C in the stratosphere (H geopotential).
pub fn isa_temperature_c(altitude_m: f64) -> Result<f64, AtmosphereError> {
    check_altitude(altitude_m)?;
    let h = geopotential_altitude_m(altitude_m).min(TROPOPAUSE_ALTITUDE_M);
    Ok(SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_K_M * h - 273.15)
}

/// ISA static pressure (Pa) at geometric altitude `altitude_m`, with H geopotential:
/// `p = p₀ (1 − L H / T₀)^(g₀ / (L R))` below H = 11 km, and
/// `p = p₁₁ · exp(−g₀ (H − 11 km) / (R T₁₁))` above.
pub fn isa_pressure_pa(altitude_m: f64) -> Result<f64, AtmosphereError> {
    check_altitude(altitude_m)?;
    let altitude_m = geopotential_altitude_m(altitude_m);
    let exponent = STANDARD_GRAVITY_M_S2 / (LAPSE_RATE_K_M * GAS_CONSTANT_AIR_J_KG_K);
    let tropo = |h: f64| {
        SEA_LEVEL_PRESSURE_PA * (1.0 - LAPSE_RATE_K_M * h / SEA_LEVEL_TEMPERATURE_K).powf(exponent)
    };
    if altitude_m <= TROPOPAUSE_ALTITUDE_M {
        Ok(tropo(altitude_m))
    } else {
        let t11_k = SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_K_M * TROPOPAUSE_ALTITUDE_M;
        let p11 = tropo(TROPOPAUSE_ALTITUDE_M);
        Ok(p11
            * (-STANDARD_GRAVITY_M_S2 * (altitude_m - TROPOPAUSE_ALTITUDE_M)
                / (GAS_CONSTANT_AIR_J_KG_K * t11_k))
                .exp())
    }
}

/// Air density (kg/m³) at `altitude_m` (m above mean sea level) and actual air
/// temperature `temperature_c` (°C): ideal gas `ρ = p_ISA(h) / (R (T + 273.15))`.
pub fn air_density_kg_m3(altitude_m: f64, temperature_c: f64) -> Result<f64, AtmosphereError> {
    let t_k = temperature_c + 273.15;
    if !t_k.is_finite() || t_k <= 0.0 {
        return Err(AtmosphereError::InvalidTemperature { temperature_c });
    }
    Ok(isa_pressure_pa(altitude_m)? / (GAS_CONSTANT_AIR_J_KG_K * t_k))
}

/// Air density (kg/m³) of the standard atmosphere itself at `altitude_m`
/// (temperature from [`isa_temperature_c`]).
pub fn isa_density_kg_m3(altitude_m: f64) -> Result<f64, AtmosphereError> {
    air_density_kg_m3(altitude_m, isa_temperature_c(altitude_m)?)
}

fn check_altitude(altitude_m: f64) -> Result<(), AtmosphereError> {
    if altitude_m.is_finite() && (MIN_ALTITUDE_M..=MAX_ALTITUDE_M).contains(&altitude_m) {
        Ok(())
    } else {
        Err(AtmosphereError::AltitudeOutOfRange { altitude_m })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sea_level_standard_density() {
        let rho = air_density_kg_m3(0.0, 15.0).expect("valid");
        assert!(
            (rho / SEA_LEVEL_DENSITY_KG_M3 - 1.0).abs() < 1e-3,
            "rho = {rho}"
        );
    }

    #[test]
    fn tabulated_isa_values() {
        // US Standard Atmosphere 1976, geometric altitude:
        // 1000 m → 1.1117 kg/m³, 5000 m → 0.73643, 11000 m → 0.36480.
        for (h, rho_ref) in [(1000.0, 1.1117), (5000.0, 0.73643), (11000.0, 0.36480)] {
            let rho = isa_density_kg_m3(h).expect("valid");
            assert!(
                (rho / rho_ref - 1.0).abs() < 1e-3,
                "h = {h}: {rho} vs {rho_ref}"
            );
        }
        // Stratosphere, 15 km: 0.19476 kg/m³.
        let rho = isa_density_kg_m3(15_000.0).expect("valid");
        assert!((rho / 0.19476 - 1.0).abs() < 1e-3, "{rho}");
    }

    #[test]
    fn rejects_bad_inputs() {
        assert!(air_density_kg_m3(f64::NAN, 15.0).is_err());
        assert!(air_density_kg_m3(30_000.0, 15.0).is_err());
        assert!(air_density_kg_m3(0.0, -300.0).is_err());
    }
}
