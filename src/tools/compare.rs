//! Side-by-side figures of written walks (`iziman compare A B …`): what the paper's section 5
//! compares between its PSO gait and a classical one — the COM path, the joint curves, the
//! stability margins and the time. Everything is read back from `trajectory.csv` and
//! `summary.json`, so any two runs compare, whoever generated them.

use std::path::Path;

use serde::Serialize;

use crate::rundir::{L, R, ReadError, Row, read_summary, read_trajectory};
use crate::tools::human::{self, GaitFigures, JointLikeness};
use crate::tools::plot::Reference;

/// One leg's mean stride against the reference.
#[derive(Debug, Clone, Serialize)]
pub struct LegLikeness {
    /// `left` or `right`.
    pub leg: &'static str,
    /// Full cycles averaged into the mean stride.
    pub cycles: usize,
    /// Hip, knee and ankle pitch against the reference.
    pub joints: Vec<JointLikeness>,
}

/// Human-likeness of a run (with `--reference`).
#[derive(Debug, Clone, Serialize)]
pub struct Likeness {
    /// Speed, cadence, step length and support shares over the full cycles.
    pub gait: Option<GaitFigures>,
    /// Each leg with at least one full cycle.
    pub legs: Vec<LegLikeness>,
}

/// The figures of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Figures {
    /// The run directory.
    pub run: String,
    /// Frames written.
    pub frames: usize,
    /// Gait duration, s.
    pub duration_s: f64,
    /// Forward distance of the pelvis, m.
    pub distance_m: f64,
    /// Mean forward speed, m/s.
    pub speed_m_s: f64,
    /// Smallest and mean stability margin, m.
    pub min_margin_m: f64,
    /// Mean stability margin, m.
    pub mean_margin_m: f64,
    /// Largest lateral excursion of the COM from the walk's centre line, m.
    pub com_sway_m: f64,
    /// Length of the COM's ground path, m.
    pub com_path_m: f64,
    /// Largest joint speed of any joint, deg/s.
    pub peak_joint_speed_deg_s: f64,
    /// Root mean square joint acceleration over every joint and frame, deg/s² (smoothness).
    pub rms_joint_accel_deg_s2: f64,
    /// Range of each pitch joint (hip, knee, ankle, left then right), degrees.
    pub pitch_range_deg: [f64; 6],
    /// Vetoes during the search.
    pub vetoes: u64,
    /// Seconds from the first to the last frame's search (wall clock of the walk).
    pub walk_s: f64,
    /// Against the reference, when one is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub likeness: Option<Likeness>,
}

fn likeness(rows: &[Row], reference: &Reference) -> Likeness {
    let legs = [L, R]
        .into_iter()
        .filter_map(|leg| human::mean_stride(rows, leg))
        .map(|s| LegLikeness { leg: s.leg, cycles: s.cycles, joints: human::likeness(&s, reference) })
        .collect();
    Likeness { gait: human::gait_figures(rows), legs }
}

fn figures(dir: &Path, reference: Option<&Reference>) -> Result<Figures, ReadError> {
    let rows: Vec<Row> = read_trajectory(dir)?;
    let summary = read_summary(dir).unwrap_or(serde_json::Value::Null);
    let n = rows.len();
    let dt = if n > 1 { rows[1].t - rows[0].t } else { 0.0 };
    let duration = rows.last().map(|r| r.t).unwrap_or(0.0);
    let distance = if n > 0 { rows[n - 1].p[0].x - rows[0].p[0].x } else { 0.0 };
    let margins: Vec<f64> = rows.iter().map(|r| r.margin).collect();
    let centre = if n > 0 { 0.5 * (rows[0].com.y + rows[n - 1].com.y) } else { 0.0 };
    let mut path = 0.0;
    for w in rows.windows(2) {
        path += ((w[1].com.x - w[0].com.x).powi(2) + (w[1].com.y - w[0].com.y).powi(2)).sqrt();
    }
    let (mut peak, mut acc2, mut count) = (0.0f64, 0.0, 0usize);
    for k in 1..n {
        for j in 0..10 {
            peak = peak.max((rows[k].angles[j] - rows[k - 1].angles[j]).abs() / dt);
            if k + 1 < n {
                let a = (rows[k + 1].angles[j] - 2.0 * rows[k].angles[j] + rows[k - 1].angles[j]) / (dt * dt);
                acc2 += a * a;
                count += 1;
            }
        }
    }
    // Pitch columns: hip 0, knee 2, ankle 3 of each leg's five.
    let mut range = [0.0; 6];
    for (i, col) in [0usize, 2, 3, 5, 7, 8].into_iter().enumerate() {
        let (lo, hi) = rows
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| (lo.min(r.angles[col]), hi.max(r.angles[col])));
        range[i] = hi - lo;
    }
    Ok(Figures {
        run: dir.display().to_string(),
        frames: n,
        duration_s: duration,
        distance_m: distance,
        speed_m_s: if duration > 0.0 { distance / duration } else { 0.0 },
        min_margin_m: margins.iter().copied().fold(f64::INFINITY, f64::min),
        mean_margin_m: margins.iter().sum::<f64>() / n.max(1) as f64,
        com_sway_m: rows.iter().map(|r| (r.com.y - centre).abs()).fold(0.0, f64::max),
        com_path_m: path,
        peak_joint_speed_deg_s: peak,
        rms_joint_accel_deg_s2: (acc2 / count.max(1) as f64).sqrt(),
        pitch_range_deg: range,
        vetoes: summary["vetoes"].as_u64().unwrap_or(0),
        walk_s: summary["walk_s"].as_f64().unwrap_or(f64::NAN),
        likeness: reference.map(|r| likeness(&rows, r)),
    })
}

/// The figures of every run, against `reference` when given.
pub fn compare(dirs: &[&Path], reference: Option<&Reference>) -> Result<Vec<Figures>, ReadError> {
    dirs.iter().map(|d| figures(d, reference)).collect()
}

/// A cell of the spatio-temporal figures, `-` when the run has no full cycle.
fn gait_cell(r: &Figures, f: impl Fn(&GaitFigures) -> String) -> String {
    r.likeness.as_ref().and_then(|l| l.gait.as_ref()).map(f).unwrap_or_else(|| "-".into())
}

/// The figures as a table, one column per run.
pub fn render(runs: &[Figures]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let row = |s: &mut String, name: &str, f: &dyn Fn(&Figures) -> String| {
        let _ = write!(s, "{name:<34}");
        for r in runs {
            let _ = write!(s, " {:>16}", f(r));
        }
        s.push('\n');
    };
    row(&mut s, "run", &|r| r.run.rsplit('/').next().unwrap_or("").to_string());
    row(&mut s, "frames", &|r| r.frames.to_string());
    row(&mut s, "gait duration (s)", &|r| format!("{:.2}", r.duration_s));
    row(&mut s, "pelvis travel (m)", &|r| format!("{:.3}", r.distance_m));
    row(&mut s, "speed (m/s)", &|r| format!("{:.4}", r.speed_m_s));
    row(&mut s, "min margin (m)", &|r| format!("{:.4}", r.min_margin_m));
    row(&mut s, "mean margin (m)", &|r| format!("{:.4}", r.mean_margin_m));
    row(&mut s, "COM lateral sway (m)", &|r| format!("{:.4}", r.com_sway_m));
    row(&mut s, "COM ground path (m)", &|r| format!("{:.3}", r.com_path_m));
    row(&mut s, "peak joint speed (deg/s)", &|r| format!("{:.0}", r.peak_joint_speed_deg_s));
    row(&mut s, "RMS joint accel. (deg/s²)", &|r| format!("{:.0}", r.rms_joint_accel_deg_s2));
    for (i, name) in ["l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle"].iter().enumerate() {
        row(&mut s, &format!("{name} pitch range (deg)"), &|r| format!("{:.1}", r.pitch_range_deg[i]));
    }
    row(&mut s, "vetoes", &|r| r.vetoes.to_string());
    row(&mut s, "walk wall time (s)", &|r| format!("{:.3}", r.walk_s));
    if runs.iter().any(|r| r.likeness.is_some()) {
        s.push_str("\nagainst the reference (mean stride of the full cycles)\n");
        row(&mut s, "speed, full cycles (m/s)", &|r| gait_cell(r, |g| format!("{:.3}", g.speed_m_s)));
        row(&mut s, "cadence (steps/min)", &|r| gait_cell(r, |g| format!("{:.1}", g.cadence_steps_min)));
        row(&mut s, "step length (m)", &|r| gait_cell(r, |g| format!("{:.3}", g.step_length_m)));
        row(&mut s, "stance share", &|r| gait_cell(r, |g| format!("{:.2}", g.stance_share)));
        row(&mut s, "swing share", &|r| gait_cell(r, |g| format!("{:.2}", g.swing_share)));
        row(&mut s, "double-support share", &|r| gait_cell(r, |g| format!("{:.2}", g.double_support_share)));
        for leg in ["left", "right"] {
            for joint in human::JOINTS {
                let of = |r: &Figures| -> Option<JointLikeness> {
                    let l = r.likeness.as_ref()?.legs.iter().find(|l| l.leg == leg)?;
                    l.joints.iter().find(|j| j.joint == joint).cloned()
                };
                let name = format!("{} {joint}", &leg[..1]);
                row(&mut s, &format!("{name} r"), &|r| of(r).map(|j| format!("{:.2}", j.r)).unwrap_or("-".into()));
                row(&mut s, &format!("{name} RMS diff. (deg)"), &|r| {
                    of(r).map(|j| format!("{:.1}", j.rms_deg)).unwrap_or("-".into())
                });
                row(&mut s, &format!("{name} ROM ours/ref (deg)"), &|r| {
                    of(r).map(|j| format!("{:.1}/{:.1}", j.rom_deg, j.reference_rom_deg)).unwrap_or("-".into())
                });
            }
        }
    }
    s
}
