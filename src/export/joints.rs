//! The walk as joint trajectories for a controller: per tick the floating base (pelvis position,
//! orientation quaternion), the waist when the trunk turns ([`super::mjcf::WAIST`]) and the ten
//! joints in radians under the model's joint names ([`super::mjcf::JOINTS`]), at the walk's frame
//! rate or resampled to a control rate; and the same as goal positions of a servo per joint
//! ([`ServoMap`], the configuration's `[servo]`, which has no waist: a turning trunk is left out).
//!
//! Resampling is piecewise linear between frames: every resampled angle lies between two written
//! ones, so within every joint limit the written walk keeps, and every resampled speed is a written
//! frame-to-frame speed, so within its speed limit (a cubic would overshoot both).

use crate::config::servo::{Servo, ServoMap};
use crate::export::motion::{joint_names, qpos_of, turns_trunk};
use crate::rundir::Row;

/// Why a trajectory cannot be exported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// `--rate` out of range.
    #[error("invalid --rate {0}: must be a number of ticks per second from 1 to 100000")]
    Rate(f64),
    /// A walk too short to export.
    #[error("the walk has {0} frames: at least 2 are needed")]
    TooShort(usize),
    /// A goal position outside the servo's range.
    #[error(
        "tick {tick} (t = {t:.4} s): {joint} needs servo {id} at {units:.1} units, outside its range [{lo}, {hi}] (servo.{joint})"
    )]
    Range {
        /// Control tick.
        tick: usize,
        /// Its time, s.
        t: f64,
        /// Joint name.
        joint: String,
        /// Servo id.
        id: u8,
        /// The goal, servo units.
        units: f64,
        /// The servo's range.
        lo: i64,
        /// The servo's range.
        hi: i64,
    },
    /// A joint speed the servo cannot follow.
    #[error(
        "tick {tick} (t = {t:.4} s): {joint} moves at {speed:.1}°/s, faster than servo {id}'s {max:.1}°/s (servo.{joint}.max_speed_deg_s): walk it again with `gait.max_joint_speed_deg_s` at most {max:.1}, which refuses a gait that needs more and names it (then a slower `gait.speed_m_s` or shorter `gait.step_length_m`)"
    )]
    Speed {
        /// Control tick.
        tick: usize,
        /// Its time, s.
        t: f64,
        /// Joint name.
        joint: String,
        /// Servo id.
        id: u8,
        /// The speed asked for, °/s.
        speed: f64,
        /// The servo's, °/s.
        max: f64,
    },
}

/// The walk in the model's coordinates, tick by tick.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrajectory {
    /// Time of each tick, s.
    pub t: Vec<f64>,
    /// `qpos` of each tick: base position, base quaternion (w, x, y, z), then the joints of
    /// [`JointTrajectory::joints`] (rad).
    pub q: Vec<Vec<f64>>,
    /// The joints after the base, in `qpos` order: the waist first when the trunk turns, then the
    /// ten of the legs.
    pub joints: Vec<&'static str>,
}

impl JointTrajectory {
    /// The written frames, at the walk's own rate.
    pub fn from_rows(rows: &[Row]) -> Result<Self, ExportError> {
        if rows.len() < 2 {
            return Err(ExportError::TooShort(rows.len()));
        }
        let waist = turns_trunk(rows);
        Ok(Self {
            t: rows.iter().map(|r| r.t).collect(),
            q: rows.iter().map(|r| qpos_of(r, waist)).collect(),
            joints: joint_names(waist),
        })
    }

    /// Resampled at `rate` ticks per second from the first frame to the last, linearly.
    pub fn resample(&self, rate: f64) -> Result<Self, ExportError> {
        if !(rate.is_finite() && (1.0..=100_000.0).contains(&rate)) {
            return Err(ExportError::Rate(rate));
        }
        let (t0, t1) = (self.t[0], self.t[self.t.len() - 1]);
        let n = ((t1 - t0) * rate + 1e-9).floor() as usize + 1;
        let mut out = Self { t: Vec::with_capacity(n), q: Vec::with_capacity(n), joints: self.joints.clone() };
        let mut seg = 0;
        for k in 0..n {
            let t = t0 + k as f64 / rate;
            while seg + 2 < self.t.len() && self.t[seg + 1] <= t {
                seg += 1;
            }
            let (a, b) = (self.t[seg], self.t[seg + 1]);
            let s = ((t - a) / (b - a)).clamp(0.0, 1.0);
            let q = self.q[seg].iter().zip(&self.q[seg + 1]).map(|(a, b)| a + s * (b - a)).collect();
            out.t.push(t);
            out.q.push(q);
        }
        Ok(out)
    }

    /// CSV: `t`, the base (`base_x`, `base_y`, `base_z` in m, `base_qw`…`base_qz`), then the joints
    /// by name, in radians.
    pub fn csv(&self) -> String {
        let mut s = String::from("t,base_x,base_y,base_z,base_qw,base_qx,base_qy,base_qz");
        for j in &self.joints {
            s.push(',');
            s.push_str(j);
        }
        s.push('\n');
        for (t, q) in self.t.iter().zip(&self.q) {
            s.push_str(&crate::rundir::Num(*t).to_string());
            for v in q {
                s.push(',');
                s.push_str(&crate::rundir::Num(*v).to_string());
            }
            s.push('\n');
        }
        s
    }
}

/// Goal positions per tick as CSV (`t`, then one column per joint named `joint@id`, integer
/// units), after checking that every servo can follow every tick.
pub fn servo_goals(map: &ServoMap, traj: &JointTrajectory) -> Result<String, ExportError> {
    // Each joint that has a servo, with its place in `qpos` (the waist has none).
    let servos: Vec<(usize, &str, Servo)> =
        traj.joints.iter().enumerate().filter_map(|(i, j)| map.joints.get(*j).map(|s| (7 + i, *j, *s))).collect();
    let mut s = String::from("t");
    for (_, j, sv) in &servos {
        s.push_str(&format!(",{j}@{}", sv.id));
    }
    s.push('\n');
    for (k, (t, q)) in traj.t.iter().zip(&traj.q).enumerate() {
        s.push_str(&crate::rundir::Num(*t).to_string());
        for &(i, j, sv) in &servos {
            let angle = q[i];
            let units = sv.centre + f64::from(sv.direction) * sv.units_per_rad * angle;
            if !(units >= sv.range[0] as f64 && units <= sv.range[1] as f64) {
                let (lo, hi) = (sv.range[0], sv.range[1]);
                return Err(ExportError::Range { tick: k, t: *t, joint: j.to_string(), id: sv.id, units, lo, hi });
            }
            if k > 0 {
                let speed = ((angle - traj.q[k - 1][i]) / (t - traj.t[k - 1])).abs().to_degrees();
                if speed > sv.max_speed_deg_s * (1.0 + 1e-9) {
                    let max = sv.max_speed_deg_s;
                    return Err(ExportError::Speed { tick: k, t: *t, joint: j.to_string(), id: sv.id, speed, max });
                }
            }
            s.push_str(&format!(",{}", units.round() as i64));
        }
        s.push('\n');
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::servo::Servo;
    use crate::export::motion::NQ;
    use proptest::prelude::*;

    fn walk(n: usize, dt: f64, seed: u64) -> JointTrajectory {
        // Joint angles that wander within ±1 rad, at most 0.05 rad per frame.
        let mut x = seed;
        let mut q = vec![vec![0.0; NQ]; n];
        for k in 1..n {
            let prev = q[k - 1].clone();
            for (v, p) in q[k].iter_mut().zip(prev) {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let step = ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1;
                *v = (p + step).clamp(-1.0, 1.0);
            }
        }
        JointTrajectory { t: (0..n).map(|k| k as f64 * dt).collect(), q, joints: joint_names(false) }
    }

    proptest! {
        /// Resampled at any rate, every value lies within the written range of its coordinate and
        /// every speed within the written walk's largest: the limits it keeps, kept.
        #[test]
        fn resampling_keeps_every_limit(n in 2usize..60, dt in 0.005f64..0.05, rate in 1.0f64..2000.0, seed in any::<u64>()) {
            let w = walk(n, dt, seed);
            let r = w.resample(rate).unwrap();
            prop_assert!((r.t[0] - w.t[0]).abs() < 1e-12);
            prop_assert!(*r.t.last().unwrap() <= w.t[n - 1] + 1e-9);
            for i in 0..NQ {
                let (lo, hi) = w.q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q[i]), b.max(q[i])));
                let vmax = (1..n).map(|k| ((w.q[k][i] - w.q[k - 1][i]) / dt).abs()).fold(0.0, f64::max);
                for k in 0..r.t.len() {
                    prop_assert!(r.q[k][i] >= lo - 1e-12 && r.q[k][i] <= hi + 1e-12);
                    if k > 0 {
                        let v = ((r.q[k][i] - r.q[k - 1][i]) / (r.t[k] - r.t[k - 1])).abs();
                        prop_assert!(v <= vmax * (1.0 + 1e-9) + 1e-9, "speed {v} > {vmax}");
                    }
                }
            }
        }

        /// Servo goals of a walk the servos can follow are within each servo's range, and a servo
        /// too slow for it is refused at the first tick it cannot follow.
        #[test]
        fn servo_goals_keep_range_and_speed(n in 2usize..40, seed in any::<u64>()) {
            let w = walk(n, 0.02, seed);
            let map = ServoMap::default();
            let text = servo_goals(&map, &w).unwrap();
            for line in text.lines().skip(1) {
                for v in line.split(',').skip(1) {
                    let u: i64 = v.parse().unwrap();
                    prop_assert!((0..=1023).contains(&u));
                }
            }
            let slow = ServoMap { joints: map.joints.iter().map(|(k, s)| (k.clone(), Servo { max_speed_deg_s: 1e-3, ..*s })).collect() };
            let moves = (1..n).any(|k| (7..NQ).any(|i| w.q[k][i] != w.q[k - 1][i]));
            match servo_goals(&slow, &w) {
                Err(ExportError::Speed { tick, .. }) => prop_assert!(moves && tick >= 1),
                Ok(_) => prop_assert!(!moves),
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }

    #[test]
    fn a_goal_outside_the_range_names_tick_and_joint() {
        let mut w = walk(3, 0.02, 1);
        w.q[2][7 + 2] = 2.7; // l_knee_pitch far past an AX-12's ±150°
        let map = ServoMap {
            joints: ServoMap::default()
                .joints
                .into_iter()
                .map(|(k, s)| (k, Servo { max_speed_deg_s: 1e9, ..s }))
                .collect(),
        };
        let e = servo_goals(&map, &w).unwrap_err().to_string();
        assert!(e.starts_with("tick 2 (t = 0.0400 s): l_knee_pitch needs servo 3 at"), "{e}");
    }
}
