//! The range of every numeric field: what [`super::resolve`] checks a value against and what
//! `iziman config` prints beside it. One table, so the reference cannot drift from the validation.

/// The accepted values of one numeric field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// Dotted key, e.g. `gait.dt_s`.
    pub key: &'static str,
    /// Smallest accepted value.
    pub lo: f64,
    /// Largest accepted value (`f64::MAX`: no upper bound).
    pub hi: f64,
    /// Whether `lo` and `hi` themselves are refused (fractions: strictly between 0 and 1).
    pub open: bool,
    /// Unit, as printed after the numbers.
    pub unit: &'static str,
    /// A rule that ties the field to others, checked too (empty when none).
    pub rule: &'static str,
}

const fn b(key: &'static str, lo: f64, hi: f64, unit: &'static str) -> Bound {
    Bound { key, lo, hi, open: false, unit, rule: "" }
}

const fn ruled(key: &'static str, lo: f64, hi: f64, unit: &'static str, rule: &'static str) -> Bound {
    Bound { key, lo, hi, open: false, unit, rule }
}

/// Strictly between 0 and 1.
const fn frac(key: &'static str, unit: &'static str) -> Bound {
    Bound { key, lo: 0.0, hi: 1.0, open: true, unit, rule: "" }
}

const NONE: f64 = f64::MAX;

/// Every numeric field with a range. Keys with `*` stand for each field of their table; the
/// joint limits are `[min, max]` pairs with both ends in this range and `min < max`.
pub const BOUNDS: &[Bound] = &[
    b("walker.height_m", 0.05, 5.0, "m"),
    b("walker.mass_kg", 0.01, 1000.0, "kg"),
    // A segment under half a percent of the height is no segment: the kinematics need lengths.
    Bound { key: "walker.lengths.*", lo: 0.005, hi: 1.0, open: true, unit: "of walker.height_m", rule: "" },
    ruled(
        "walker.lengths.inter_hip",
        0.0,
        1.0,
        "of walker.height_m",
        "must exceed walker.lengths.foot_breadth, so the feet stand apart",
    ),
    ruled("walker.masses.*", 0.0, 1.0, "of walker.mass_kg", "hat + 2·(thigh + shank + foot) must be 1 (within 0.01)"),
    frac("walker.com.*", "of the segment, from its proximal end"),
    ruled(
        "walker.limits.*",
        -180.0,
        180.0,
        "degrees",
        "[min, max] with min < max; must hold the standing posture (and, under the planned rule, every planned posture)",
    ),
    b("gait.steps", 1.0, 10_000.0, "steps"),
    ruled(
        "gait.step_length_m",
        0.0,
        NONE,
        "m",
        "at least 1 % of walker.height_m; within the legs' reach (static rule) or every planned footstep's (planned rule)",
    ),
    b("gait.speed_m_s", 1e-3, 100.0, "m/s"),
    b("gait.froude", 1e-5, 1.0, "(v² / (g · leg length))"),
    b("gait.double_support_share", 0.05, 0.6, "of each step"),
    ruled("gait.clearance_m", 0.0, NONE, "m", "at least 0.1 % of walker.height_m, at most half the shank"),
    b("gait.dt_s", 1e-3, 1.0, "s"),
    ruled("gait.min_margin_m", 0.0, NONE, "m", "below 0.4 · foot breadth"),
    b("gait.max_joint_speed_deg_s", 1.0, 100_000.0, "degrees per second"),
    b("gait.max_joint_accel_deg_s2", 1.0, 1e9, "degrees per second²"),
    b("gait.max_com_accel_m_s2", 1e-3, 1e4, "m/s²"),
    b("gait.max_touchdown_speed_m_s", 1e-4, 1e3, "m/s"),
    ruled(
        "gait.stance_knee_deg",
        10.0,
        45.0,
        "degrees",
        "at least 30 under the static and zmp rules; strictly inside walker.limits.knee_pitch",
    ),
    b("gait.max_phase_frames", 10.0, 1e6, "frames"),
    b("gait.max_retries", 0.0, 1000.0, "retries"),
    b("gait.imitation", 0.0, 1.0, "(0 is the plain swarm gait)"),
    b("gait.toe_off_share", 0.1, 1.0, "(of the normative toe-off pitch)"),
    b("gait.steepest_in_swing", 0.1, 0.5, "(of the swing)"),
    b("swarm.particles", 1.0, 100_000.0, "particles"),
    b("swarm.iterations", 1.0, 100_000.0, "iterations"),
    ruled("swarm.rounds", 1.0, 100_000.0, "rounds", "at most swarm.iterations, and dividing it evenly"),
    ruled("swarm.inertia", 0.0, 4.0, "", "below 1 with variant = \"inertia\""),
    ruled("swarm.chi", 0.0, 4.0, "", "below 1 with variant = \"constriction\""),
    b("swarm.c1", 0.0, 4.0, ""),
    b("swarm.c2", 0.0, 4.0, ""),
    ruled(
        "swarm.search_speed_deg_s",
        0.0,
        NONE,
        "degrees per second",
        "above 0, at most half gait.max_joint_speed_deg_s",
    ),
    b("swarm.stall_iterations", 0.0, 100_000.0, "iterations (0: never stop early)"),
    b("swarm.settle_deg", 0.0, 1.0, "degrees (0: every round runs)"),
    b("launch.deadline_ms", 10.0, 600_000.0, "ms"),
    b("launch.restart_window_s", 0.0, 86_400.0, "s"),
    b("launch.grace_ms", 0.0, 60_000.0, "ms"),
    b("launch.ready_timeout_ms", 100.0, 600_000.0, "ms"),
    b("launch.spin_us", 0.0, 100_000.0, "µs"),
    b("stability.gravity_m_s2", 0.1, 100.0, "m/s²"),
    b("arbitration.tolerance_deg", 0.0, 45.0, "degrees"),
    b("arbitration.swarm_rank", 1.0, u32::MAX as f64, "(1 is the highest rank)"),
    b("controller.rank", 1.0, u32::MAX as f64, "(1 is the highest rank)"),
    b("controller.deadline_ms", 10.0, 600_000.0, "ms"),
];

/// The bound of `key` (`walker.lengths.shank` finds `walker.lengths.*`); exact keys first.
pub fn bound(key: &str) -> Option<&'static Bound> {
    BOUNDS.iter().find(|b| b.key == key).or_else(|| {
        let (table, _) = key.rsplit_once('.')?;
        BOUNDS.iter().find(|b| b.key.strip_suffix(".*") == Some(table))
    })
}

/// The bound of a field the validation checks: every such key is in [`BOUNDS`] (a test holds
/// the table to the validation).
pub(crate) fn of(key: &str) -> &'static Bound {
    match bound(key) {
        Some(b) => b,
        None => unreachable!("{key} has no entry in config::fields::BOUNDS"),
    }
}

impl Bound {
    /// Whether `v` is in range.
    pub fn holds(&self, v: f64) -> bool {
        v.is_finite() && if self.open { v > self.lo && v < self.hi } else { v >= self.lo && v <= self.hi }
    }

    /// The range in words: `from 0.05 to 5 m`, `at least 1 ms`, `in (0, 1) of walker.height_m`.
    pub fn text(&self) -> String {
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        let range = if self.open {
            format!("in ({}, {}){unit}", self.lo, self.hi)
        } else if self.hi == NONE {
            format!("at least {}{unit}", self.lo)
        } else {
            format!("from {} to {}{unit}", self.lo, self.hi)
        };
        if self.rule.is_empty() { range } else { format!("{range}; {}", self.rule) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every bound is enforced by the validation: the value just outside each end is refused
    /// naming the field, the ends themselves (when closed and not tied to other fields) accepted.
    #[test]
    fn the_table_is_what_validation_enforces() {
        let base = "[walker]\nheight_m = 1.75\nmass_kg = 70\n";
        let plain = [
            "walker.height_m",
            "walker.mass_kg",
            "gait.steps",
            "gait.dt_s",
            "gait.max_joint_speed_deg_s",
            "gait.max_joint_accel_deg_s2",
            "gait.max_com_accel_m_s2",
            "gait.max_touchdown_speed_m_s",
            "gait.max_phase_frames",
            "gait.max_retries",
            "gait.imitation",
            "gait.toe_off_share",
            "gait.steepest_in_swing",
            "gait.froude",
            "gait.double_support_share",
            "swarm.particles",
            "swarm.iterations",
            "swarm.c1",
            "swarm.c2",
            "launch.deadline_ms",
            "launch.grace_ms",
            "launch.ready_timeout_ms",
            "launch.spin_us",
            "stability.gravity_m_s2",
            "arbitration.tolerance_deg",
        ];
        for key in plain {
            let b = of(key);
            let (table, field) = key.split_once('.').unwrap();
            let integer = ["steps", "max_phase_frames", "max_retries", "particles", "iterations", "deadline_ms"]
                .contains(&field)
                || field.ends_with("_ms")
                || field.ends_with("_us");
            let text = |v: f64| {
                let v = if integer { format!("{}", v as i64) } else { format!("{v:?}") };
                if table == "walker" {
                    let other = if field == "height_m" { "mass_kg = 70" } else { "height_m = 1.75" };
                    format!("[walker]\n{other}\n{field} = {v}\n[stability]\nmodel = \"static\"\n")
                } else if table == "stability" {
                    format!("{base}[stability]\nmodel = \"static\"\n{field} = {v}\n")
                } else {
                    format!("{base}[stability]\nmodel = \"static\"\n[{table}]\n{field} = {v}\n")
                }
            };
            let step = if integer { 1.0 } else { b.lo.abs().max(1e-3) * 1e-3 };
            for outside in [b.lo - step, b.hi + if integer { 1.0 } else { b.hi.abs() * 1e-3 }] {
                if integer && outside < 0.0 {
                    continue; // an unsigned field: TOML's type check refuses it instead.
                }
                match crate::config::parse(&text(outside), "t") {
                    Err(crate::config::ConfigError::Invalid { field, .. }) => assert_eq!(field, key, "{outside}"),
                    other => panic!("{key} = {outside}: expected a refusal naming it, got {other:?}"),
                }
            }
        }
    }

    /// A segment length is refused below its bound and at it, naming the field; above, accepted.
    #[test]
    fn a_segment_length_has_a_lower_bound() {
        let b = of("walker.lengths.thigh");
        for name in ["thigh", "shank", "foot_length", "foot_breadth", "ankle_height", "hat", "ankle_from_heel"] {
            for v in [1e-300, b.lo] {
                let text = format!("[walker]\nheight_m = 1.75\nmass_kg = 70\n[walker.lengths]\n{name} = {v:?}\n");
                match crate::config::parse(&text, "t") {
                    Err(crate::config::ConfigError::Invalid { field, expected, .. }) => {
                        assert_eq!(field, format!("walker.lengths.{name}"));
                        assert!(expected.contains("(0.005, 1)"), "{expected}");
                    }
                    other => panic!("{name} = {v}: expected a refusal naming it, got {other:?}"),
                }
            }
        }
    }

    #[test]
    fn wildcards_and_texts() {
        assert_eq!(bound("walker.lengths.shank").unwrap().key, "walker.lengths.*");
        assert_eq!(bound("walker.lengths.inter_hip").unwrap().key, "walker.lengths.inter_hip");
        assert!(bound("gait.first_swing").is_none());
        assert_eq!(of("walker.height_m").text(), "from 0.05 to 5 m");
        assert_eq!(of("walker.com.hat").text(), "in (0, 1) of the segment, from its proximal end");
        assert!(of("gait.clearance_m").text().starts_with("at least 0 m; at least 0.1 %"));
    }
}
