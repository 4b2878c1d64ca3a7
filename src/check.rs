//! `iziman check DIR`: validates a run directory against every per-frame invariant of GAIT.md.
//!
//! It trusts nothing the generator computed: it reads the written points and angles, and the
//! walker's lengths, masses and limits from `summary.json`, then recomputes the segment lengths,
//! the COM (its own mass-weighted sum, not [`crate::kinematics`]), the support polygon and the
//! margin. Only the polygon geometry is shared with the generator; it is checked against a brute
//! force reference by property tests.

use std::path::Path;

use serde_json::Value;

use crate::kinematics::Vec3;
use crate::output::HEADER;
use crate::polygon::{P2, sole_corners, support_polygon};

/// Tolerance of GAIT.md for lengths and positions, m.
pub const TOL: f64 = 1e-6;

/// One broken invariant.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Finding {
    /// Frame (or -1 for the whole run).
    pub frame: i64,
    /// GAIT.md invariant number, 1 to 7.
    pub invariant: u8,
    /// What is wrong.
    pub what: String,
    /// The offending value.
    pub value: f64,
}

/// Why a directory could not be checked at all.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// A file is missing or unreadable.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A file does not have the expected form.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

#[derive(Debug, Clone)]
struct Spec {
    thigh: f64,
    shank: f64,
    foot_length: f64,
    foot_breadth: f64,
    ankle_height: f64,
    heel_to_ankle: f64,
    inter_hip: f64,
    hat: f64,
    masses: [f64; 4],
    com: [f64; 3],
    limits: [[f64; 2]; 5],
    dt: f64,
    min_margin: f64,
    max_step_deg: f64,
    step_length: f64,
    steps: usize,
    /// Gravity when the run was judged by the ZMP rule (`stability.model = "zmp"`).
    zmp_gravity: Option<f64>,
}

fn num(v: &Value, path: &[&str], file: &str) -> Result<f64, CheckError> {
    let mut cur = v;
    for p in path {
        cur = cur
            .get(p)
            .ok_or_else(|| CheckError::Format { path: file.into(), message: format!("missing {}", path.join(".")) })?;
    }
    cur.as_f64()
        .ok_or_else(|| CheckError::Format { path: file.into(), message: format!("{} is not a number", path.join(".")) })
}

fn spec(v: &Value, file: &str) -> Result<Spec, CheckError> {
    let n = |p: &[&str]| num(v, p, file);
    let lim = |name: &str| -> Result<[f64; 2], CheckError> {
        let a = v["walker"]["joint_limits_deg"][name].as_array().filter(|a| a.len() == 2).ok_or_else(|| {
            CheckError::Format { path: file.into(), message: format!("missing walker.joint_limits_deg.{name}") }
        })?;
        Ok([a[0].as_f64().unwrap_or(f64::NAN), a[1].as_f64().unwrap_or(f64::NAN)])
    };
    let max_speed = n(&["gait", "max_joint_speed_deg_s"])?;
    let dt = n(&["dt_s"])?;
    Ok(Spec {
        thigh: n(&["walker", "thigh_m"])?,
        shank: n(&["walker", "shank_m"])?,
        foot_length: n(&["walker", "foot_length_m"])?,
        foot_breadth: n(&["walker", "foot_breadth_m"])?,
        ankle_height: n(&["walker", "ankle_height_m"])?,
        heel_to_ankle: n(&["walker", "heel_to_ankle_m"])?,
        inter_hip: n(&["walker", "inter_hip_m"])?,
        hat: n(&["walker", "hat_m"])?,
        masses: [
            n(&["walker", "mass_fractions", "hat"])?,
            n(&["walker", "mass_fractions", "thigh"])?,
            n(&["walker", "mass_fractions", "shank"])?,
            n(&["walker", "mass_fractions", "foot"])?,
        ],
        com: [
            n(&["walker", "com_fractions", "hat"])?,
            n(&["walker", "com_fractions", "thigh"])?,
            n(&["walker", "com_fractions", "shank"])?,
        ],
        limits: [lim("hip_pitch")?, lim("hip_roll")?, lim("knee_pitch")?, lim("ankle_pitch")?, lim("ankle_roll")?],
        dt,
        min_margin: n(&["gait", "min_margin_m"])?,
        max_step_deg: max_speed * dt,
        step_length: n(&["gait", "step_length_m"])?,
        steps: n(&["gait", "steps"])? as usize,
        zmp_gravity: match v["stability"]["model"].as_str() {
            Some("zmp") => Some(n(&["stability", "gravity_m_s2"])?),
            _ => None,
        },
    })
}

/// One row of `trajectory.csv`, as written.
#[derive(Debug, Clone)]
pub struct Row {
    /// Frame number.
    pub frame: i64,
    /// Time, s.
    pub t: f64,
    /// `double` or `single`.
    pub phase: String,
    /// `left`, `right` or `both`.
    pub support: String,
    /// Pelvis, neck, then left hip, knee, ankle, heel, toe, then the same on the right.
    pub p: [Vec3; 12],
    /// The ten joint angles in CSV order, degrees.
    pub angles: [f64; 10],
    /// COM.
    pub com: Vec3,
    /// Margin, m.
    pub margin: f64,
}

/// The support polygon of a written row, from its written sole points (`None` for a support
/// that is not `left`, `right` or `both`).
pub fn support_of(r: &Row, foot_breadth: f64) -> Option<crate::polygon::Polygon> {
    let sole = |b: usize| sole_corners(&r.p[b + HEEL], &r.p[b + TOE], foot_breadth);
    let soles: Vec<[P2; 4]> = match r.support.as_str() {
        "left" => vec![sole(L)],
        "right" => vec![sole(R)],
        "both" => vec![sole(L), sole(R)],
        _ => return None,
    };
    Some(support_polygon(&soles))
}

/// Reads a run's `trajectory.csv`.
pub fn read_trajectory(dir: &Path) -> Result<Vec<Row>, CheckError> {
    let path = dir.join("trajectory.csv");
    let text =
        std::fs::read_to_string(&path).map_err(|source| CheckError::Io { path: path.display().to_string(), source })?;
    parse_rows(&text, "trajectory.csv")
}

/// Index of the left hip in [`Row::p`]; the right leg starts at [`R`].
pub const L: usize = 2;
/// Index of the right hip in [`Row::p`].
pub const R: usize = 7;
/// Offsets within a leg.
pub const HIP: usize = 0;
/// Knee offset.
pub const KNEE: usize = 1;
/// Ankle offset.
pub const ANKLE: usize = 2;
/// Heel offset.
pub const HEEL: usize = 3;
/// Toe offset.
pub const TOE: usize = 4;

fn parse_rows(text: &str, file: &str) -> Result<Vec<Row>, CheckError> {
    let mut lines = text.lines();
    let header = lines.next().ok_or_else(|| CheckError::Format { path: file.into(), message: "empty file".into() })?;
    if !header.starts_with(HEADER) {
        return Err(CheckError::Format {
            path: file.into(),
            message: "the header does not start with GAIT.md's columns".into(),
        });
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let c: Vec<&str> = line.split(',').collect();
        let bad = |m: String| CheckError::Format { path: file.into(), message: format!("line {}: {m}", i + 2) };
        if c.len() < 55 {
            return Err(bad(format!("{} columns, expected at least 55", c.len())));
        }
        let f = |k: usize| -> Result<f64, CheckError> {
            c[k].parse::<f64>().map_err(|_| bad(format!("column {} is {:?}, not a number", k + 1, c[k])))
        };
        let mut p = [Vec3::zeros(); 12];
        for (k, pt) in p.iter_mut().enumerate() {
            *pt = Vec3::new(f(4 + 3 * k)?, f(5 + 3 * k)?, f(6 + 3 * k)?);
        }
        let mut angles = [0.0; 10];
        for (k, a) in angles.iter_mut().enumerate() {
            *a = f(40 + k)?;
        }
        rows.push(Row {
            frame: c[0].parse().map_err(|_| bad(format!("frame {:?} is not an integer", c[0])))?,
            t: f(1)?,
            phase: c[2].to_string(),
            support: c[3].to_string(),
            p,
            angles,
            com: Vec3::new(f(50)?, f(51)?, f(52)?),
            margin: f(53)?,
        });
    }
    Ok(rows)
}

fn com_of(s: &Spec, r: &Row) -> Vec3 {
    let [mh, mt, ms, mf] = s.masses;
    let p = &r.p;
    let mut sum = (p[0] + (p[1] - p[0]) * s.com[0]) * mh;
    for b in [L, R] {
        sum += (p[b + HIP] + (p[b + KNEE] - p[b + HIP]) * s.com[1]) * mt;
        sum += (p[b + KNEE] + (p[b + ANKLE] - p[b + KNEE]) * s.com[2]) * ms;
        sum += (p[b + ANKLE] + p[b + HEEL] + p[b + TOE]) / 3.0 * mf;
    }
    sum / (mh + 2.0 * (mt + ms + mf))
}

/// Checks a run directory; returns every finding (empty when every invariant holds).
pub fn check_dir(dir: &Path) -> Result<Vec<Finding>, CheckError> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|source| CheckError::Io { path: path.display().to_string(), source })
    };
    let summary: Value = serde_json::from_str(&read("summary.json")?)
        .map_err(|e| CheckError::Format { path: "summary.json".into(), message: e.to_string() })?;
    let s = spec(&summary, "summary.json")?;
    let rows = parse_rows(&read("trajectory.csv")?, "trajectory.csv")?;
    Ok(check_rows(&s, &rows))
}

fn check_rows(s: &Spec, rows: &[Row]) -> Vec<Finding> {
    let mut out = Vec::new();
    let mut add =
        |frame: i64, invariant: u8, what: String, value: f64| out.push(Finding { frame, invariant, what, value });
    if rows.is_empty() {
        add(-1, 6, "no frames".into(), 0.0);
        return out;
    }
    let heel_ankle = (s.heel_to_ankle.powi(2) + s.ankle_height.powi(2)).sqrt();
    let toe_ankle = ((s.foot_length - s.heel_to_ankle).powi(2) + s.ankle_height.powi(2)).sqrt();
    let names = ["hip_pitch", "hip_roll", "knee_pitch", "ankle_pitch", "ankle_roll"];
    for (i, r) in rows.iter().enumerate() {
        let fr = r.frame;
        // 3: finite values and limits.
        let finite = r.p.iter().all(|v| v.iter().all(|c| c.is_finite()))
            && r.angles.iter().all(|a| a.is_finite())
            && r.com.iter().all(|c| c.is_finite())
            && r.margin.is_finite()
            && r.t.is_finite();
        if !finite {
            add(fr, 3, "a non-finite value".into(), f64::NAN);
            continue;
        }
        if r.frame != i as i64 {
            add(fr, 6, format!("frame number out of sequence at row {i}"), r.frame as f64);
        }
        if (r.t - r.frame as f64 * s.dt).abs() > 1e-9 {
            add(fr, 6, "t is not frame · dt".into(), r.t);
        }
        for (k, a) in r.angles.iter().enumerate() {
            let [lo, hi] = s.limits[k % 5];
            if *a < lo - 1e-9 || *a > hi + 1e-9 {
                add(
                    fr,
                    3,
                    format!("{}_{} = {a}° outside [{lo}, {hi}]", if k < 5 { "l" } else { "r" }, names[k % 5]),
                    *a,
                );
            }
        }
        // 2: segment lengths.
        let mut seg = |name: &str, a: Vec3, b: Vec3, len: f64| {
            let d = (a - b).norm();
            if (d - len).abs() > TOL {
                add(fr, 2, format!("{name} is {d} m, expected {len} m"), d);
            }
        };
        seg("pelvis-neck", r.p[0], r.p[1], s.hat);
        seg("hip-hip", r.p[L + HIP], r.p[R + HIP], s.inter_hip);
        seg("pelvis-l_hip", r.p[0], r.p[L + HIP], 0.5 * s.inter_hip);
        seg("pelvis-r_hip", r.p[0], r.p[R + HIP], 0.5 * s.inter_hip);
        for (b, side) in [(L, "l"), (R, "r")] {
            seg(&format!("{side} thigh"), r.p[b + HIP], r.p[b + KNEE], s.thigh);
            seg(&format!("{side} shank"), r.p[b + KNEE], r.p[b + ANKLE], s.shank);
            seg(&format!("{side} heel-toe"), r.p[b + HEEL], r.p[b + TOE], s.foot_length);
            seg(&format!("{side} ankle-heel"), r.p[b + ANKLE], r.p[b + HEEL], heel_ankle);
            seg(&format!("{side} ankle-toe"), r.p[b + ANKLE], r.p[b + TOE], toe_ankle);
        }
        // 1: COM and stability.
        let com = com_of(s, r);
        let dc = (com - r.com).norm();
        if dc > TOL {
            add(fr, 1, format!("written COM is {dc} m from the COM recomputed from the points"), dc);
        }
        let Some(poly) = support_of(r, s.foot_breadth) else {
            add(fr, 1, format!("support {:?} is not left, right or both", r.support), 0.0);
            continue;
        };
        let expected_phase = if r.support == "both" { "double" } else { "single" };
        if r.phase != expected_phase {
            add(fr, 1, format!("phase {:?} with support {:?}", r.phase, r.support), 0.0);
        }
        let margin = poly.margin([com.x, com.y]);
        match s.zmp_gravity {
            // Dynamic stability: the cart-table ZMP, from this frame's COM and the two before
            // it (the walker stood still before frame 0).
            Some(g) => {
                let c = |k: usize| rows[k].com;
                let (c1, c2) = (c(i.saturating_sub(1)), c(i.saturating_sub(2)));
                let a = (r.com - 2.0 * c1 + c2) / (s.dt * s.dt);
                let zmp = [r.com.x - r.com.z / g * a.x, r.com.y - r.com.z / g * a.y];
                let zm = poly.margin(zmp);
                if zm < s.min_margin - 1e-9 {
                    add(fr, 1, format!("ZMP margin {zm} m below min_margin {} m", s.min_margin), zm);
                }
            }
            None if margin < s.min_margin - 1e-9 => {
                add(fr, 1, format!("margin {margin} m below min_margin {} m", s.min_margin), margin);
            }
            None => {}
        }
        if (margin - r.margin).abs() > TOL {
            add(fr, 1, format!("written margin {} m, recomputed {margin} m", r.margin), r.margin);
        }
        // 4: ground.
        let supporting = |b: usize| match r.support.as_str() {
            "both" => true,
            "left" => b == L,
            _ => b == R,
        };
        for (b, side) in [(L, "l"), (R, "r")] {
            for (k, name) in [(HEEL, "heel"), (TOE, "toe")] {
                let z = r.p[b + k].z;
                if z < -TOL {
                    add(fr, 4, format!("{side}_{name} below the ground"), z);
                }
                if supporting(b) && z.abs() > TOL {
                    add(fr, 4, format!("supporting {side}_{name} not on the ground"), z);
                }
            }
        }
        // 6: feet never cross.
        let lmin = r.p[L + HEEL].y.min(r.p[L + TOE].y);
        let rmax = r.p[R + HEEL].y.max(r.p[R + TOE].y);
        if lmin <= rmax {
            add(fr, 6, "the feet cross".into(), lmin - rmax);
        }
        if i > 0 {
            let q = &rows[i - 1];
            // 5: joint speed.
            for k in 0..10 {
                let d = (r.angles[k] - q.angles[k]).abs();
                if d > s.max_step_deg + 1e-9 {
                    add(
                        fr,
                        5,
                        format!(
                            "{}_{} moved {d}° in one frame (limit {}°)",
                            if k < 5 { "l" } else { "r" },
                            names[k % 5],
                            s.max_step_deg
                        ),
                        d,
                    );
                }
            }
            // 4: a foot that supports in both frames does not slide.
            let was = |b: usize| match q.support.as_str() {
                "both" => true,
                "left" => b == L,
                _ => b == R,
            };
            for (b, side) in [(L, "l"), (R, "r")] {
                if supporting(b) && was(b) {
                    for (k, name) in [(HEEL, "heel"), (TOE, "toe")] {
                        let d = (r.p[b + k] - q.p[b + k]).norm();
                        if d > TOL {
                            add(fr, 4, format!("supporting {side}_{name} slid {d} m"), d);
                        }
                    }
                }
            }
        }
    }
    // 6: steps. A step is a run of single-support frames; its length is the forward distance
    // between the ankles at the footfall that ends it.
    let mut lengths = Vec::new();
    for i in 1..rows.len() {
        if rows[i - 1].support != "both" && rows[i].support == "both" {
            let swing = if rows[i - 1].support == "left" { R } else { L };
            let stance = if swing == L { R } else { L };
            lengths.push((rows[i].frame, rows[i].p[swing + ANKLE].x - rows[i].p[stance + ANKLE].x));
        }
    }
    if lengths.len() != s.steps {
        add(-1, 6, format!("{} steps completed, {} requested", lengths.len(), s.steps), lengths.len() as f64);
    }
    let n = lengths.len();
    for (k, (frame, len)) in lengths.iter().enumerate() {
        let half = k == 0 || k + 1 == n;
        if !half && (len - s.step_length).abs() > 0.1 * s.step_length {
            add(*frame, 6, format!("step {} is {len} m long, configured {} m ± 10 %", k + 1, s.step_length), *len);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_directory_is_an_error() {
        assert!(check_dir(Path::new("/nonexistent/iziman")).is_err());
    }
}
