//! The `[servo]` section: the servo driving each joint on a robot, for `iziman export --to
//! servo`; Dynamixel AX-12s (Bioloid) where the file says nothing.

use serde::{Deserialize, Serialize};

pub use crate::model::joint::DOF_NAMES as JOINTS;

/// One servo: which id drives the joint, and how its units map to the joint angle:
/// `units = centre + direction · units_per_rad · angle`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Servo {
    /// Servo id on the bus.
    pub id: u8,
    /// Units at joint angle 0.
    pub centre: f64,
    /// `1` or `-1`: whether the servo's units grow with the joint angle.
    pub direction: i8,
    /// Units per radian.
    pub units_per_rad: f64,
    /// The servo's goal positions, `[min, max]` units.
    pub range: [i64; 2],
    /// The servo's largest speed, degrees per second.
    pub max_speed_deg_s: f64,
}

/// A servo per joint, by the model's joint names (`l_hip_roll`, …).
#[derive(Debug, Clone, PartialEq)]
pub struct ServoMap {
    /// The servos, by joint name.
    pub joints: std::collections::BTreeMap<String, Servo>,
}

/// Dynamixel AX-12 (Bioloid): 0–1023 over 300°, centre 512, 59 rpm (354°/s) at 12 V.
pub const AX12: Servo = Servo {
    id: 0,
    centre: 512.0,
    direction: 1,
    units_per_rad: 1023.0 / (300.0 * std::f64::consts::PI / 180.0),
    range: [0, 1023],
    max_speed_deg_s: 354.0,
};

impl Default for ServoMap {
    /// AX-12s with ids 1 to 10 in [`JOINTS`] order.
    fn default() -> Self {
        Self {
            joints: JOINTS
                .iter()
                .enumerate()
                .map(|(i, j)| (j.to_string(), Servo { id: i as u8 + 1, ..AX12 }))
                .collect(),
        }
    }
}

impl ServoMap {
    /// The default map with the configuration's `[servo.JOINT]` entries in place of its own,
    /// checked.
    pub fn with(given: &std::collections::BTreeMap<String, Servo>) -> Result<Self, crate::config::error::ConfigError> {
        let mut m = Self::default();
        for (k, v) in given {
            m.joints.insert(k.clone(), *v);
        }
        m.validate()?;
        Ok(m)
    }

    /// Checks the map: every joint once, a direction of ±1, positive units and speed, a range.
    pub fn validate(&self) -> Result<(), crate::config::error::ConfigError> {
        let bad = |f: String, v: String, e: &str| crate::config::error::ConfigError::Invalid {
            field: f,
            value: v,
            expected: e.into(),
        };
        for key in self.joints.keys() {
            if !JOINTS.contains(&key.as_str()) {
                return Err(bad(
                    "servo".into(),
                    key.clone(),
                    "must be a joint: l_hip_roll, l_hip_pitch, l_knee_pitch, l_ankle_pitch, l_ankle_roll, r_…",
                ));
            }
        }
        for j in JOINTS {
            let f = |k: &str| format!("servo.{j}.{k}");
            let Some(s) = self.joints.get(j) else {
                return Err(bad(format!("servo.{j}"), "missing".into(), "every joint needs a servo"));
            };
            if s.direction != 1 && s.direction != -1 {
                return Err(bad(f("direction"), s.direction.to_string(), "must be 1 or -1"));
            }
            if !(s.units_per_rad.is_finite() && s.units_per_rad > 0.0) {
                return Err(bad(f("units_per_rad"), s.units_per_rad.to_string(), "must be a finite number > 0"));
            }
            if !(s.max_speed_deg_s.is_finite() && s.max_speed_deg_s > 0.0) {
                return Err(bad(f("max_speed_deg_s"), s.max_speed_deg_s.to_string(), "must be a finite number > 0"));
            }
            if s.range[0] >= s.range[1] || !s.centre.is_finite() {
                return Err(bad(f("range"), format!("{:?}", s.range), "must be [min, max] with min < max"));
            }
        }
        Ok(())
    }
}
