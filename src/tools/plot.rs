//! The plots of a run (SVG, plotters), written by `iziman run` into `DIR/plots/` and by
//! `iziman plot DIR`:
//! - `joint_angles.svg`: hip, knee and ankle pitch of both legs over one gait cycle in percent
//!   (the paper's Fig. 6b), with an optional reference band behind the curves;
//! - `com_path.svg`: the COM projection over the footprints, top view (Figs. 5, 6c/d);
//! - `stick_figures.svg`: side-view stick figures of successive frames (Fig. 6a);
//! - `convergence.svg`: the search's fitness against exchange round for a few frames.
//!
//! The reference file (`--reference FILE`) is CSV with the header `percent,joint,mean,sd`
//! ([`crate::model::normative`] gives the format); the band drawn is mean ± sd.
//! `--reference builtin` is the normative data shipped in
//! `data/normative/` (Schwartz et al. 2008, free speed; its README says what it is).

use std::path::Path;

use plotters::prelude::*;

use crate::rundir::{ANKLE, HEEL, HIP, KNEE, L, R, Row, TOE, read_summary, read_trajectory};
use crate::tools::inspect::read_traces;

/// Why plots could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The run directory could not be read.
    #[error(transparent)]
    Read(#[from] crate::rundir::ReadError),
    /// The reference file is unreadable or malformed.
    #[error("reference {path}: {message}")]
    Reference {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Drawing or writing failed.
    #[error("plot {name}: {message}")]
    Draw {
        /// The plot.
        name: String,
        /// Why.
        message: String,
    },
}

pub use crate::model::normative::RefPoint;

/// Reference bands for hip, knee and ankle.
pub type Reference = crate::model::normative::Bands;

/// The normative data shipped with iziman (`--reference builtin`).
pub const BUILTIN_REFERENCE: &str = crate::model::normative::BUILTIN;

/// Reads a reference file (format in the module doc), or the built-in one for `builtin`.
pub fn read_reference(path: &Path) -> Result<Reference, PlotError> {
    if path == Path::new("builtin") {
        return parse_reference(BUILTIN_REFERENCE, path);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| PlotError::Reference { path: path.display().to_string(), message: e.to_string() })?;
    parse_reference(&text, path)
}

/// Parses reference text (`path` names it in errors).
pub fn parse_reference(text: &str, path: &Path) -> Result<Reference, PlotError> {
    crate::model::normative::parse(text)
        .map(|n| n.bands)
        .map_err(|message| PlotError::Reference { path: path.display().to_string(), message })
}

fn draw_err(name: &str) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError::Draw { name: name.into(), message: e.to_string() }
}

/// Frames of the left foot's footfalls (end of a single support on the right).
fn left_footfalls(rows: &[Row]) -> Vec<usize> {
    (1..rows.len()).filter(|&i| rows[i - 1].support == "right" && rows[i].support == "both").collect()
}

const LEFT: RGBColor = RGBColor(31, 119, 180);
const RIGHT: RGBColor = RGBColor(214, 39, 40);

fn joint_angles(rows: &[Row], reference: Option<&Reference>, path: &Path) -> Result<(), PlotError> {
    let name = "joint_angles";
    let e = draw_err(name);
    // Each leg's mean stride from its own heel strikes (GAIT.md "human-likeness"), when the walk
    // has full cycles of both; else one stride of the left leg with the right leg beside it.
    let strides = crate::tools::human::mean_stride(rows, L).zip(crate::tools::human::mean_stride(rows, R));
    let falls = left_footfalls(rows);
    let (a, b) =
        if falls.len() >= 3 { (falls[falls.len() / 2 - 1], falls[falls.len() / 2]) } else { (0, rows.len() - 1) };
    let span = (b - a).max(1) as f64;
    let title = match &strides {
        Some((l, r)) => format!(
            "Mean stride of each leg, from its own heel strike ({} left and {} right cycles)",
            l.cycles, r.cycles
        ),
        None => "Joint angles over one gait cycle (left heel strike to left heel strike)".to_string(),
    };
    let root = SVGBackend::new(path, (900, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled(&title, ("sans-serif", 20)).map_err(|x| e(&x))?;
    for (k, (area, (joint, col))) in
        root.split_evenly((3, 1)).iter().zip([("hip", 0usize), ("knee", 2), ("ankle", 3)]).enumerate()
    {
        let series = |off: usize| {
            rows[a..=b]
                .iter()
                .enumerate()
                .map(move |(i, r)| (100.0 * i as f64 / span, r.angles[off + col]))
                .collect::<Vec<_>>()
        };
        let mean = |s: &crate::tools::human::Stride| {
            s.angles[k].iter().enumerate().map(|(p, v)| (p as f64, *v)).collect::<Vec<_>>()
        };
        let (ls, rs) = match &strides {
            Some((l, r)) => (mean(l), mean(r)),
            None => (series(0), series(5)),
        };
        let band = reference.map(|r| r[k].clone()).unwrap_or_default();
        let vals = ls.iter().chain(&rs).map(|p| p.1).chain(band.iter().flat_map(|p| [p.mean - p.sd, p.mean + p.sd]));
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let pad = ((hi - lo) * 0.1).max(1.0);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{joint} pitch"), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0f64..100f64, (lo - pad)..(hi + pad))
            .map_err(|x| e(&x))?;
        chart.configure_mesh().x_desc("gait cycle (%)").y_desc("angle (°)").draw().map_err(|x| e(&x))?;
        if !band.is_empty() {
            let mut poly: Vec<(f64, f64)> = band.iter().map(|p| (p.percent, p.mean + p.sd)).collect();
            poly.extend(band.iter().rev().map(|p| (p.percent, p.mean - p.sd)));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, RGBColor(160, 160, 160).mix(0.35).filled())))
                .map_err(|x| e(&x))?
                .label("reference (mean ± sd)")
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], RGBColor(160, 160, 160).mix(0.35).filled())
                });
        }
        chart
            .draw_series(LineSeries::new(ls, LEFT.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label("left")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], LEFT.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(rs, RIGHT.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label("right")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RIGHT.stroke_width(2)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

fn sole(r: &Row, leg: usize, breadth: f64) -> Vec<(f64, f64)> {
    let (h, t) = (r.p[leg + HEEL], r.p[leg + TOE]);
    let d = (t - h).xy();
    let n = if d.norm() > 0.0 {
        nalgebra::Vector2::new(-d.y, d.x) / d.norm() * 0.5 * breadth
    } else {
        nalgebra::Vector2::new(0.0, 0.5 * breadth)
    };
    vec![
        (h.x - n.x, h.y - n.y),
        (t.x - n.x, t.y - n.y),
        (t.x + n.x, t.y + n.y),
        (h.x + n.x, h.y + n.y),
        (h.x - n.x, h.y - n.y),
    ]
}

fn com_path(rows: &[Row], foot_breadth: f64, path: &Path) -> Result<(), PlotError> {
    let name = "com_path";
    let e = draw_err(name);
    // Every distinct planted position of each foot.
    let mut prints: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
    for r in rows {
        for (leg, label) in [(L, "left"), (R, "right")] {
            if r.support == "both" || r.support == label {
                let s = sole(r, leg, foot_breadth);
                if !prints
                    .iter()
                    .any(|(l, p)| *l == leg && (p[0].0 - s[0].0).abs() < 1e-9 && (p[0].1 - s[0].1).abs() < 1e-9)
                {
                    prints.push((leg, s));
                }
            }
        }
    }
    let xs = prints.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)).chain(rows.iter().map(|r| r.com.x));
    let ys = prints.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)).chain(rows.iter().map(|r| r.com.y));
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (padx, pady) = ((x1 - x0) * 0.05, (y1 - y0) * 0.15);
    let width = 1100u32;
    let height =
        ((width as f64 - 120.0) * (y1 - y0 + 2.0 * pady) / (x1 - x0 + 2.0 * padx) + 160.0).clamp(300.0, 900.0) as u32;
    let root = SVGBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("COM projection over the footprints (top view)", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - padx)..(x1 + padx), (y0 - pady)..(y1 + pady))
        .map_err(|x| e(&x))?;
    chart.configure_mesh().x_desc("x, forward (m)").y_desc("y, left (m)").draw().map_err(|x| e(&x))?;
    for (leg, label, col) in [(L, "left sole", LEFT), (R, "right sole", RIGHT)] {
        let polys: Vec<_> = prints
            .iter()
            .filter(|(l, _)| *l == leg)
            .map(|(_, p)| Polygon::new(p.clone(), col.mix(0.25).filled()))
            .collect();
        chart
            .draw_series(polys)
            .map_err(|x| e(&x))?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], col.mix(0.25).filled()));
    }
    chart
        .draw_series(LineSeries::new(rows.iter().map(|r| (r.com.x, r.com.y)), BLACK.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label("COM projection")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

fn stick_figures(rows: &[Row], path: &Path) -> Result<(), PlotError> {
    let name = "stick_figures";
    let e = draw_err(name);
    let every = (rows.len() / 40).max(1);
    let (x0, x1) = rows
        .iter()
        .flat_map(|r| r.p.iter().map(|p| p.x))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let z1 = rows.iter().map(|r| r.p[1].z).fold(0.0, f64::max);
    let pad = 0.05 * (x1 - x0).max(z1);
    let height = 700u32;
    let width =
        ((height as f64 - 100.0) * (x1 - x0 + 2.0 * pad) / (z1 + 2.0 * pad) + 120.0).clamp(500.0, 2000.0) as u32;
    let root = SVGBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Side view, every {every} frames"), ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), (-pad)..(z1 + pad))
        .map_err(|x| e(&x))?;
    chart.configure_mesh().x_desc("x, forward (m)").y_desc("z, up (m)").draw().map_err(|x| e(&x))?;
    chart.draw_series(LineSeries::new([(x0 - pad, 0.0), (x1 + pad, 0.0)], BLACK)).map_err(|x| e(&x))?;
    let frames: Vec<&Row> = rows.iter().step_by(every).collect();
    let trunk: Vec<_> = frames
        .iter()
        .map(|r| PathElement::new(vec![(r.p[0].x, r.p[0].z), (r.p[1].x, r.p[1].z)], BLACK.mix(0.5)))
        .collect();
    chart
        .draw_series(trunk)
        .map_err(|x| e(&x))?
        .label("trunk (pelvis to neck)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for (leg, label, col) in [(L, "left leg", LEFT), (R, "right leg", RIGHT)] {
        let legs: Vec<_> = frames
            .iter()
            .map(|r| {
                PathElement::new(
                    [HIP, KNEE, ANKLE, HEEL, TOE, ANKLE]
                        .iter()
                        .map(|k| (r.p[leg + k].x, r.p[leg + k].z))
                        .collect::<Vec<_>>(),
                    col.mix(0.6),
                )
            })
            .collect();
        chart
            .draw_series(legs)
            .map_err(|x| e(&x))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

/// `(frame, fitness before the search and after each round, relative to before)` of the
/// committed attempts, from the coordinator's trace.
fn convergence_data(dir: &Path) -> Vec<(u64, Vec<f64>)> {
    let Ok(lines) = read_traces(dir) else { return Vec::new() };
    let mut by_frame: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
    for l in lines.iter().filter(|l| l.message == "search converged") {
        let (Some(f), Some(list)) =
            (l.fields.get("frame").and_then(|v| v.as_u64()), l.fields.get("fitness_by_round").and_then(|v| v.as_str()))
        else {
            continue;
        };
        let start = l.fields.get("start_fitness").and_then(|v| v.as_f64()).filter(|s| *s > 0.0);
        let v: Vec<f64> = list.split(',').filter_map(|x| x.parse().ok()).collect();
        if let (Some(start), false) = (start, v.is_empty()) {
            by_frame.insert(f, std::iter::once(1.0).chain(v.iter().map(|x| x / start)).collect());
        }
    }
    by_frame.into_iter().collect()
}

fn convergence(dir: &Path, path: &Path) -> Result<(), PlotError> {
    let name = "convergence";
    let e = draw_err(name);
    let data = convergence_data(dir);
    let picked: Vec<&(u64, Vec<f64>)> = if data.len() <= 4 {
        data.iter().collect()
    } else {
        (1..=4).map(|k| &data[k * (data.len() - 1) / 5]).collect()
    };
    let rounds = picked.iter().map(|(_, v)| v.len().saturating_sub(1)).max().unwrap_or(1);
    let (lo, hi) = picked
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo, hi.max(lo + 1e-9)) } else { (0.0, 1.0) };
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Search convergence: fitness of the assembled posture, relative to the memory posture",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..(rounds.max(1) as f64), (lo - 0.05 * (hi - lo))..(hi + 0.05 * (hi - lo)))
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("exchange round (0: before the search)")
        .y_desc("fitness / fitness before the search")
        .draw()
        .map_err(|x| e(&x))?;
    for (k, (frame, v)) in picked.iter().enumerate() {
        let col = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(v.iter().enumerate().map(|(i, f)| (i as f64, *f)), col.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(format!("frame {frame}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))
}

/// Names of the four plots, as written into `DIR/plots/`.
pub const PLOTS: [&str; 4] = ["joint_angles.svg", "com_path.svg", "stick_figures.svg", "convergence.svg"];

/// Writes the four plots of a run into `DIR/plots/` (each through a temporary file and a rename).
pub fn plot_run(dir: &Path, reference: Option<&Reference>) -> Result<Vec<std::path::PathBuf>, PlotError> {
    let rows = read_trajectory(dir)?;
    let summary = read_summary(dir).unwrap_or_default();
    let breadth = summary["walker"]["foot_breadth_m"].as_f64().unwrap_or(0.055 * 0.4);
    let out = dir.join("plots");
    std::fs::create_dir_all(&out).map_err(|x| draw_err("plots")(&x))?;
    let mut written = Vec::new();
    for name in PLOTS {
        let tmp = out.join(format!(".{name}.tmp-{}", std::process::id()));
        let r = match name {
            "joint_angles.svg" => joint_angles(&rows, reference, &tmp),
            "com_path.svg" => com_path(&rows, breadth, &tmp),
            "stick_figures.svg" => stick_figures(&rows, &tmp),
            _ => convergence(dir, &tmp),
        };
        if let Err(err) = r {
            let _ = std::fs::remove_file(&tmp);
            return Err(err);
        }
        std::fs::rename(&tmp, out.join(name)).map_err(|x| draw_err(name)(&x))?;
        written.push(out.join(name));
    }
    Ok(written)
}
