//! Normative human gait: mean joint-angle curves over one gait cycle, the reference a human-like
//! walk imitates (the plan's imitation term, `docs/ALGORITHM.md` item 19) and is measured against
//! (`iziman compare`, the plots).
//!
//! The text format is CSV with the header `percent,joint,mean,sd`, one row per point: `percent` of
//! the gait cycle (0 to 100, from heel strike), `joint` one of `hip_pitch`, `knee_pitch`,
//! `ankle_pitch` (or `hip`, `knee`, `ankle`) or `pelvis_tilt` (the rows of `hip_roll` and
//! `pelvis_obliquity` are read past), `mean` and `sd` the angle and its standard deviation in
//! degrees, in `trajectory.csv`'s anatomical conventions. [`BUILTIN`] is the data shipped in
//! `data/normative/` (Schwartz et al. 2008, free speed; its README gives source and licence).

use std::sync::OnceLock;

/// The normative data shipped with iziman (`--reference builtin`).
pub const BUILTIN: &str = include_str!("../../data/normative/schwartz2008_free.csv");

/// One point of a reference curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    /// Percent of the gait cycle.
    pub percent: f64,
    /// Mean, degrees.
    pub mean: f64,
    /// Standard deviation, degrees.
    pub sd: f64,
}

/// Reference curves for hip, knee and ankle pitch, in that order.
pub type Bands = [Vec<RefPoint>; 3];

/// A parsed reference: the three sagittal joints and, when the file has it, the pelvis tilt.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Normative {
    /// Hip, knee and ankle pitch.
    pub bands: Bands,
    /// Anterior pelvis tilt (positive forward), the frame the source's hip angle is measured in.
    pub pelvis_tilt: Vec<RefPoint>,
}

/// Parses a reference in the module doc's format; the error names the line and what is wrong.
pub fn parse(text: &str) -> Result<Normative, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = lines.next().ok_or_else(|| "empty file".to_string())?;
    if header.split(',').map(str::trim).collect::<Vec<_>>() != ["percent", "joint", "mean", "sd"] {
        return Err(format!("header {header:?}, expected \"percent,joint,mean,sd\""));
    }
    let mut out = Normative::default();
    for (i, l) in lines.enumerate() {
        let c: Vec<&str> = l.split(',').map(str::trim).collect();
        if c.len() != 4 {
            return Err(format!("line {}: {} fields, expected 4", i + 2, c.len()));
        }
        let num = |k: usize, what: &str| -> Result<f64, String> {
            c[k].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("line {}: {what} {:?} is not a number", i + 2, c[k]))
        };
        let target = match c[1] {
            "hip" | "hip_pitch" => &mut out.bands[0],
            "knee" | "knee_pitch" => &mut out.bands[1],
            "ankle" | "ankle_pitch" => &mut out.bands[2],
            "pelvis_tilt" => &mut out.pelvis_tilt,
            "hip_roll" | "pelvis_obliquity" => continue,
            other => {
                return Err(format!(
                    "line {}: joint {other:?}, expected hip_pitch, knee_pitch, ankle_pitch or pelvis_tilt",
                    i + 2
                ));
            }
        };
        let p = RefPoint { percent: num(0, "percent")?, mean: num(2, "mean")?, sd: num(3, "sd")? };
        if !(0.0..=100.0).contains(&p.percent) || p.sd < 0.0 {
            return Err(format!("line {}: percent must be in [0, 100] and sd >= 0", i + 2));
        }
        // Joint angles, degrees: anything beyond a turn is not gait data (and no chart spans it).
        if p.mean.abs() > 360.0 || p.sd > 360.0 {
            return Err(format!("line {}: mean {} and sd {} must be angles within ±360 degrees", i + 2, c[2], c[3]));
        }
        target.push(p);
    }
    for band in out.bands.iter_mut().chain(std::iter::once(&mut out.pelvis_tilt)) {
        band.sort_by(|a, b| a.percent.total_cmp(&b.percent));
    }
    Ok(out)
}

/// The mean of a curve at `percent` of the cycle (the cycle wraps: 100 % is 0 % of the next),
/// linearly interpolated, degrees; 0 for an empty curve.
pub fn mean_at(band: &[RefPoint], percent: f64) -> f64 {
    let (Some(first), Some(last)) = (band.first(), band.last()) else { return 0.0 };
    let p = percent.rem_euclid(100.0);
    let k = band.partition_point(|q| q.percent <= p);
    let (a, b) = match k {
        0 => ((last.percent - 100.0, last.mean), (first.percent, first.mean)),
        k if k == band.len() => ((last.percent, last.mean), (first.percent + 100.0, first.mean)),
        k => ((band[k - 1].percent, band[k - 1].mean), (band[k].percent, band[k].mean)),
    };
    if b.0 - a.0 <= 0.0 {
        return a.1;
    }
    a.1 + (b.1 - a.1) * ((p - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
}

impl Normative {
    /// The built-in reference, parsed once.
    pub fn builtin() -> &'static Normative {
        static DATA: OnceLock<Normative> = OnceLock::new();
        // The file is part of the source; `the_builtin_reference_parses` keeps it parseable.
        DATA.get_or_init(|| parse(BUILTIN).unwrap_or_default())
    }

    /// The sagittal posture of the mean stride at `percent` of the cycle, radians, for a walker
    /// whose pelvis stays level: the thigh's angle from the vertical (the hip angle less the
    /// pelvis tilt), the knee flexion and the ankle dorsiflexion.
    pub fn posture(&self, percent: f64) -> [f64; 3] {
        let tilt = mean_at(&self.pelvis_tilt, percent);
        [
            (mean_at(&self.bands[0], percent) - tilt).to_radians(),
            mean_at(&self.bands[1], percent).to_radians(),
            mean_at(&self.bands[2], percent).to_radians(),
        ]
    }

    /// The sole's pitch to the ground at `percent` of the cycle, radians, toe up positive: thigh
    /// angle − knee flexion + dorsiflexion (0 for a flat foot under a level pelvis).
    pub fn foot_pitch(&self, percent: f64) -> f64 {
        let [thigh, knee, ankle] = self.posture(percent);
        thigh - knee + ankle
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_reference_parses() {
        let n = parse(BUILTIN).expect("the shipped reference parses");
        for band in n.bands.iter().chain(std::iter::once(&n.pelvis_tilt)) {
            assert_eq!(band.len(), 51);
        }
        assert_eq!(Normative::builtin(), &n);
    }

    #[test]
    fn interpolation_hits_the_points_and_wraps() {
        let n = Normative::builtin();
        let knee = &n.bands[1];
        // 100 % is 0 % of the next cycle.
        for p in knee.iter().filter(|p| p.percent < 100.0) {
            assert!((mean_at(knee, p.percent) - p.mean).abs() < 1e-12);
        }
        let mid = mean_at(knee, 1.0);
        assert!((mid - 0.5 * (knee[0].mean + knee[1].mean)).abs() < 1e-12);
        assert!((mean_at(knee, 101.0) - mid).abs() < 1e-12);
        // The knee flexes to about 60° in swing and the foot is steepest near toe-off.
        let peak = (60..90).map(|p| mean_at(knee, p as f64)).fold(0.0, f64::max);
        assert!(peak > 55.0 && peak < 65.0, "{peak}");
        assert!(n.foot_pitch(0.0).to_degrees() > 5.0 && n.foot_pitch(62.0).to_degrees() < -40.0);
    }

    #[test]
    fn a_bad_line_is_named() {
        let e = parse("percent,joint,mean,sd\n0,elbow,1,1\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("elbow"), "{e}");
        assert!(parse("a,b\n").unwrap_err().contains("header"));
        // An angle beyond a turn (1.7e308 drew a chart plotters could not lay out: "Bad layout").
        let e = parse("percent,joint,mean,sd\n0,knee_pitch,1.7e308,1\n").unwrap_err();
        assert!(e.contains("line 2") && e.contains("1.7e308") && e.contains("360"), "{e}");
        assert!(parse("percent,joint,mean,sd\n0,knee_pitch,-360,360\n").is_ok());
    }
}
