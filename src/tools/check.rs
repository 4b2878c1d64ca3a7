//! `iziman check DIR`: validates a run directory against every per-frame invariant of GAIT.md.
//!
//! It trusts nothing the generator computed: it reads the written points and angles, and the
//! walker's lengths, masses and limits from `summary.json`, then recomputes the segment lengths,
//! the COM (its own mass-weighted sum, not [`crate::model::kinematics`]), the support polygon and the
//! margin. Only the polygon geometry is shared with the generator; it is checked against a brute
//! force reference by property tests.

use std::path::Path;

use serde_json::Value;

use crate::model::joint::Vec3;
use crate::rundir::{
    ANKLE, HEEL, HIP, INCOMPLETE, KNEE, L, PARTIAL, R, ReadError, Row, SUMMARY, TOE, parse_trajectory_as_written,
    read_summary, read_text, read_trajectory_as_written, summary_f64, support_of,
};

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
    /// Gravity when the run was judged by a ZMP rule (`stability.model = "zmp"` or `"planned"`).
    zmp_gravity: Option<f64>,
    /// The gravity the walk was planned under (`stability.gravity_m_s2`, 9.81 when the summary
    /// does not give it): the ZMP columns' `g`.
    gravity: f64,
    /// The planned rule: the ZMP by the contract's central difference (GAIT.md invariant 9),
    /// not the frame-by-frame rule's backward one.
    central: bool,
    /// The planned rule's timing and its smoothness and swing limits (GAIT.md invariants 8, 10
    /// and 11), as the summary gives them.
    smooth: Option<Smoothness>,
    /// A supporting foot may roll on its heel or toe edge (`summary.json` `foot_roll`).
    foot_roll: bool,
}

/// The planned rule's timing (invariant 8) and invariants 10 and 11's limits.
#[derive(Debug, Clone, Copy)]
struct Smoothness {
    /// One single-support and one double-support phase between steps, s, as `summary.json`
    /// writes them, and the speed they give.
    phases: [f64; 2],
    speed: f64,
    max_joint_accel_deg_s2: f64,
    max_com_accel: f64,
    clearance: f64,
    max_touchdown_speed: f64,
}

fn spec(v: &Value, file: &str) -> Result<Spec, ReadError> {
    let n = |p: &[&str]| summary_f64(v, p, file);
    let lim = |name: &str| -> Result<[f64; 2], ReadError> {
        let a = v["walker"]["joint_limits_deg"][name].as_array().filter(|a| a.len() == 2).ok_or_else(|| {
            ReadError::Format { path: file.into(), message: format!("missing walker.joint_limits_deg.{name}") }
        })?;
        Ok([a[0].as_f64().unwrap_or(f64::NAN), a[1].as_f64().unwrap_or(f64::NAN)])
    };
    let max_speed = n(&["gait", "max_joint_speed_deg_s"])?;
    let dt = n(&["dt_s"])?;
    let gravity = crate::rundir::gravity_of(v, file)?;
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
        gravity,
        zmp_gravity: matches!(v["stability"]["model"].as_str(), Some("zmp" | "planned")).then_some(gravity),
        central: v["stability"]["model"].as_str() == Some("planned"),
        smooth: match v["stability"]["model"].as_str() {
            Some("planned") => Some(Smoothness {
                phases: [n(&["gait", "single_support_s"])?, n(&["gait", "double_support_s"])?],
                speed: n(&["gait", "speed_m_s"])?,
                max_joint_accel_deg_s2: n(&["gait", "max_joint_accel_deg_s2"])?,
                max_com_accel: n(&["gait", "max_com_accel_m_s2"])?,
                clearance: n(&["gait", "clearance_m"])?,
                max_touchdown_speed: n(&["gait", "max_touchdown_speed_m_s"])?,
            }),
            _ => None,
        },
        foot_roll: v["foot_roll"].as_bool().unwrap_or(false),
    })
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
pub fn check_dir(dir: &Path) -> Result<Vec<Finding>, ReadError> {
    if !dir.join(SUMMARY).exists() && dir.join(INCOMPLETE).exists() {
        let what = match check_partial(dir) {
            Ok(p) => format!(
                "the run did not complete ({}); `iziman check {} --partial` checks the {} frames it committed",
                p.reason,
                dir.display(),
                p.frames
            ),
            Err(e) => e.to_string(),
        };
        return Err(ReadError::Format { path: INCOMPLETE.into(), message: what });
    }
    let summary = read_summary(dir)?;
    let s = spec(&summary, SUMMARY)?;
    let rows = read_trajectory_as_written(dir)?;
    let mut out = check_rows(&s, &rows, true);
    // The run directory as a whole: complete, and its summary describing these rows.
    let mut whole = Findings::default();
    if dir.join(INCOMPLETE).exists() {
        whole.add(-1, 6, format!("{INCOMPLETE} is present: the run did not complete"), 0.0);
    }
    let frames = summary["frames"].as_u64();
    if frames != Some(rows.len() as u64) {
        let what = format!("summary.json says {} frames, trajectory.csv has {}", summary["frames"], rows.len());
        whole.add(-1, 6, what, frames.map_or(f64::NAN, |f| f as f64));
    }
    if let Some(last) = rows.last()
        && (last.support != "both" || last.phase != "double")
    {
        whole.add(last.frame, 6, "the walk does not end standing on both feet (a truncated trajectory)".into(), 0.0);
    }
    out.extend(whole.0);
    Ok(out)
}

/// A run that did not complete, as `iziman check DIR --partial` sees it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Partial {
    /// Why the run stopped (`incomplete.json`).
    pub reason: String,
    /// Frames committed and written to `trajectory.partial.csv`.
    pub frames: usize,
    /// Every per-frame invariant's findings over those frames (the whole-walk ones — every step
    /// completed, ending on both feet — cannot hold and are not checked).
    pub findings: Vec<Finding>,
}

/// Checks the frames a failed run committed (`trajectory.partial.csv`, judged by the walker and
/// gait `incomplete.json` records).
pub fn check_partial(dir: &Path) -> Result<Partial, ReadError> {
    let doc: Value = serde_json::from_str(&read_text(dir, INCOMPLETE)?)
        .map_err(|e| ReadError::Format { path: INCOMPLETE.into(), message: e.to_string() })?;
    let reason = doc["reason"].as_str().unwrap_or("").to_string();
    if doc["partial"].as_str().is_none() {
        return Err(ReadError::Format {
            path: INCOMPLETE.into(),
            message: format!("the run stopped before committing a frame ({reason}): there is nothing to check"),
        });
    }
    let s = spec(&doc, INCOMPLETE)?;
    let rows = parse_trajectory_as_written(&read_text(dir, PARTIAL)?, PARTIAL)?;
    let findings = check_rows(&s, &rows, false);
    Ok(Partial { reason, frames: rows.len(), findings })
}

/// The findings of a run, as they are found.
#[derive(Default)]
struct Findings(Vec<Finding>);

impl Findings {
    fn add(&mut self, frame: i64, invariant: u8, what: String, value: f64) {
        self.0.push(Finding { frame, invariant, what, value });
    }
}

/// The joints' names in CSV order within one leg.
const ANGLE_NAMES: [&str; 5] = ["hip_pitch", "hip_roll", "knee_pitch", "ankle_pitch", "ankle_roll"];

/// The name of angle column `k` ([`MOVING_ANGLES`]: 0 to 9 the joints, 10 the trunk's yaw), e.g.
/// `l_knee_pitch`.
fn angle_name(k: usize) -> String {
    if k == 10 {
        return crate::rundir::TRUNK_COLUMN.into();
    }
    format!("{}_{}", if k < 5 { "l" } else { "r" }, ANGLE_NAMES[k % 5])
}

/// The angles invariants 5 and 10 bound: the ten joint angles, then the trunk's yaw, degrees.
const MOVING_ANGLES: usize = 11;

/// Angle `k` of a row ([`MOVING_ANGLES`]), degrees.
fn moving_angle(r: &Row, k: usize) -> f64 {
    if k == 10 { r.trunk_yaw } else { r.angles[k] }
}

/// True when the leg starting at `b` ([`L`] or [`R`]) supports in a row.
fn supports(r: &Row, b: usize) -> bool {
    match r.support.as_str() {
        "both" => true,
        "left" => b == L,
        _ => b == R,
    }
}

fn check_rows(s: &Spec, rows: &[Row], complete: bool) -> Vec<Finding> {
    let mut out = Findings::default();
    if rows.is_empty() {
        out.add(-1, 6, "no frames".into(), 0.0);
        return out.0;
    }
    for i in 0..rows.len() {
        check_frame(s, rows, i, &mut out);
    }
    check_steps(s, rows, complete, &mut out);
    check_zmp_columns(s, rows, &mut out);
    if let Some(m) = s.smooth {
        check_timing(s, &m, rows, &mut out);
        check_smoothness(s, &m, rows, &mut out);
        check_swings(s, &m, rows, complete, &mut out);
    }
    out.0
}

/// 8: the phase durations `summary.json` writes are those walked: every single support, and every
/// double support between two steps, lasts that many frames (the walk's first and last phases,
/// standing, and a partial trajectory's last, cut short, are not phases of a step), and the
/// speed is the step length over their sum.
fn check_timing(s: &Spec, m: &Smoothness, rows: &[Row], out: &mut Findings) {
    let mut runs: Vec<(usize, usize)> = Vec::new(); // (first row, frames)
    for (i, r) in rows.iter().enumerate() {
        match runs.last_mut() {
            Some((first, n)) if rows[*first].phase == r.phase => *n += 1,
            _ => runs.push((i, 1)),
        }
    }
    for &(first, n) in runs.iter().take(runs.len().saturating_sub(1)).skip(1) {
        let (k, name) = if rows[first].phase == "single" { (0, "single") } else { (1, "double") };
        let lasted = n as f64 * s.dt;
        if (lasted - m.phases[k]).abs() > 1e-9 {
            let what =
                format!("a {name}-support phase lasts {lasted} s ({n} frames); summary.json says {}", m.phases[k]);
            out.add(rows[first].frame, 8, what, lasted);
        }
    }
    let speed = s.step_length / (m.phases[0] + m.phases[1]);
    if (speed - m.speed).abs() > 1e-9 * speed.abs().max(1.0) {
        out.add(
            -1,
            8,
            format!("summary.json's speed_m_s is {}, its step length over its phases {speed}", m.speed),
            m.speed,
        );
    }
}

/// 10: no joint angle's second difference over `dt²` exceeds `max_joint_accel`, and the COM
/// velocity jumps by at most `max_com_accel · dt` across every change of phase (the walker at
/// rest before the first frame and after the last).
fn check_smoothness(s: &Spec, m: &Smoothness, rows: &[Row], out: &mut Findings) {
    let dt2 = s.dt * s.dt;
    for i in 1..rows.len().saturating_sub(1) {
        for k in 0..MOVING_ANGLES {
            let a =
                (moving_angle(&rows[i + 1], k) - 2.0 * moving_angle(&rows[i], k) + moving_angle(&rows[i - 1], k)) / dt2;
            if a.abs() > m.max_joint_accel_deg_s2 * (1.0 + 1e-9) + 1e-6 {
                out.add(rows[i].frame, 10, format!("{} accelerates at {a} °/s²", angle_name(k)), a);
            }
        }
        if rows[i].phase != rows[i - 1].phase {
            let jump = (rows[i + 1].com - 2.0 * rows[i].com + rows[i - 1].com) / s.dt;
            let j = (jump.x * jump.x + jump.y * jump.y).sqrt();
            if j > m.max_com_accel * s.dt + 1e-9 {
                out.add(rows[i].frame, 10, format!("the COM velocity jumps by {j} m/s at a change of phase"), j);
            }
        }
    }
}

/// 11: each swing sole rises at least `clearance` above the ground at some frame of its swing, and
/// touches down with a vertical speed of at most `max_touchdown_speed`.
fn check_swings(s: &Spec, m: &Smoothness, rows: &[Row], complete: bool, out: &mut Findings) {
    let sole_z = |r: &Row, b: usize| r.p[b + HEEL].z.min(r.p[b + TOE].z);
    let mut i = 0;
    while i < rows.len() {
        if rows[i].phase != "single" {
            i += 1;
            continue;
        }
        let start = i;
        let b = if supports(&rows[i], L) { R } else { L };
        while i < rows.len() && rows[i].phase == "single" {
            i += 1;
        }
        let top = rows[start..i].iter().map(|r| sole_z(r, b)).fold(f64::MIN, f64::max);
        // A partial trajectory may end in the middle of a swing.
        let unfinished = !complete && i == rows.len();
        if top < m.clearance - 1e-6 && !unfinished {
            out.add(rows[start].frame, 11, format!("the swing sole rises only {top} m"), top);
        }
        // The step into contact: the first frame the sole is on the ground again.
        for k in start + 1..(i + 1).min(rows.len()) {
            let (before, now) = (sole_z(&rows[k - 1], b), sole_z(&rows[k], b));
            if now <= 1e-6 && before > 1e-6 {
                let v = (before - now) / s.dt;
                if v > m.max_touchdown_speed + 1e-9 {
                    out.add(rows[k].frame, 11, format!("the swing sole touches down at {v} m/s"), v);
                }
                break;
            }
        }
    }
}

/// 9 (the columns): `zmp_x`, `zmp_y` are the cart-table ZMP of the written COM path — its
/// acceleration by the central difference over `dt`, the walker at rest in the first and last
/// frame, g the walk's gravity (the contract's 9.81 by default) — and `zmp_margin` its signed
/// distance to the frame's support polygon. Recomputed here with the checker's own formula.
fn check_zmp_columns(s: &Spec, rows: &[Row], out: &mut Findings) {
    let g = s.gravity;
    if rows.iter().any(|r| r.zmp.is_none()) {
        out.add(-1, 9, "no zmp_x, zmp_y, zmp_margin columns".into(), 0.0);
        return;
    }
    let n = rows.len();
    for (i, r) in rows.iter().enumerate() {
        let Some([zx, zy, zm]) = r.zmp else { continue };
        let (ax, ay) = if i == 0 || i + 1 == n {
            (0.0, 0.0)
        } else {
            let (a, b) = (rows[i - 1].com, rows[i + 1].com);
            ((b.x - 2.0 * r.com.x + a.x) / (s.dt * s.dt), (b.y - 2.0 * r.com.y + a.y) / (s.dt * s.dt))
        };
        let zmp = [r.com.x - r.com.z / g * ax, r.com.y - r.com.z / g * ay];
        let d = ((zmp[0] - zx).powi(2) + (zmp[1] - zy).powi(2)).sqrt();
        if d.is_nan() || d > TOL {
            out.add(r.frame, 9, format!("written ZMP is {d} m from the ZMP of the written COM path"), d);
        }
        if let Some(poly) = support_of(r, s.foot_breadth) {
            let m = poly.margin(zmp);
            if (m - zm).is_nan() || (m - zm).abs() > TOL {
                out.add(r.frame, 9, format!("written zmp_margin {zm} m, recomputed {m} m"), zm);
            }
        }
    }
}

/// Every per-frame invariant of row `i`.
fn check_frame(s: &Spec, rows: &[Row], i: usize, out: &mut Findings) {
    let r = &rows[i];
    let fr = r.frame;
    // 3: finite values and limits.
    let finite = r.p.iter().all(|v| v.iter().all(|c| c.is_finite()))
        && r.angles.iter().all(|a| a.is_finite())
        && r.com.iter().all(|c| c.is_finite())
        && r.margin.is_finite()
        && r.fitness.is_finite()
        && r.trunk_yaw.is_finite()
        && r.t.is_finite();
    if !finite {
        out.add(fr, 3, "a non-finite value".into(), f64::NAN);
        return;
    }
    if r.frame != i as i64 {
        out.add(fr, 6, format!("frame number out of sequence at row {i}"), r.frame as f64);
    }
    if (r.t - r.frame as f64 * s.dt).abs() > 1e-9 {
        out.add(fr, 6, "t is not frame · dt".into(), r.t);
    }
    for (k, a) in r.angles.iter().enumerate() {
        let [lo, hi] = s.limits[k % 5];
        if *a < lo - 1e-9 || *a > hi + 1e-9 {
            out.add(fr, 3, format!("{} = {a}° outside [{lo}, {hi}]", angle_name(k)), *a);
        }
    }
    check_lengths(s, r, out);
    check_angles_against_points(s, r, out);
    if !check_stability(s, rows, i, out) {
        return;
    }
    // 4: ground. A supporting sole lies flat, or, where the model lets feet roll, has its heel
    // or its toe on the ground.
    for (b, side) in [(L, "l"), (R, "r")] {
        let mut grounded = 0;
        for (k, name) in [(HEEL, "heel"), (TOE, "toe")] {
            let z = r.p[b + k].z;
            if z < -TOL {
                out.add(fr, 4, format!("{side}_{name} below the ground"), z);
            }
            if z.abs() <= TOL {
                grounded += 1;
            } else if supports(r, b) && !s.foot_roll {
                out.add(fr, 4, format!("supporting {side}_{name} not on the ground"), z);
            }
        }
        if supports(r, b) && s.foot_roll && grounded == 0 {
            let z = r.p[b + HEEL].z.min(r.p[b + TOE].z);
            out.add(fr, 4, format!("supporting {side} sole has neither heel nor toe on the ground"), z);
        }
    }
    // 6: feet never cross.
    let lmin = r.p[L + HEEL].y.min(r.p[L + TOE].y);
    let rmax = r.p[R + HEEL].y.max(r.p[R + TOE].y);
    if lmin <= rmax {
        out.add(fr, 6, "the feet cross".into(), lmin - rmax);
    }
    if i > 0 {
        check_motion(s, &rows[i - 1], r, out);
    }
}

/// 2: every segment length.
fn check_lengths(s: &Spec, r: &Row, out: &mut Findings) {
    let heel_ankle = (s.heel_to_ankle.powi(2) + s.ankle_height.powi(2)).sqrt();
    let toe_ankle = ((s.foot_length - s.heel_to_ankle).powi(2) + s.ankle_height.powi(2)).sqrt();
    let mut seg = |name: &str, a: Vec3, b: Vec3, len: f64| {
        let d = (a - b).norm();
        if (d - len).abs() > TOL {
            out.add(r.frame, 2, format!("{name} is {d} m, expected {len} m"), d);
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
}

/// 1: the COM recomputed from the points, and the stability rule of the run (the COM's margin,
/// or the ZMP's). False when the row has no support polygon to judge it by.
fn check_stability(s: &Spec, rows: &[Row], i: usize, out: &mut Findings) -> bool {
    let r = &rows[i];
    let fr = r.frame;
    let com = com_of(s, r);
    let dc = (com - r.com).norm();
    if dc > TOL {
        out.add(fr, 1, format!("written COM is {dc} m from the COM recomputed from the points"), dc);
    }
    let Some(poly) = support_of(r, s.foot_breadth) else {
        out.add(fr, 1, format!("support {:?} is not left, right or both", r.support), 0.0);
        return false;
    };
    let expected_phase = if r.support == "both" { "double" } else { "single" };
    if r.phase != expected_phase {
        out.add(fr, 1, format!("phase {:?} with support {:?}", r.phase, r.support), 0.0);
    }
    let margin = poly.margin([com.x, com.y]);
    match s.zmp_gravity {
        // Dynamic stability: the cart-table ZMP, from this frame's COM and the two before it
        // (the walker stood still before frame 0). The checker's own formula, on purpose.
        Some(g) => {
            let c = |k: usize| rows[k].com;
            let a = if !s.central {
                let (c1, c2) = (c(i.saturating_sub(1)), c(i.saturating_sub(2)));
                (r.com - 2.0 * c1 + c2) / (s.dt * s.dt)
            } else if i == 0 || i + 1 == rows.len() {
                // The first and the last frame: the standing walker, at rest.
                Vec3::zeros()
            } else {
                (c(i + 1) - 2.0 * r.com + c(i - 1)) / (s.dt * s.dt)
            };
            let zmp = [r.com.x - r.com.z / g * a.x, r.com.y - r.com.z / g * a.y];
            let zm = poly.margin(zmp);
            if zm < s.min_margin - 1e-9 {
                out.add(fr, 1, format!("ZMP margin {zm} m below min_margin {} m", s.min_margin), zm);
            }
        }
        None if margin < s.min_margin - 1e-9 => {
            out.add(fr, 1, format!("margin {margin} m below min_margin {} m", s.min_margin), margin);
        }
        None => {}
    }
    if (margin - r.margin).abs() > TOL {
        out.add(fr, 1, format!("written margin {} m, recomputed {margin} m", r.margin), r.margin);
    }
    let c = poly.centroid();
    let eq14 = ((com.x - c[0]).powi(2) + (com.y - c[1]).powi(2)).sqrt();
    if (eq14 - r.fitness).abs() > TOL {
        out.add(fr, 1, format!("written fitness {} m, recomputed eq. 14 {eq14} m", r.fitness), r.fitness);
    }
    true
}

/// 2: the angle columns put the points where they are written. The checker's own forward
/// kinematics (a level pelvis, the chain hip roll → hip pitch → knee → ankle pitch → ankle roll,
/// anatomical signs mirrored between the legs), from the written pelvis and angles.
fn check_angles_against_points(s: &Spec, r: &Row, out: &mut Findings) {
    use nalgebra::{Rotation3, Vector3};
    let rx = |a: f64| Rotation3::from_axis_angle(&Vector3::x_axis(), a);
    let ry = |a: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), a);
    let names = ["hip", "knee", "ankle", "heel", "toe"];
    for (b, side, sg, k) in [(L, "l", 1.0, 0usize), (R, "r", -1.0, 5)] {
        let a = |j: usize| r.angles[k + j].to_radians();
        let (hip_pitch, hip_roll, knee, ankle_pitch, ankle_roll) = (a(0), a(1), a(2), a(3), a(4));
        let hip = r.p[0] + Vector3::new(0.0, sg * 0.5 * s.inter_hip, 0.0);
        let thigh = rx(sg * hip_roll) * ry(-hip_pitch);
        let knee_p = hip + thigh * Vector3::new(0.0, 0.0, -s.thigh);
        let shank = thigh * ry(knee);
        let ankle = knee_p + shank * Vector3::new(0.0, 0.0, -s.shank);
        let foot = shank * ry(-ankle_pitch) * rx(sg * ankle_roll);
        let heel = ankle + foot * Vector3::new(-s.heel_to_ankle, 0.0, -s.ankle_height);
        let toe = ankle + foot * Vector3::new(s.foot_length - s.heel_to_ankle, 0.0, -s.ankle_height);
        for (j, p) in [hip, knee_p, ankle, heel, toe].iter().enumerate() {
            let d = (p - r.p[b + j]).norm();
            if d.is_nan() || d > TOL {
                let what = format!("{side}_{}: the angle columns put it {d} m from where it is written", names[j]);
                out.add(r.frame, 2, what, d);
            }
        }
    }
}

/// Between row `q` and the next, `r`: 5, joint speeds; 4, a foot that supports in both frames
/// does not slide.
fn check_motion(s: &Spec, q: &Row, r: &Row, out: &mut Findings) {
    for k in 0..MOVING_ANGLES {
        let d = (moving_angle(r, k) - moving_angle(q, k)).abs();
        if d > s.max_step_deg + 1e-9 {
            let what = format!("{} moved {d}° in one frame (limit {}°)", angle_name(k), s.max_step_deg);
            out.add(r.frame, 5, what, d);
        }
    }
    for (b, side) in [(L, "l"), (R, "r")] {
        if supports(r, b) && supports(q, b) {
            for (k, name) in [(HEEL, "heel"), (TOE, "toe")] {
                // A rolling foot's contact is what is on the ground in both frames.
                if s.foot_roll && (q.p[b + k].z.abs() > TOL || r.p[b + k].z.abs() > TOL) {
                    continue;
                }
                let d = (r.p[b + k] - q.p[b + k]).norm();
                if d > TOL {
                    out.add(r.frame, 4, format!("supporting {side}_{name} slid {d} m"), d);
                }
            }
        }
    }
}

/// 6: steps. A step is a run of single-support frames; its length is the forward distance
/// between the ankles at the footfall that ends it.
fn check_steps(s: &Spec, rows: &[Row], complete: bool, out: &mut Findings) {
    let mut lengths = Vec::new();
    for i in 1..rows.len() {
        if rows[i - 1].support != "both" && rows[i].support == "both" {
            let swing = if rows[i - 1].support == "left" { R } else { L };
            let stance = if swing == L { R } else { L };
            lengths.push((rows[i].frame, rows[i].p[swing + ANKLE].x - rows[i].p[stance + ANKLE].x));
        }
    }
    if complete && lengths.len() != s.steps {
        out.add(-1, 6, format!("{} steps completed, {} requested", lengths.len(), s.steps), lengths.len() as f64);
    }
    let n = lengths.len();
    for (k, (frame, len)) in lengths.iter().enumerate() {
        let half = k == 0 || k + 1 == n;
        if !half && (len - s.step_length).abs() > 0.1 * s.step_length {
            out.add(*frame, 6, format!("step {} is {len} m long, configured {} m ± 10 %", k + 1, s.step_length), *len);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_directory_is_an_error() {
        assert!(check_dir(Path::new("/nonexistent/iziman")).is_err());
    }
}
