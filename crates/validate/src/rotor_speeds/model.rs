//! The model the chain runs: [`ValidationModel`], built from parameters or a vehicle file.

use super::*;

/// Everything the chain needs: airframe (mass, inertia, drag), mixer (geometry, spins,
/// torque ratio), rotor model (C_T, diameter) and environment (density, wind).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValidationModel {
    /// Rigid body and drag.
    pub airframe: Airframe,
    /// Control allocation.
    pub mixer: Mixer,
    /// Per-rotor model.
    pub rotor: RotorModel,
    /// Air density and wind (the logs carry no wind: use zero).
    pub env: Environment,
    /// Airspeed correction of the rotor's thrust–speed relation
    /// ([`InflowThrust::STATIC`]: none, the rotor model's static C_T alone).
    pub inflow: InflowThrust,
    /// Aerodynamic moment on the airframe ([`AeroMoment::NONE`]: none).
    pub aero_moment: AeroMoment,
    /// Polar inertia of one rotor about its shaft \[kg·m²\] (the vehicle file's
    /// `propeller.rotor_inertia_kg_m2`; 0: none). Only the pack-voltage chain on measured
    /// rotor speeds uses it ([`crate::pack_voltage::PackLoad::from_log`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rotor_inertia_kg_m2: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Slope ∂C_T/∂J of an APC table's axial-flight data: least squares of C_T against J over
/// the rows with 0 ≤ J ≤ `j_max` of the blocks with rpm in `rpm_range`. The APC tables
/// are axial only, so they give no k_μ. None if fewer than 3 rows qualify.
pub fn apc_ct_per_j(
    table: &sortie_logs::apc::PropTable,
    rpm_range: [f64; 2],
    j_max: f64,
) -> Option<f64> {
    let pts: Vec<(f64, f64)> = table
        .blocks
        .iter()
        .filter(|b| b.rpm >= rpm_range[0] && b.rpm <= rpm_range[1])
        .flat_map(|b| b.rows.iter())
        .filter(|r| r.j >= 0.0 && r.j <= j_max && r.ct.is_finite())
        .map(|r| (r.j, r.ct))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let (x, y): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
    line_fit(&x, &y).map(|l| l.slope)
}

impl ValidationModel {
    /// The NeuroBEM airframe ([`Airframe::neurobem`]) with a rectangular quad mixer in
    /// NeuroBEM's rotor order ([`NEUROBEM_ORDER`]: rotor i at (±x, ±y)) with
    /// `rotor_xy_m` = (|x|, |y|) (m) — (l/√2, l/√2) for a quad-X of arm length l — spins
    /// `spins`, torque-to-thrust ratio c (m), rotor model `rotor`, no wind, density
    /// `rho_kg_m3`.
    pub fn neurobem(
        rotor: RotorModel,
        rotor_xy_m: [f64; 2],
        spins: [SpinDirection; 4],
        torque_to_thrust_m: f64,
        drag: DragModel,
        rho_kg_m3: f64,
    ) -> Result<Self, ValidationError> {
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(ValidationError::InvalidParameter {
                name: "rho_kg_m3",
                value: rho_kg_m3,
            });
        }
        check_xy(rotor_xy_m)?;
        let rotors = std::array::from_fn(|i| {
            let corner = NEUROBEM_ORDER[i].position_m(1.0);
            RotorPlacement {
                position_m: [
                    corner[0].signum() * rotor_xy_m[0],
                    corner[1].signum() * rotor_xy_m[1],
                ],
                spin: spins[i],
            }
        });
        Ok(Self {
            airframe: Airframe::neurobem(drag),
            mixer: Mixer::new(rotors, torque_to_thrust_m)?,
            rotor,
            env: Environment {
                wind_m_s: [0.0; 3],
                rho_kg_m3,
            },
            inflow: InflowThrust::STATIC,
            aero_moment: AeroMoment::NONE,
            rotor_inertia_kg_m2: 0.0,
        })
    }

    /// The chain of a vehicle file as is: its airframe (mass, inertia, drag), its mixer
    /// ([`FlightVehicle::mixer`]: rectangular hubs, spins, yaw ratio — default the rotor's
    /// hover Q/T at `rho_kg_m3`), its aerodynamic moment, and its rotor model with its
    /// airspeed terms ([`RotorModel::inflow`]); no wind. The vehicle's rotor order must
    /// be the log's ([`NEUROBEM_ORDER`]); the caller checks that.
    pub fn from_vehicle(vehicle: &FlightVehicle, rho_kg_m3: f64) -> Result<Self, ValidationError> {
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(ValidationError::InvalidParameter {
                name: "rho_kg_m3",
                value: rho_kg_m3,
            });
        }
        let hover_n = vehicle.airframe.mass_kg * GRAVITY_M_S2 / 4.0;
        let mixer = vehicle
            .mixer(hover_n, rho_kg_m3)
            .map_err(ValidationError::Vehicle)?
            .with_aero_moment(AeroMoment::NONE);
        Ok(Self {
            airframe: vehicle.airframe,
            mixer,
            rotor: vehicle.rotor,
            env: Environment {
                wind_m_s: [0.0; 3],
                rho_kg_m3,
            },
            inflow: vehicle.rotor.inflow,
            aero_moment: vehicle.aero_moment,
            rotor_inertia_kg_m2: vehicle.rotor_inertia_kg_m2,
        })
    }

    /// The rotor model with this model's airspeed terms: [`Self::rotor`] with its
    /// [`RotorModel::inflow`] replaced by [`Self::inflow`]. All the rotor physics of the
    /// chain is [`RotorModel`]'s.
    pub fn effective_rotor(&self) -> RotorModel {
        RotorModel {
            inflow: self.inflow,
            ..self.rotor
        }
    }

    /// Inflow change V_in (m/s) of [`InflowThrust`] for a rotor producing `thrust_n`.
    pub(super) fn inflow_change_mps(&self, thrust_n: f64, v_perp_mps: f64, v_par_mps: f64) -> f64 {
        self.effective_rotor().inflow_change_mps(
            thrust_n,
            v_perp_mps,
            v_par_mps,
            self.env.rho_kg_m3,
        )
    }

    /// Thrust (N) of one rotor at speed `omega_rad_s` with airspeed components
    /// `v_perp_mps` (into the disk) and `v_par_mps` (in plane):
    /// [`RotorModel::thrust_at_omega_n`] of [`Self::effective_rotor`]; never negative.
    pub fn rotor_thrust_n(&self, omega_rad_s: f64, v_perp_mps: f64, v_par_mps: f64) -> f64 {
        self.effective_rotor().thrust_at_omega_n(
            omega_rad_s,
            v_perp_mps,
            v_par_mps,
            self.env.rho_kg_m3,
        )
    }

    /// Rotor speed (rad/s) giving thrust `thrust_n` (N, ≥ 0) at the given airspeed:
    /// [`RotorModel::evaluate`]'s Ω of [`Self::effective_rotor`] (the inverse of
    /// [`Self::rotor_thrust_n`]).
    pub fn rotor_omega_rad_s(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
    ) -> Result<f64, RotorError> {
        Ok(self
            .effective_rotor()
            .evaluate(thrust_n, v_perp_mps, v_par_mps, self.env.rho_kg_m3)?
            .omega_rad_s)
    }

    /// (|x|, |y|) of rotor 1 (m): half the longitudinal and lateral rotor spacing.
    pub fn rotor_xy_m(&self) -> [f64; 2] {
        self.mixer.rotors()[0].position_m.map(f64::abs)
    }

    /// Distance of rotor 1 from the centre (m) (the arm length of a quad-X).
    pub fn arm_length_m(&self) -> f64 {
        let [x, y] = self.rotor_xy_m();
        x.hypot(y)
    }

    /// Spin directions of the four rotors.
    pub fn spins(&self) -> [SpinDirection; 4] {
        self.mixer.rotors().map(|r| r.spin)
    }

    /// This model with the rotors moved to (±x, ±y) = `rotor_xy_m` (keeping each
    /// rotor's quadrant), spins `spins` and torque ratio `torque_to_thrust_m` (other
    /// fields unchanged).
    pub fn with_geometry(
        &self,
        rotor_xy_m: [f64; 2],
        spins: [SpinDirection; 4],
        torque_to_thrust_m: f64,
    ) -> Result<Self, ValidationError> {
        check_xy(rotor_xy_m)?;
        let old = self.mixer.rotors();
        let rotors = std::array::from_fn(|i| RotorPlacement {
            position_m: [
                old[i].position_m[0].signum() * rotor_xy_m[0],
                old[i].position_m[1].signum() * rotor_xy_m[1],
            ],
            spin: spins[i],
        });
        Ok(Self {
            mixer: Mixer::new(rotors, torque_to_thrust_m)?,
            ..*self
        })
    }
}

pub(super) fn check_xy(rotor_xy_m: [f64; 2]) -> Result<(), ValidationError> {
    for (name, v) in [("rotor_x_m", rotor_xy_m[0]), ("rotor_y_m", rotor_xy_m[1])] {
        if !(v.is_finite() && v > 0.0) {
            return Err(ValidationError::InvalidParameter { name, value: v });
        }
    }
    Ok(())
}
