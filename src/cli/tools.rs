//! `iziman plot`, `check`, `zmp`, `compare` and `sim`.

use std::path::{Path, PathBuf};

use crate::cli::failure::Failure;
use crate::tools::check::check_dir;
use crate::tools::compare;
use crate::tools::plot::{PlotError, plot_run, read_reference};
use crate::tools::sim::{self, SimError, SimOptions};
use crate::tools::zmp_report;

/// `iziman plot DIR [--reference FILE]`.
pub(super) fn plot(dir: &Path, reference: Option<&Path>, png: bool) -> Result<bool, Failure> {
    let reference = reference.map(read_reference).transpose().map_err(|e| Failure::Input(e.into()))?;
    let written = plot_run(dir, reference.as_ref(), png).map_err(|e| match e {
        PlotError::Read(_) => Failure::Input(e.into()),
        e => Failure::Run(e.into()),
    })?;
    for p in written {
        outln!("{}", p.display());
    }
    Ok(true)
}

/// `iziman check DIR [--json]`: `Ok(false)` when an invariant is broken.
pub(super) fn check(dir: &Path, json: bool, partial: bool) -> Result<bool, Failure> {
    if partial {
        let p = crate::tools::check::check_partial(dir).map_err(|e| Failure::Input(e.into()))?;
        if json {
            outln!("{}", serde_json::to_string_pretty(&p).map_err(|e| Failure::Run(e.into()))?);
        } else {
            outln!("{}: PARTIAL: the run did not complete ({})", dir.display(), p.reason);
            for f in &p.findings {
                outln!("frame {:>5}  invariant {}  {}  (value {})", f.frame, f.invariant, f.what, f.value);
            }
            match p.findings.len() {
                0 => outln!("frames 0 to {}: every per-frame invariant holds", p.frames.saturating_sub(1)),
                n => outln!("{n} violations in frames 0 to {}", p.frames.saturating_sub(1)),
            }
        }
        return Ok(p.findings.is_empty());
    }
    let findings = check_dir(dir).map_err(|e| Failure::Input(e.into()))?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&findings).map_err(|e| Failure::Run(e.into()))?);
    } else if findings.is_empty() {
        outln!("{}: every invariant holds", dir.display());
    } else {
        for f in &findings {
            outln!("frame {:>5}  invariant {}  {}  (value {})", f.frame, f.invariant, f.what, f.value);
        }
        outln!("{} violations", findings.len());
    }
    Ok(findings.is_empty())
}

/// `iziman zmp DIR [--speeds …] [--gravity G] [--json]`.
pub(super) fn zmp(dir: &Path, speeds: &[f64], gravity: Option<f64>, json: bool) -> Result<bool, Failure> {
    let r = zmp_report::report(dir, speeds, gravity).map_err(|e| Failure::Input(e.into()))?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&r.table).map_err(|e| Failure::Run(e.into()))?);
    } else {
        out!("{}", zmp_report::render(dir, &r));
    }
    Ok(true)
}

/// `iziman compare DIR DIR… [--reference builtin|FILE] [--json]`.
pub(super) fn compare(dirs: &[PathBuf], reference: Option<&Path>, json: bool) -> Result<bool, Failure> {
    let dirs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
    let reference =
        reference.map(crate::tools::plot::read_reference).transpose().map_err(|e| Failure::Input(e.into()))?;
    let f = compare::compare(&dirs, reference.as_ref()).map_err(|e| Failure::Input(e.into()))?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&f).map_err(|e| Failure::Run(e.into()))?);
    } else {
        out!("{}", compare::render(&f));
    }
    Ok(true)
}

/// `iziman sim DIR [--speed S] [--friction F] [--mass-scale K] [--stiffness K] [--loaded L]
/// [--json]`: `Ok(false)` when the walker falls.
pub(super) fn sim(dir: &Path, o: &SimOptions, json: bool) -> Result<bool, Failure> {
    let r = sim::simulate(dir, o).map_err(|e| match e {
        SimError::Engine(_) => Failure::Run(e.into()),
        SimError::Interrupted => Failure::Interrupted("the replay stopped; nothing was written"),
        e => Failure::Input(e.into()),
    })?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&r).map_err(|e| Failure::Run(e.into()))?);
    } else {
        out!("{}", sim::render(dir, &r));
    }
    Ok(r["upright"].as_bool() == Some(true))
}

/// `iziman config`: the effective configuration (or its JSON Schema) on standard output.
pub(super) fn config(path: &Path, overrides: &[String], schema: bool) -> Result<bool, Failure> {
    if schema {
        let text = serde_json::to_string_pretty(&crate::config::json_schema()).unwrap_or_default();
        outln!("{text}");
        return Ok(true);
    }
    let input = |e: crate::config::ConfigError| Failure::Input(e.into());
    let (given, file) = crate::config::given_with(path, overrides).map_err(input)?;
    // A refusal of the walk the file plans names the field the user set that causes it.
    crate::config::resolve_given(&given, file.clone()).map_err(input)?;
    let effective = crate::config::effective(&file).map_err(input)?;
    for w in crate::config::no_effect(&given.table, &effective) {
        eprintln!("warning: {w}");
    }
    out!("{}", crate::config::describe(&effective, &given.table));
    Ok(true)
}

/// `iziman view DIR [--out FILE]`: the HTML page of the walk.
pub(super) fn view(dir: &Path, out: Option<&Path>) -> Result<bool, Failure> {
    let page = crate::tools::view::page(dir).map_err(|e| Failure::Input(e.into()))?;
    let target = out.map(Path::to_path_buf).unwrap_or_else(|| dir.join("view.html"));
    crate::cli::output::write_user_file("--out", &target, "view.html", page.as_bytes())?;
    Ok(true)
}

/// `iziman export DIR --to FORMAT [--out FILE] [--rate HZ] [--config FILE]`.
pub(super) fn export(
    dir: &Path,
    to: ExportFormat,
    out: Option<&Path>,
    rate: Option<f64>,
    config: Option<&Path>,
) -> Result<bool, Failure> {
    use crate::export::joints::{JointTrajectory, servo_goals};
    use ExportFormat as F;
    let input = |e: anyhow::Error| Failure::Input(e);
    let summary = crate::rundir::read_summary(dir).map_err(|e| input(e.into()))?;
    let walker = crate::rundir::walker_of(&summary).map_err(|e| input(e.into()))?;
    let gravity = crate::rundir::gravity_of(&summary, crate::rundir::SUMMARY).map_err(|e| input(e.into()))?;
    // A walk whose trunk turns gets models with a waist yaw joint, as the replay plays it.
    let rows = crate::rundir::read_trajectory(dir).map_err(|e| input(e.into()))?;
    let waist_yaw = crate::export::motion::turns_trunk(&rows);
    // The URDF (alone, or inside the MCAP): the gait's speed limit on every joint.
    let speed = summary["gait"]["max_joint_speed_deg_s"].as_f64().unwrap_or(300.0).to_radians();
    let urdf_options = crate::export::urdf::UrdfOptions {
        waist_yaw,
        ..crate::export::urdf::UrdfOptions::for_walker(&walker, speed, gravity)
    };
    let trajectory = || -> Result<JointTrajectory, Failure> {
        let t = JointTrajectory::from_rows(&rows).map_err(|e| input(e.into()))?;
        match rate {
            Some(r) => t.resample(r).map_err(|e| input(e.into())),
            None => Ok(t),
        }
    };
    if to == F::Mcap {
        let Some(path) = out else {
            return Err(input(anyhow::anyhow!("--to mcap writes a binary file: give it --out FILE")));
        };
        if rate.is_some() {
            return Err(input(anyhow::anyhow!("invalid --rate: --to mcap writes the walk's own frames")));
        }
        let urdf = crate::export::urdf::urdf(&walker, &urdf_options);
        let bytes = crate::tools::export::mcap_of(dir, &walker, &urdf).map_err(|e| match e {
            crate::tools::export::McapExportError::Mcap(_) => Failure::Run(e.into()),
            e => Failure::Input(e.into()),
        })?;
        crate::cli::output::write_user_file("--out", path, "walk.mcap", &bytes)?;
        return Ok(true);
    }
    let text = match to {
        F::Urdf => crate::export::urdf::urdf(&walker, &urdf_options),
        F::Mjcf => {
            let options = crate::export::mjcf::MjcfOptions {
                waist_yaw,
                ..crate::export::mjcf::MjcfOptions::for_walker(&walker, gravity)
            };
            crate::export::mjcf::mjcf(&walker, &options)
        }
        F::Csv => trajectory()?.csv(),
        F::Servo => {
            if waist_yaw {
                eprintln!(
                    "warning: {}: this walk turns its trunk (trajectory.csv's trunk_yaw), and a servo map has no \
                     waist: the goals carry the legs' joints only",
                    dir.display()
                );
            }
            let map = match config {
                Some(p) => crate::config::load(p).map_err(|e| input(e.into()))?.servo,
                None => crate::config::servo::ServoMap::default(),
            };
            servo_goals(&map, &trajectory()?).map_err(|e| input(e.into()))?
        }
        F::Mcap => unreachable!("written above"),
    };
    match out {
        Some(path) => crate::cli::output::write_user_file("--out", path, "export", text.as_bytes())?,
        None => out!("{text}"),
    }
    Ok(true)
}

/// The formats of `iziman export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// URDF robot description.
    Urdf,
    /// MuJoCo model.
    Mjcf,
    /// Joint trajectories, radians.
    Csv,
    /// Servo goal positions.
    Servo,
    /// ROS 2 messages in an MCAP file (needs --out).
    Mcap,
}
