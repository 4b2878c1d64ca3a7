//! Reading a run directory: `trajectory.csv` as rows of points and angles, `summary.json` as a
//! JSON document. Used by every tool (`check`, `plot`, `compare`, `inspect`, `zmp`).

use std::path::Path;

use serde_json::Value;

use crate::config::{JointLimitsDeg, WalkerConfig};
use crate::model::joint::Vec3;
use crate::model::polygon::{P2, Polygon, contact_corners, support_polygon};
use crate::model::walker::{ComFractions, LengthFractions, MassFractions, Walker};
use crate::rundir::layout::{HEADER, HEEL, INCOMPLETE, L, R, SUMMARY, TOE, TRAJECTORY, TRUNK_COLUMN};

/// Why a run directory could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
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

/// The text of `dir/name`.
pub fn read_text(dir: &Path, name: &str) -> Result<String, ReadError> {
    let path = dir.join(name);
    std::fs::read_to_string(&path).map_err(|source| ReadError::Io { path: path.display().to_string(), source })
}

/// A run's `summary.json`.
pub fn read_summary(dir: &Path) -> Result<Value, ReadError> {
    serde_json::from_str(&read_text(dir, SUMMARY)?)
        .map_err(|e| ReadError::Format { path: SUMMARY.into(), message: e.to_string() })
}

/// The number at `path` in a JSON document read from `file`.
pub fn summary_f64(v: &Value, path: &[&str], file: &str) -> Result<f64, ReadError> {
    let mut cur = v;
    for p in path {
        cur = cur
            .get(p)
            .ok_or_else(|| ReadError::Format { path: file.into(), message: format!("missing {}", path.join(".")) })?;
    }
    cur.as_f64()
        .ok_or_else(|| ReadError::Format { path: file.into(), message: format!("{} is not a number", path.join(".")) })
}

/// The gravity a walk was planned and judged under, m/s² (`summary.json`'s
/// `stability.gravity_m_s2`): its ZMP columns, its checks, the models it is exported and replayed
/// on. A summary that does not give it is read as the contract's 9.81; one outside the
/// configuration's range (0.1 to 100 m/s²) is refused: no run writes it, and a replay under it
/// would take a timestep of almost nothing. `file` names the document in errors (`summary.json`,
/// or `incomplete.json` for a failed run's frames).
pub fn gravity_of(summary: &Value, file: &str) -> Result<f64, ReadError> {
    if summary.get("stability").and_then(|s| s.get("gravity_m_s2")).is_none() {
        return Ok(crate::model::zmp::G);
    }
    summary_in_range(summary, &["stability", "gravity_m_s2"], "stability.gravity_m_s2", file)
}

/// The number at `path` of `summary`, refused unless within the range the configuration gives
/// its field `key` (no run writes another).
pub fn summary_in_range(summary: &Value, path: &[&str], key: &str, file: &str) -> Result<f64, ReadError> {
    let v = summary_f64(summary, path, file)?;
    let range = crate::config::fields::of(key);
    if !range.holds(v) {
        return Err(ReadError::Format {
            path: file.into(),
            message: format!("{} is {}{}: expected {}", path.join("."), compact(v), unit(range.unit), range.text()),
        });
    }
    Ok(v)
}

/// A unit after a number in a message: ` s`, or nothing for a number without one.
fn unit(u: &str) -> String {
    if u.is_empty() { String::new() } else { format!(" {u}") }
}

/// `v` for a message: as Rust writes it, or in scientific notation when that would run to many
/// digits (`1e308`, not 309 of them).
fn compact(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") }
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
    /// Eq. 14, m.
    pub fitness: f64,
    /// `zmp_x`, `zmp_y`, `zmp_margin`, when the file has those columns.
    pub zmp: Option<[f64; 3]>,
    /// `trunk_yaw`, degrees (0 when the file has no such column).
    pub trunk_yaw: f64,
}

/// The foot breadth a run's soles are drawn with, m: the walker's, from `summary.json` (or the
/// `incomplete.json` of a walk that stopped). A run directory with neither readable (a trajectory
/// written by another tool) gets its written feet's length times Winter's breadth-to-length
/// ratio, 0.055 / 0.152, with a warning naming the file it could not read.
pub fn foot_breadth_of(dir: &Path, rows: &[Row]) -> f64 {
    let written = |name: &str| -> Result<f64, String> {
        let text = read_text(dir, name).map_err(|e| e.to_string())?;
        let v: Value = serde_json::from_str(&text).map_err(|e| format!("{name}: {e}"))?;
        v["walker"]["foot_breadth_m"]
            .as_f64()
            .filter(|b| b.is_finite() && *b > 0.0)
            .ok_or_else(|| format!("{name}: no positive walker.foot_breadth_m"))
    };
    let why = match written(SUMMARY) {
        Ok(b) => return b,
        Err(why) => match written(INCOMPLETE) {
            Ok(b) => return b,
            Err(_) => why,
        },
    };
    let lengths: Vec<f64> = rows.iter().flat_map(|r| [L, R].map(|b| (r.p[b + TOE] - r.p[b + HEEL]).norm())).collect();
    let length = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
    let ratio = LengthFractions::default();
    let breadth = length * ratio.foot_breadth / ratio.foot_length;
    tracing::warn!(
        "{why}: the feet are drawn {breadth:.4} m wide, {:.3} of their written length {length:.4} m (Winter's ratio)",
        ratio.foot_breadth / ratio.foot_length
    );
    breadth
}

/// The support polygon of a written row, from its written sole points (a sole with only its heel
/// or toe on the ground contributes that edge; `None` for a support
/// that is not `left`, `right` or `both`).
pub fn support_of(r: &Row, foot_breadth: f64) -> Option<Polygon> {
    let sole = |b: usize| contact_corners(&r.p[b + HEEL], &r.p[b + TOE], foot_breadth);
    let soles: Vec<[P2; 4]> = match r.support.as_str() {
        "left" => vec![sole(L)],
        "right" => vec![sole(R)],
        "both" => vec![sole(L), sole(R)],
        _ => return None,
    };
    Some(support_polygon(&soles))
}

/// Reads a run's `trajectory.csv`, every value a finite number (NaN and infinities parse as
/// numbers, but a trajectory holding one is refused, naming its line and column).
pub fn read_trajectory(dir: &Path) -> Result<Vec<Row>, ReadError> {
    parse_trajectory(&read_text(dir, TRAJECTORY)?, TRAJECTORY)
}

/// [`read_trajectory`], taking NaN and infinities as they are written: for `iziman check`, to
/// which a value that is not finite is a broken invariant (GAIT.md's third), not bad input.
pub fn read_trajectory_as_written(dir: &Path) -> Result<Vec<Row>, ReadError> {
    parse_trajectory_as_written(&read_text(dir, TRAJECTORY)?, TRAJECTORY)
}

/// Parses the text of a `trajectory.csv`, every value a finite number; `file` names it in errors.
pub fn parse_trajectory(text: &str, file: &str) -> Result<Vec<Row>, ReadError> {
    parse(text, file, true)
}

/// [`parse_trajectory`], taking NaN and infinities as they are written.
pub fn parse_trajectory_as_written(text: &str, file: &str) -> Result<Vec<Row>, ReadError> {
    parse(text, file, false)
}

fn parse(text: &str, file: &str, finite: bool) -> Result<Vec<Row>, ReadError> {
    let mut lines = text.lines();
    let header = lines.next().ok_or_else(|| ReadError::Format { path: file.into(), message: "empty file".into() })?;
    if !header.starts_with(HEADER) {
        return Err(ReadError::Format {
            path: file.into(),
            message: "the header does not start with the trajectory's columns (docs/RUNDIR.md)".into(),
        });
    }
    let names: Vec<&str> = header.split(',').collect();
    let zmp_at =
        names.iter().position(|n| *n == "zmp_x").filter(|&k| names[k..].starts_with(&["zmp_x", "zmp_y", "zmp_margin"]));
    let trunk_at = names.iter().position(|n| *n == TRUNK_COLUMN);
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let c: Vec<&str> = line.split(',').collect();
        let bad = |m: String| ReadError::Format { path: file.into(), message: format!("line {}: {m}", i + 2) };
        if c.len() != names.len() {
            return Err(bad(format!("{} columns, the header has {}", c.len(), names.len())));
        }
        let f = |k: usize| -> Result<f64, ReadError> {
            match c[k].parse::<f64>() {
                Ok(v) if v.is_finite() || !finite => Ok(v),
                Ok(_) => Err(bad(format!("column {} ({}) is {:?}, expected a finite number", k + 1, names[k], c[k]))),
                Err(_) => Err(bad(format!("column {} is {:?}, not a number", k + 1, c[k]))),
            }
        };
        let mut p = [Vec3::zeros(); 12];
        for (k, pt) in p.iter_mut().enumerate() {
            *pt = Vec3::new(f(4 + 3 * k)?, f(5 + 3 * k)?, f(6 + 3 * k)?);
        }
        let mut angles = [0.0; 10];
        for (k, a) in angles.iter_mut().enumerate() {
            *a = f(40 + k)?;
        }
        let frame: i64 = c[0].parse().map_err(|_| bad(format!("frame {:?} is not an integer", c[0])))?;
        let t = f(1)?;
        // The tools that replay, draw or export a walk take its rows as its frames, one after the
        // other (`iziman check` reads them as written and reports a gap as a broken invariant).
        if finite && frame != i as i64 {
            return Err(bad(format!("frame {frame}, expected {i}: the rows are the frames 0, 1, 2, … in order")));
        }
        if let Some(prev) = rows.last().map(|r: &Row| r.t)
            && finite
            && t <= prev
        {
            return Err(bad(format!("t {t} s is not after the row before's {prev} s")));
        }
        rows.push(Row {
            frame,
            t,
            phase: c[2].to_string(),
            support: c[3].to_string(),
            p,
            angles,
            com: Vec3::new(f(50)?, f(51)?, f(52)?),
            margin: f(53)?,
            fitness: f(54)?,
            zmp: zmp_at.map(|k| Ok::<_, ReadError>([f(k)?, f(k + 1)?, f(k + 2)?])).transpose()?,
            trunk_yaw: trunk_at.map(f).transpose()?.unwrap_or(0.0),
        });
    }
    // A header without rows is a walk of no frames: nothing a tool could replay, draw or export
    // (`iziman check` reads it as written and reports the broken invariant).
    if finite && rows.is_empty() {
        return Err(ReadError::Format {
            path: file.into(),
            message: "no frames: the header has no rows after it, expected one row per frame".into(),
        });
    }
    Ok(rows)
}

/// The walker a run was made with, rebuilt from its `summary.json` (height, mass, every fraction
/// and the joint limits it records), so that a tool sizes it exactly as the run did; checked as
/// the configuration's `[walker]` is (a summary no run could have written is refused, naming the
/// field, before a tool builds a body from it).
pub fn walker_of(summary: &Value) -> Result<Walker, ReadError> {
    let bad = |what: &str, e: &dyn std::fmt::Display| ReadError::Format {
        path: SUMMARY.into(),
        message: format!("walker.{what}: {e}"),
    };
    let w = &summary["walker"];
    let part = |key: &str| w.get(key).cloned().ok_or_else(|| bad(key, &"missing"));
    let lengths: LengthFractions =
        serde_json::from_value(part("length_fractions")?).map_err(|e| bad("length_fractions", &e))?;
    let masses: MassFractions =
        serde_json::from_value(part("mass_fractions")?).map_err(|e| bad("mass_fractions", &e))?;
    let com: ComFractions = serde_json::from_value(part("com_fractions")?).map_err(|e| bad("com_fractions", &e))?;
    let limit = |name: &str| -> Result<[f64; 2], ReadError> {
        let path = ["walker", "joint_limits_deg", name];
        let a = summary["walker"]["joint_limits_deg"][name]
            .as_array()
            .filter(|a| a.len() == 2 && a.iter().all(Value::is_number))
            .ok_or_else(|| ReadError::Format {
                path: SUMMARY.into(),
                message: format!("missing {}", path.join(".")),
            })?;
        Ok([a[0].as_f64().unwrap_or(f64::NAN), a[1].as_f64().unwrap_or(f64::NAN)])
    };
    let limits = JointLimitsDeg {
        hip_pitch: limit("hip_pitch")?,
        hip_roll: limit("hip_roll")?,
        knee_pitch: limit("knee_pitch")?,
        ankle_pitch: limit("ankle_pitch")?,
        ankle_roll: limit("ankle_roll")?,
    };
    let height_m = summary_f64(summary, &["walker", "height_m"], SUMMARY)?;
    let mass_kg = summary_f64(summary, &["walker", "mass_kg"], SUMMARY)?;
    let given = WalkerConfig { height_m, mass_kg, lengths, masses, com, limits };
    crate::config::walker(&given).map_err(|e| ReadError::Format { path: SUMMARY.into(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn the_gravity_is_the_summarys_or_the_contracts() {
        assert_eq!(gravity_of(&json!({"stability": {"gravity_m_s2": 3.71}}), SUMMARY).unwrap(), 3.71);
        assert_eq!(gravity_of(&json!({"stability": {"model": "static"}}), SUMMARY).unwrap(), 9.81);
        assert_eq!(gravity_of(&json!({}), SUMMARY).unwrap(), 9.81);
        for bad in [json!(0.0), json!(-9.81), json!("9.81"), json!(1e308), json!(1e-300)] {
            let e = gravity_of(&json!({"stability": {"gravity_m_s2": bad}}), INCOMPLETE).unwrap_err().to_string();
            assert!(e.contains("stability.gravity_m_s2") && e.contains(INCOMPLETE), "{e}");
        }
    }
}
