//! The arm's physical parameters (robot-arm/docs/model.md#parameters).

use serde::{Deserialize, Serialize};

use crate::error::{Error, invalid};

/// Every physical parameter of the arm and its motors, in SI units.
///
/// [`Default`] gives the values of robot-arm/docs/model.md#parameters: the
/// paper's Table 3 for the motors and the project's choice of link data
/// (model.md#choices). Arrays are per joint (or per link), index 0
/// being joint (link) 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Link lengths `l1..l4` in m; `l1` is the vertical column below the
    /// shoulder (default 0.3, 0.5, 0.4, 0.3).
    pub link_lengths: [f64; 4],
    /// Link masses `m1..m4` in kg (default 2.0, 1.5, 1.0, 0.5). `m1`, the
    /// column's, does not move and enters no equation; it is kept for
    /// completeness.
    pub link_masses: [f64; 4],
    /// `J1`, the inertia of link 1 about the vertical axis, kg m^2 (default 0.01).
    pub base_inertia: f64,
    /// `Dv`, viscous joint friction, N m s/rad (default 0.05).
    pub viscous_friction: f64,
    /// `Dd`, Coulomb (dry) joint friction, N m (default 0.02).
    pub coulomb_friction: f64,
    /// `eps`, the velocity scale of the smooth sign `tanh(q'/eps)` of the
    /// prediction model's Coulomb friction, rad/s (default 0.01).
    pub friction_smoothing: f64,
    /// `Ra`, armature resistance per motor, ohm (default 6.51).
    pub armature_resistance: [f64; 4],
    /// `KE`, back-EMF constant per motor, V s/rad (default 0.7).
    pub back_emf_constant: [f64; 4],
    /// `KT`, torque constant per motor, N m/A (default 0.5).
    pub torque_constant: [f64; 4],
    /// `Bm`, viscous damping of each motor, N m s/rad (default 64e-4).
    pub motor_damping: [f64; 4],
    /// `Jm`, rotor inertia of each motor, kg m^2 (default 0.2).
    pub motor_inertia: [f64; 4],
    /// `r`, gear ratio per joint, `q = r q_m`, below 1 (default 1/100, 1/100,
    /// 1/10, 1/10).
    pub gear_ratio: [f64; 4],
    /// The magnitude limit of the motor voltages, V (default 24).
    pub voltage_limit: f64,
    /// The magnitude limit of the joint velocities, rad/s (default 400 deg/s).
    pub velocity_limit: f64,
    /// Gravitational acceleration, m/s^2 (default 9.81).
    pub gravity: f64,
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            link_lengths: [0.3, 0.5, 0.4, 0.3],
            link_masses: [2.0, 1.5, 1.0, 0.5],
            base_inertia: 0.01,
            viscous_friction: 0.05,
            coulomb_friction: 0.02,
            friction_smoothing: 0.01,
            armature_resistance: [6.51; 4],
            back_emf_constant: [0.7; 4],
            torque_constant: [0.5; 4],
            motor_damping: [64e-4; 4],
            motor_inertia: [0.2; 4],
            gear_ratio: [0.01, 0.01, 0.1, 0.1],
            voltage_limit: 24.0,
            velocity_limit: 400f64.to_radians(),
            gravity: 9.81,
        }
    }
}

#[derive(Clone, Copy)]
enum Domain {
    Positive,
    NonNegative,
    Finite,
}

fn check(field: &str, value: f64, domain: Domain) -> Result<(), Error> {
    let ok = value.is_finite()
        && match domain {
            Domain::Positive => value > 0.0,
            Domain::NonNegative => value >= 0.0,
            Domain::Finite => true,
        };
    if ok {
        return Ok(());
    }
    let reason = match domain {
        Domain::Positive => "must be positive and finite",
        Domain::NonNegative => "must be non-negative and finite",
        Domain::Finite => "must be finite",
    };
    Err(invalid(field, value, reason))
}

fn check_each(field: &str, values: &[f64; 4], domain: Domain) -> Result<(), Error> {
    for (i, v) in values.iter().enumerate() {
        check(&format!("{field}[{i}]"), *v, domain)?;
    }
    Ok(())
}

impl ArmParams {
    /// The reach `l2 + l3 + l4` of the end-effector from the shoulder, m.
    pub fn reach(&self) -> f64 {
        self.link_lengths[1..].iter().sum()
    }

    /// Checks every parameter; the error names the first field out of its
    /// domain (with its index for arrays).
    ///
    /// # Errors
    /// [`Error::Invalid`] when a length, mass, resistance, torque constant,
    /// gear ratio, smoothing scale or limit is not positive and finite, when
    /// an inertia, friction, damping or back-EMF constant is negative or not
    /// finite, when gravity is not finite, or when the yaw axis would have no
    /// inertia at all (`J1 + Jm1/r1^2 = 0`, singular when the arm points up).
    pub fn validate(&self) -> Result<(), Error> {
        use Domain::*;
        check_each("link_lengths", &self.link_lengths, Positive)?;
        check_each("link_masses", &self.link_masses, Positive)?;
        check("base_inertia", self.base_inertia, NonNegative)?;
        check("viscous_friction", self.viscous_friction, NonNegative)?;
        check("coulomb_friction", self.coulomb_friction, NonNegative)?;
        check("friction_smoothing", self.friction_smoothing, Positive)?;
        check_each("armature_resistance", &self.armature_resistance, Positive)?;
        check_each("back_emf_constant", &self.back_emf_constant, NonNegative)?;
        check_each("torque_constant", &self.torque_constant, Positive)?;
        check_each("motor_damping", &self.motor_damping, NonNegative)?;
        check_each("motor_inertia", &self.motor_inertia, NonNegative)?;
        check_each("gear_ratio", &self.gear_ratio, Positive)?;
        check("voltage_limit", self.voltage_limit, Positive)?;
        check("velocity_limit", self.velocity_limit, Positive)?;
        check("gravity", self.gravity, Finite)?;
        let yaw = self.base_inertia + self.motor_inertia[0] / self.gear_ratio[0].powi(2);
        if yaw <= 0.0 {
            return Err(invalid(
                "base_inertia",
                self.base_inertia,
                "with zero motor inertia on joint 1 the yaw inertia vanishes when the arm points \
                 straight up: give a positive base_inertia",
            ));
        }
        Ok(())
    }

    /// `Jm_i / r_i^2`: each motor's inertia reflected to its joint, kg m^2.
    pub fn reflected_inertia(&self) -> [f64; 4] {
        std::array::from_fn(|i| self.motor_inertia[i] / self.gear_ratio[i].powi(2))
    }

    /// `(Bm_i + KE_i KT_i / Ra_i) / r_i^2`: each motor's damping (mechanical
    /// plus back-EMF) reflected to its joint, N m s/rad.
    pub fn reflected_damping(&self) -> [f64; 4] {
        std::array::from_fn(|i| {
            (self.motor_damping[i]
                + self.back_emf_constant[i] * self.torque_constant[i] / self.armature_resistance[i])
                / self.gear_ratio[i].powi(2)
        })
    }

    /// `KT_i / (Ra_i r_i)`: the joint torque per volt of each motor, N m/V.
    pub fn voltage_gain(&self) -> [f64; 4] {
        std::array::from_fn(|i| {
            self.torque_constant[i] / (self.armature_resistance[i] * self.gear_ratio[i])
        })
    }
}

/// Overrides of some [`ArmParams`] fields, as written in a scenario's
/// `[robot]` or `[plant]` table; every field is optional.
///
/// Units are SI except `velocity_limit_deg_s` (degrees at the edges). Per-joint
/// fields take an array of four values.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamOverrides {
    /// See [`ArmParams::link_lengths`].
    pub link_lengths: Option<[f64; 4]>,
    /// See [`ArmParams::link_masses`].
    pub link_masses: Option<[f64; 4]>,
    /// See [`ArmParams::base_inertia`].
    pub base_inertia: Option<f64>,
    /// See [`ArmParams::viscous_friction`].
    pub viscous_friction: Option<f64>,
    /// See [`ArmParams::coulomb_friction`].
    pub coulomb_friction: Option<f64>,
    /// See [`ArmParams::friction_smoothing`].
    pub friction_smoothing: Option<f64>,
    /// See [`ArmParams::armature_resistance`].
    pub armature_resistance: Option<[f64; 4]>,
    /// See [`ArmParams::back_emf_constant`].
    pub back_emf_constant: Option<[f64; 4]>,
    /// See [`ArmParams::torque_constant`].
    pub torque_constant: Option<[f64; 4]>,
    /// See [`ArmParams::motor_damping`].
    pub motor_damping: Option<[f64; 4]>,
    /// See [`ArmParams::motor_inertia`].
    pub motor_inertia: Option<[f64; 4]>,
    /// See [`ArmParams::gear_ratio`].
    pub gear_ratio: Option<[f64; 4]>,
    /// See [`ArmParams::voltage_limit`].
    pub voltage_limit: Option<f64>,
    /// [`ArmParams::velocity_limit`] in degrees per second.
    pub velocity_limit_deg_s: Option<f64>,
    /// See [`ArmParams::gravity`].
    pub gravity: Option<f64>,
}

impl ParamOverrides {
    /// `base` with the given fields replaced.
    pub fn apply(&self, base: &ArmParams) -> ArmParams {
        let mut p = base.clone();
        macro_rules! set {
            ($($field:ident),*) => { $( if let Some(v) = self.$field { p.$field = v; } )* };
        }
        set!(
            link_lengths,
            link_masses,
            base_inertia,
            viscous_friction,
            coulomb_friction,
            friction_smoothing,
            armature_resistance,
            back_emf_constant,
            torque_constant,
            motor_damping,
            motor_inertia,
            gear_ratio,
            voltage_limit,
            gravity
        );
        if let Some(v) = self.velocity_limit_deg_s {
            p.velocity_limit = v.to_radians();
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_spec_values_and_valid() {
        let p = ArmParams::default();
        p.validate().unwrap();
        assert_eq!(p.reach(), 1.2);
        // Jm / r^2 = 0.2 / 0.01^2 and 0.2 / 0.1^2 (robot-arm/docs/model.md#motors).
        let j = p.reflected_inertia();
        for (got, want) in j.iter().zip([2000.0, 2000.0, 20.0, 20.0]) {
            approx::assert_relative_eq!(*got, want, max_relative = 1e-12);
        }
        approx::assert_relative_eq!(p.velocity_limit, 400.0 * std::f64::consts::PI / 180.0);
    }

    #[test]
    fn validate_names_the_field() {
        let mut p = ArmParams::default();
        p.gear_ratio[2] = -0.1;
        let msg = p.validate().unwrap_err().to_string();
        assert!(msg.contains("gear_ratio[2]"), "{msg}");
        let p = ArmParams {
            viscous_friction: f64::NAN,
            ..ArmParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("viscous_friction")
        );
        let p = ArmParams {
            base_inertia: 0.0,
            motor_inertia: [0.0, 0.2, 0.2, 0.2],
            ..ArmParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("base_inertia")
        );
    }

    #[test]
    fn overrides_replace_only_given_fields() {
        let o = ParamOverrides {
            base_inertia: Some(0.5),
            velocity_limit_deg_s: Some(180.0),
            ..Default::default()
        };
        let p = o.apply(&ArmParams::default());
        assert_eq!(p.base_inertia, 0.5);
        approx::assert_relative_eq!(p.velocity_limit, std::f64::consts::PI);
        assert_eq!(p.link_lengths, ArmParams::default().link_lengths);
    }
}
