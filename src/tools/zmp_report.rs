//! `iziman zmp`: which speeds of a written walk the `zmp` stability agent would accept.

use std::fmt::Write as _;
use std::path::Path;

use crate::model::joint::Vec3;
use crate::model::zmp::{trajectory, zmp};
use crate::rundir::{ReadError, Row, SUMMARY, read_summary, read_trajectory, summary_f64, support_of};

/// Why the report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ZmpReportError {
    /// A speed or the gravity is not a finite number > 0.
    #[error("invalid {flag} {value}: {expected}")]
    Invalid {
        /// The flag, e.g. `--speeds`.
        flag: &'static str,
        /// The value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The run directory could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
}

/// The acceptance table of a written walk, with what it was computed from.
#[derive(Debug, Clone)]
pub struct ZmpReport {
    /// Frames of the walk.
    pub frames: usize,
    /// The walk's own frame period, s.
    pub dt: f64,
    /// The margin the `zmp` agent requires, m.
    pub min_margin: f64,
    /// One row per speed.
    pub table: Vec<Acceptance>,
}

/// Which of `speeds` the `zmp` stability agent would accept for the walk in `dir`, under
/// `gravity` (the walk's own when `None`).
pub fn report(dir: &Path, speeds: &[f64], gravity: Option<f64>) -> Result<ZmpReport, ZmpReportError> {
    let positive = "every speed must be a finite number > 0";
    if let Some(&s) = speeds.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(ZmpReportError::Invalid { flag: "--speeds", value: s, expected: positive });
    }
    if let Some(g) = gravity.filter(|g| !(g.is_finite() && *g > 0.0)) {
        let expected = "expected a finite number > 0";
        return Err(ZmpReportError::Invalid { flag: "--gravity", value: g, expected });
    }
    let rows = read_trajectory(dir)?;
    let summary = read_summary(dir)?;
    let gravity = match gravity {
        Some(g) => g,
        None => crate::rundir::gravity_of(&summary, SUMMARY)?,
    };
    let num = |p: &[&str]| summary_f64(&summary, p, SUMMARY);
    let (fb, min_margin, dt) = (num(&["walker", "foot_breadth_m"])?, num(&["gait", "min_margin_m"])?, num(&["dt_s"])?);
    let table = acceptance(&rows, fb, min_margin, dt, gravity, speeds);
    Ok(ZmpReport { frames: rows.len(), dt, min_margin, table })
}

/// The report as a table for the terminal.
pub fn render(dir: &Path, r: &ZmpReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}: {} frames, dt {} s, min_margin {} m", dir.display(), r.frames, r.dt, r.min_margin);
    let _ = writeln!(s, "  speed   dt (s)   min ZMP margin (m)   min stop margin (m)   vetoed frames   zmp accepts");
    for a in &r.table {
        let _ = writeln!(
            s,
            "  {:>5}  {:>7.4}  {:>19.5}  {:>20.5}  {:>14}   {}",
            a.speed,
            a.dt_s,
            a.min_zmp_margin_m,
            a.min_stop_margin_m,
            a.vetoed_frames,
            if a.accepted { "yes" } else { "no" }
        );
    }
    s
}

/// One speed of [`acceptance`]: the walk replayed with its frames `dt / speed` apart.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Acceptance {
    /// Speed factor (1 = the walk's own timing).
    pub speed: f64,
    /// Frame period at that speed, s.
    pub dt_s: f64,
    /// Smallest margin of the ZMP in its frame's support polygon, m.
    pub min_zmp_margin_m: f64,
    /// Smallest margin of the stop ZMP (holding the frame's posture next), m.
    pub min_stop_margin_m: f64,
    /// Frames the `zmp` stability agent would veto.
    pub vetoed_frames: usize,
    /// True when it would accept every frame.
    pub accepted: bool,
}

/// Which speeds of a written walk the `zmp` stability agent accepts: every frame's ZMP and stop
/// ZMP within its support polygon by `min_margin`, with the frames `dt / speed` apart.
pub fn acceptance(
    rows: &[Row],
    foot_breadth: f64,
    min_margin: f64,
    dt: f64,
    gravity: f64,
    speeds: &[f64],
) -> Vec<Acceptance> {
    // A row whose support is not left, right or both has no polygon: every point is outside.
    let polys: Vec<_> = rows.iter().map(|r| support_of(r, foot_breadth)).collect();
    let margin = |n: usize, p: [f64; 2]| polys[n].as_ref().map_or(f64::NEG_INFINITY, |poly| poly.margin(p));
    let coms: Vec<Vec3> = rows.iter().map(|r| r.com).collect();
    speeds
        .iter()
        .map(|&speed| {
            let d = dt / speed;
            let (mut zmin, mut smin, mut vetoed) = (f64::INFINITY, f64::INFINITY, 0);
            for (n, p) in trajectory(&coms, d, gravity).into_iter().enumerate() {
                let z = margin(n, p);
                let s = margin(n, zmp(&coms[n], &coms[n], &coms[n.saturating_sub(1)], d, gravity));
                zmin = zmin.min(z);
                smin = smin.min(s);
                vetoed += (z.min(s) < min_margin) as usize;
            }
            Acceptance {
                speed,
                dt_s: d,
                min_zmp_margin_m: zmin,
                min_stop_margin_m: smin,
                vetoed_frames: vetoed,
                accepted: vetoed == 0,
            }
        })
        .collect()
}
