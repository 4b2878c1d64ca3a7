//! The run directory: `trajectory.csv` and `summary.json` exactly as GAIT.md specifies. Every
//! file is written to a temporary name in the same directory and renamed into place, so a reader
//! never sees half a file.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use serde_json::json;

use crate::agents::coordinator::{FrameRecord, Walk};
use crate::config::{RunConfig, StabilityModel};
use crate::kinematics::Vec3;
use crate::protocol::VetoReason;

/// The CSV header, GAIT.md's column order.
pub const HEADER: &str = "frame,t,phase,support,\
pelvis_x,pelvis_y,pelvis_z,neck_x,neck_y,neck_z,\
l_hip_x,l_hip_y,l_hip_z,l_knee_x,l_knee_y,l_knee_z,l_ankle_x,l_ankle_y,l_ankle_z,\
l_heel_x,l_heel_y,l_heel_z,l_toe_x,l_toe_y,l_toe_z,\
r_hip_x,r_hip_y,r_hip_z,r_knee_x,r_knee_y,r_knee_z,r_ankle_x,r_ankle_y,r_ankle_z,\
r_heel_x,r_heel_y,r_heel_z,r_toe_x,r_toe_y,r_toe_z,\
l_hip_pitch,l_hip_roll,l_knee_pitch,l_ankle_pitch,l_ankle_roll,\
r_hip_pitch,r_hip_roll,r_knee_pitch,r_ankle_pitch,r_ankle_roll,\
com_x,com_y,com_z,margin,fitness";

fn push3(s: &mut String, v: &Vec3) {
    // `{}` prints the shortest text that reads back to the same f64.
    let _ = write!(s, ",{},{},{}", v.x, v.y, v.z);
}

/// One CSV row (no newline).
pub fn row(f: &FrameRecord, dt: f64) -> String {
    let mut s = String::with_capacity(1024);
    let _ = write!(s, "{},{},{},{}", f.frame, f.frame as f64 * dt, f.phase.name(), f.support.name());
    let b = &f.eval.body;
    push3(&mut s, &b.pelvis);
    push3(&mut s, &b.neck);
    for leg in &b.legs {
        for p in [&leg.hip, &leg.knee, &leg.ankle, &leg.heel, &leg.toe] {
            push3(&mut s, p);
        }
    }
    for a in f.eval.pose.flat10() {
        let _ = write!(s, ",{}", a.to_degrees());
    }
    push3(&mut s, &f.eval.com);
    let _ = write!(s, ",{},{}", f.eval.margin, f.eval.eq14);
    s
}

/// The whole `trajectory.csv`.
pub fn trajectory_csv(walk: &Walk, dt: f64) -> String {
    let mut s = String::with_capacity(64 + walk.frames.len() * 1100);
    s.push_str(HEADER);
    s.push('\n');
    for f in &walk.frames {
        s.push_str(&row(f, dt));
        s.push('\n');
    }
    s
}

/// Where the run came from and what it cost, for `summary.json`.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Wall-clock seconds of the walk.
    pub wall_s: f64,
    /// "in-process" or "multi-process".
    pub mode: &'static str,
    /// Role, pid and peak RSS in kB of every agent process (empty in one process).
    pub processes: Vec<(String, u32, Option<u64>)>,
    /// Agent restarts.
    pub restarts: u64,
    /// The run's iceoryx2 prefix (empty in one process).
    pub prefix: String,
    /// Seconds of the walk itself: `wall_s` less process start-up and stop.
    pub walk_s: f64,
}

impl RunInfo {
    /// A one-process run.
    pub fn in_process(wall_s: f64) -> Self {
        Self { wall_s, mode: "in-process", processes: Vec::new(), restarts: 0, prefix: String::new(), walk_s: wall_s }
    }
}

/// The `summary.json` document.
pub fn summary(cfg: &RunConfig, walk: &Walk, info: &RunInfo) -> serde_json::Value {
    let w = &cfg.walker;
    let g = &cfg.gait;
    let first = &walk.frames[0].eval.body;
    let last = &walk.frames[walk.frames.len() - 1].eval.body;
    let mid = |b: &crate::kinematics::Body| 0.5 * (b.legs[0].ankle.x + b.legs[1].ankle.x);
    let full: Vec<f64> = walk.steps.iter().filter(|s| s.full).map(|s| s.length).collect();
    let all: Vec<f64> = walk.steps.iter().map(|s| s.length).collect();
    let lengths = if full.is_empty() { &all } else { &full };
    let mean = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
    let min_margin = walk.frames.iter().map(|f| f.eval.margin).fold(f64::INFINITY, f64::min);
    let deg = |v: [f64; 2]| [v[0].to_degrees(), v[1].to_degrees()];
    let mut by_reason = serde_json::Map::new();
    for (i, r) in VetoReason::ALL.iter().enumerate() {
        by_reason.insert(r.name().to_string(), json!(walk.stats.vetoes[i]));
    }
    json!({
        "seed": cfg.seed,
        "steps": walk.steps.len(),
        "frames": walk.frames.len(),
        "dt_s": g.dt,
        "duration_s": (walk.frames.len().saturating_sub(1)) as f64 * g.dt,
        "distance_m": mid(last) - mid(first),
        "mean_step_length_m": mean,
        "min_margin_m": min_margin,
        "vetoes": walk.stats.total_vetoes(),
        "vetoes_by_reason": by_reason,
        "holds": walk.stats.holds,
        "iterations": walk.stats.iterations,
        "evaluations": walk.stats.evaluations,
        "rounds": walk.stats.rounds,
        "wall_s": info.wall_s,
        "walk_s": info.walk_s,
        "frames_per_s": walk.frames.len() as f64 / info.walk_s.max(1e-9),
        "mode": info.mode,
        "processes": info.processes.iter().map(|(role, pid, rss)| json!({"role": role, "pid": pid, "peak_rss_kb": rss})).collect::<Vec<_>>(),
        "restarts": info.restarts,
        "prefix": info.prefix,
        "stability": {
            "model": match cfg.stability.model { StabilityModel::Static => "static", StabilityModel::Zmp => "zmp" },
            "gravity_m_s2": cfg.stability.gravity_m_s2,
        },
        "arbitration": { "tolerance_deg": cfg.arbitration.tolerance.to_degrees(), "swarm_rank": cfg.arbitration.swarm_rank },
        "controllers": cfg.controllers.iter().map(|c| json!({"name": c.name, "claims": c.claims.names(), "rank": c.rank, "command": c.command})).collect::<Vec<_>>(),
        "walker": {
            "height_m": w.height,
            "mass_kg": w.mass,
            "foot_length_m": w.foot_length,
            "foot_breadth_m": w.foot_breadth,
            "shank_m": w.shank,
            "thigh_m": w.thigh,
            "ankle_height_m": w.ankle_height,
            "leg_length_m": w.leg_length,
            "inter_hip_m": w.inter_hip,
            "hat_m": w.hat,
            "heel_to_ankle_m": w.heel_to_ankle,
            "length_fractions": w.length_fractions,
            "mass_fractions": w.mass_fractions,
            "com_fractions": w.com_fractions,
            "segment_mass_kg": w.segment_mass,
            "joint_limits_deg": {
                "hip_pitch": deg(w.limits.hip_pitch),
                "hip_roll": deg(w.limits.hip_roll),
                "knee_pitch": deg(w.limits.knee_pitch),
                "ankle_pitch": deg(w.limits.ankle_pitch),
                "ankle_roll": deg(w.limits.ankle_roll),
            },
        },
        "gait": {
            "steps": g.steps,
            "step_length_m": g.step_length,
            "clearance_m": g.clearance,
            "dt_s": g.dt,
            "min_margin_m": g.min_margin,
            "max_joint_speed_deg_s": g.max_joint_speed.to_degrees(),
            "stance_knee_deg": g.stance_knee.to_degrees(),
            "first_swing": g.first_swing,
        },
        "swarm": {
            "particles": cfg.swarm.particles,
            "iterations": cfg.swarm.iterations,
            "rounds": cfg.swarm.rounds,
            "variant": cfg.swarm.pso.variant,
            "inertia": cfg.swarm.pso.inertia,
            "chi": cfg.swarm.pso.chi,
            "c1": cfg.swarm.pso.c1,
            "c2": cfg.swarm.pso.c2,
            "topology": cfg.swarm.pso.topology,
            "search_step_deg": cfg.swarm.search_step_rad.to_degrees(),
        },
        "step_records": walk.steps.iter().map(|s| json!({
            "step": s.step,
            "swing": s.swing.name(),
            "length_m": s.length,
            "travel_m": s.travel,
            "swing_frames": s.swing_frames,
            "shift_frames": s.shift_frames,
            "full": s.full,
        })).collect::<Vec<_>>(),
    })
}

/// Writes `bytes` to `dir/name` through a temporary file and a rename.
pub fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, dir.join(name))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Marks a run directory as incomplete: `incomplete.json` says why and how far the walk got, and
/// no `trajectory.csv` or `summary.json` that could pass for a whole run is left in it.
pub fn write_incomplete(
    dir: &Path,
    reason: &str,
    frames: usize,
    prefix: &str,
    partial: Option<&str>,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for stale in ["trajectory.csv", "summary.json"] {
        let _ = std::fs::remove_file(dir.join(stale));
    }
    if let Some(csv) = partial {
        write_atomic(dir, "trajectory.partial.csv", csv.as_bytes())?;
    }
    let doc = json!({ "complete": false, "reason": reason, "frames_committed": frames, "prefix": prefix });
    write_atomic(dir, "incomplete.json", format!("{doc:#}\n").as_bytes())
}

/// Writes the run directory (created if missing).
pub fn write_run(dir: &Path, cfg: &RunConfig, walk: &Walk, info: &RunInfo) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let summary = serde_json::to_string_pretty(&summary(cfg, walk, info)).map_err(std::io::Error::other)?;
    let _ = std::fs::remove_file(dir.join("incomplete.json"));
    let _ = std::fs::remove_file(dir.join("trajectory.partial.csv"));
    write_atomic(dir, "trajectory.csv", trajectory_csv(walk, cfg.gait.dt).as_bytes())?;
    write_atomic(dir, "summary.json", format!("{summary}\n").as_bytes())
}
