//! Writing a run directory: `trajectory.csv`, `summary.json`, or `incomplete.json` for a run that
//! did not finish. Every file goes through [`write_atomic`], so a reader never sees half a file.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Value, json};

use crate::config::{RunConfig, StabilityModel};
use crate::model::gait::VetoReason;
use crate::model::joint::{Side, Vec3};
use crate::model::kinematics::{Body, LegPoints};
use crate::model::plan::Timing;
use crate::model::polygon::{Polygon, contact_corners, support_polygon};
use crate::model::trunk;
use crate::model::walk::{FrameRecord, Support, Walk};
use crate::model::walker::Walker;
use crate::model::zmp;
use crate::rundir::layout::{
    HEADER, INCOMPLETE, PARTIAL, PLOTS, SUMMARY, TRAJECTORY, TRUNK_COLUMN, ZMP_COLUMNS, write_atomic,
};

/// The number as the shortest text that reads back to the same `f64`: plain where that is short
/// (`0.0456`, `12.5`), with an exponent for the very small and the very large (`3.4694e-18`, not
/// `0.0000000000000000034694`), and never `-0`.
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v == 0.0 {
            f.write_str("0")
        } else if (1e-5..1e16).contains(&v.abs()) || !v.is_finite() {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

fn push3(s: &mut String, v: &Vec3) {
    let _ = write!(s, ",{},{},{}", Num(v.x), Num(v.y), Num(v.z));
}

/// One CSV row (no newline): the contract's columns, then the ZMP columns (`zmp` and the sole
/// breadth of the walker, for its margin), then the trunk's yaw (`trunk_yaw`, rad).
pub fn row(f: &FrameRecord, dt: f64, zmp: [f64; 2], foot_breadth: f64, trunk_yaw: f64) -> String {
    let mut s = String::with_capacity(1024);
    let _ = write!(s, "{},{},{},{}", f.frame, Num(f.frame as f64 * dt), f.phase.name(), f.support.name());
    let b = &f.eval.body;
    push3(&mut s, &b.pelvis);
    push3(&mut s, &b.neck);
    for leg in &b.legs {
        for p in [&leg.hip, &leg.knee, &leg.ankle, &leg.heel, &leg.toe] {
            push3(&mut s, p);
        }
    }
    for a in f.eval.pose.flat10() {
        let _ = write!(s, ",{}", Num(a.to_degrees()));
    }
    push3(&mut s, &f.eval.com);
    let _ = write!(s, ",{},{}", Num(f.eval.margin), Num(f.eval.eq14));
    let margin = support_polygon_of(f, foot_breadth).margin(zmp);
    let _ = write!(s, ",{},{},{}", Num(zmp[0]), Num(zmp[1]), Num(margin));
    let _ = write!(s, ",{}", Num(trunk_yaw.to_degrees()));
    s
}

/// The support polygon of a committed frame, from its soles as written.
fn support_polygon_of(f: &FrameRecord, foot_breadth: f64) -> Polygon {
    let sole = |leg: &LegPoints| contact_corners(&leg.heel, &leg.toe, foot_breadth);
    let [l, r] = &f.eval.body.legs;
    match f.support {
        Support::Both => support_polygon(&[sole(l), sole(r)]),
        Support::One(Side::Left) => support_polygon(&[sole(l)]),
        Support::One(Side::Right) => support_polygon(&[sole(r)]),
    }
}

/// The smallest `zmp_margin` of a walk: the contract's ZMP (central difference, under `gravity`)
/// in each frame's support polygon, as `trajectory.csv` writes it.
pub fn min_zmp_margin(walk: &Walk, walker: &Walker, dt: f64, gravity: f64) -> f64 {
    let coms: Vec<Vec3> = walk.frames.iter().map(|f| f.eval.com).collect();
    walk.frames
        .iter()
        .zip(zmp::central(&coms, dt, gravity))
        .map(|(f, z)| support_polygon_of(f, walker.foot_breadth).margin(z))
        .fold(f64::INFINITY, f64::min)
}

/// The whole `trajectory.csv` of a walk under `cfg` (its walker, its frames `dt` apart, and
/// whether its trunk counter-rotates).
pub fn trajectory_csv(walk: &Walk, cfg: &RunConfig) -> String {
    let (walker, dt) = (&cfg.walker, cfg.gait.dt);
    let mut s = String::with_capacity(64 + walk.frames.len() * 1200);
    s.push_str(HEADER);
    s.push(',');
    s.push_str(ZMP_COLUMNS);
    s.push(',');
    s.push_str(TRUNK_COLUMN);
    s.push('\n');
    let coms: Vec<Vec3> = walk.frames.iter().map(|f| f.eval.com).collect();
    let zmps = zmp::central(&coms, dt, cfg.stability.gravity_m_s2);
    let yaw = trunk_yaw(walk, walker, &zmps, dt, cfg.gait.trunk_counter_rotation);
    for ((f, zmp), yaw) in walk.frames.iter().zip(zmps).zip(yaw) {
        s.push_str(&row(f, dt, zmp, walker.foot_breadth, yaw));
        s.push('\n');
    }
    s
}

/// The trunk's yaw in every frame of `walk`, rad: its counter-rotation ([`trunk::counter_rotation`]
/// of the moments about each frame's contract ZMP `zmps`) when `turns`, else zero.
pub fn trunk_yaw(walk: &Walk, walker: &Walker, zmps: &[[f64; 2]], dt: f64, turns: bool) -> Vec<f64> {
    if !turns {
        return vec![0.0; walk.frames.len()];
    }
    let bodies: Vec<Body> = walk.frames.iter().map(|f| f.eval.body).collect();
    trunk::counter_rotation(walker, &trunk::free_moments(walker, &bodies, zmps, dt), dt)
}

/// One agent process of a multi-process run, as `summary.json` lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentProcess {
    /// Its role, e.g. `swarm-l_knee`, `stability`, `controller-classical`.
    pub role: String,
    /// Its process id.
    pub pid: u32,
    /// Peak resident memory, kB, when it was alive at the end of the run.
    pub peak_rss_kb: Option<u64>,
    /// The program and the arguments it was started with.
    pub command: String,
    /// The core it was pinned to (`launch.pin`), `None` where the kernel placed it.
    pub cpu: Option<usize>,
}

/// Where the run came from and what it cost, for `summary.json`.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Wall-clock seconds of the walk.
    pub wall_s: f64,
    /// "in-process" or "multi-process".
    pub mode: &'static str,
    /// Every agent process (empty in one process).
    pub processes: Vec<AgentProcess>,
    /// Agent restarts.
    pub restarts: u64,
    /// The run's iceoryx2 prefix (empty in one process).
    pub prefix: String,
    /// Seconds of the walk itself: `wall_s` less process start-up and stop.
    pub walk_s: f64,
    /// Where the searches ran: `"one-core"`, `"legs"` (a core, or a thread, per leg's swarms) or
    /// `"kernel"`.
    pub placement: &'static str,
    /// Seconds before the walk: making the services, starting the processes, their hellos (0 in
    /// one process).
    pub start_s: f64,
    /// Seconds after the walk: stopping and reaping every process, removing the run's files (0 in
    /// one process).
    pub stop_s: f64,
    /// Indices (in the configuration) of the controllers the supervisor disabled.
    pub disabled_controllers: Vec<usize>,
    /// Messages outside the hierarchy the launcher dropped.
    pub dropped_messages: u64,
}

impl RunInfo {
    /// A one-process run.
    pub fn in_process(wall_s: f64) -> Self {
        Self {
            wall_s,
            mode: "in-process",
            processes: Vec::new(),
            restarts: 0,
            prefix: String::new(),
            walk_s: wall_s,
            placement: "one-core",
            start_s: 0.0,
            stop_s: 0.0,
            disabled_controllers: Vec::new(),
            dropped_messages: 0,
        }
    }
}

/// The `summary.json` document.
pub fn summary(cfg: &RunConfig, walk: &Walk, info: &RunInfo) -> serde_json::Value {
    let w = &cfg.walker;
    let g = &cfg.gait;
    let first = &walk.frames[0].eval.body;
    let last = &walk.frames[walk.frames.len() - 1].eval.body;
    let mid = |b: &Body| 0.5 * (b.legs[0].ankle.x + b.legs[1].ankle.x);
    let full: Vec<f64> = walk.steps.iter().filter(|s| s.full).map(|s| s.length).collect();
    let all: Vec<f64> = walk.steps.iter().map(|s| s.length).collect();
    let lengths = if full.is_empty() { &all } else { &full };
    let mean = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
    let min_margin = walk.frames.iter().map(|f| f.eval.margin).fold(f64::INFINITY, f64::min);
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
        "min_zmp_margin_m": min_zmp_margin(walk, &cfg.walker, cfg.gait.dt, cfg.stability.gravity_m_s2),
        "vetoes": walk.stats.total_vetoes(),
        "vetoes_by_reason": by_reason,
        "holds": walk.stats.holds,
        "iterations": walk.stats.iterations,
        "evaluations": walk.stats.evaluations,
        "rounds": walk.stats.rounds,
        "wall_s": info.wall_s,
        "walk_s": info.walk_s,
        "placement": info.placement,
        "start_s": info.start_s,
        "stop_s": info.stop_s,
        "frames_per_s": walk.frames.len() as f64 / info.walk_s.max(1e-9),
        "mode": info.mode,
        "processes": info.processes.iter().map(|p| json!({"role": p.role, "pid": p.pid, "peak_rss_kb": p.peak_rss_kb, "command": p.command, "cpu": p.cpu})).collect::<Vec<_>>(),
        "restarts": info.restarts,
        "prefix": info.prefix,
        "stability": {
            "model": model_name(cfg),
            "gravity_m_s2": cfg.stability.gravity_m_s2,
        },
        "foot_roll": foot_roll(cfg),
        "arbitration": { "tolerance_deg": cfg.arbitration.tolerance.to_degrees(), "swarm_rank": cfg.arbitration.swarm_rank },
        "controllers": cfg.controllers.iter().enumerate().map(|(i, c)| json!({"name": c.name, "claims": c.claims.names(), "rank": c.rank, "command": c.command, "disabled": info.disabled_controllers.contains(&i)})).collect::<Vec<_>>(),
        "dropped_messages": info.dropped_messages,
        "walker": walker_json(w),
        "gait": gait_json(cfg),
        "swarm": swarm_json(cfg),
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

/// Marks a run directory as incomplete: `incomplete.json` says why and how far the walk got, and
/// no `trajectory.csv` or `summary.json` that could pass for a whole run is left in it.
pub fn write_incomplete(
    dir: &Path,
    reason: &str,
    frames: usize,
    prefix: &str,
    partial: Option<(&str, &RunConfig)>,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for stale in [TRAJECTORY, SUMMARY] {
        let _ = std::fs::remove_file(dir.join(stale));
    }
    let mut doc = json!({ "complete": false, "reason": reason, "frames_committed": frames, "prefix": prefix });
    if let Some((csv, cfg)) = partial {
        write_atomic(dir, PARTIAL, csv.as_bytes())?;
        // What `iziman check DIR --partial` needs to judge the frames: the walker, the gait and
        // the rule, as `summary.json` would give them.
        doc["partial"] = json!(PARTIAL);
        doc["dt_s"] = json!(cfg.gait.dt);
        doc["walker"] = walker_json(&cfg.walker);
        doc["gait"] = gait_json(cfg);
        doc["stability"] = json!({ "model": model_name(cfg), "gravity_m_s2": cfg.stability.gravity_m_s2 });
        doc["foot_roll"] = json!(foot_roll(cfg));
    }
    write_atomic(dir, INCOMPLETE, format!("{doc:#}\n").as_bytes())
}

/// What `incomplete.json` says while a run is going: a process killed outright (SIGKILL, the
/// OOM killer) cannot say more, and leaves this.
pub const RUNNING: &str = "the run did not end: it is still running, or its process was killed";

/// Marks a run directory as a run that has not ended ([`RUNNING`]), before anything else is
/// written: a run killed outright leaves it marked incomplete (and so replaceable by the next
/// run), never the previous run's `trajectory.csv`, `summary.json` or plots beside its own traces.
pub fn write_started(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let _ = std::fs::remove_file(dir.join(PARTIAL));
    let _ = std::fs::remove_dir_all(dir.join(PLOTS));
    write_incomplete(dir, RUNNING, 0, "", None)
}

/// Writes the run directory (created if missing). `incomplete.json` goes last, once both files
/// are in place: a write that fails (a full disk) leaves the directory marked incomplete, and
/// so still a run directory the next run may replace.
pub fn write_run(dir: &Path, cfg: &RunConfig, walk: &Walk, info: &RunInfo) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let summary = serde_json::to_string_pretty(&summary(cfg, walk, info)).map_err(std::io::Error::other)?;
    let _ = std::fs::remove_file(dir.join(PARTIAL));
    write_atomic(dir, TRAJECTORY, trajectory_csv(walk, cfg).as_bytes())?;
    write_atomic(dir, SUMMARY, format!("{summary}\n").as_bytes())?;
    match std::fs::remove_file(dir.join(INCOMPLETE)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// The walker as `summary.json` records it: every length, fraction and limit actually used.
fn walker_json(w: &Walker) -> Value {
    let deg = |v: [f64; 2]| [v[0].to_degrees(), v[1].to_degrees()];
    json!({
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
    })
}

/// The stability rule's name as `summary.json` writes it.
fn model_name(cfg: &RunConfig) -> &'static str {
    match cfg.stability.model {
        StabilityModel::Static => "static",
        StabilityModel::Zmp => "zmp",
        StabilityModel::Planned => "planned",
    }
}

/// Whether a supporting foot may roll on its heel or toe edge (GAIT.md invariant 4): under the
/// planned rule with an imitation weight above 0.
pub fn foot_roll(cfg: &RunConfig) -> bool {
    cfg.stability.model == StabilityModel::Planned && cfg.gait.imitation > 0.0
}

/// The resolved gait parameters, in the units of the configuration.
fn gait_json(cfg: &RunConfig) -> Value {
    let g = &cfg.gait;
    let mut v = json!({
        "steps": g.steps,
        "step_length_m": g.step_length,
        "clearance_m": g.clearance,
        "dt_s": g.dt,
        "min_margin_m": g.min_margin,
        "max_joint_speed_deg_s": g.max_joint_speed.to_degrees(),
        "stance_knee_deg": g.stance_knee.to_degrees(),
        "first_swing": g.first_swing,
        "imitation": g.imitation,
        "toe_off_share": g.toe_off_share,
        "steepest_in_swing": g.steepest_in_swing,
        "trunk_counter_rotation": g.trunk_counter_rotation,
    });
    // The planned rule's timing and limits, as used (GAIT.md invariant 8): its phases are whole
    // frames.
    if cfg.stability.model == StabilityModel::Planned {
        let (single, double) = Timing::phases(g);
        let (single, double) = (single as f64 * g.dt, double as f64 * g.dt);
        for (k, x) in [
            ("single_support_s", single),
            ("double_support_s", double),
            ("speed_m_s", g.step_length / (single + double)),
            ("max_joint_accel_deg_s2", g.max_joint_accel.to_degrees()),
            ("max_com_accel_m_s2", g.max_com_accel),
            ("max_touchdown_speed_m_s", g.max_touchdown_speed),
        ] {
            v[k] = json!(x);
        }
    }
    v
}

/// The resolved swarm parameters.
fn swarm_json(cfg: &RunConfig) -> Value {
    json!({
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
        "stall_iterations": cfg.swarm.stall_iterations,
        "settle_deg": cfg.swarm.settle_rad.to_degrees(),
    })
}

#[cfg(test)]
mod tests {
    use super::Num;
    use proptest::prelude::*;

    proptest! {
        /// Any finite number reads back to itself, in at most 24 characters, and zero is "0".
        #[test]
        fn numbers_read_back_short(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assume!(v.is_finite());
            let text = Num(v).to_string();
            let back: f64 = text.parse().unwrap();
            prop_assert!(back == v, "{v:?} -> {text}");
            prop_assert!(text.len() <= 24, "{text}");
            if v == 0.0 {
                prop_assert_eq!(text, "0");
            }
        }
    }

    #[test]
    fn tiny_numbers_take_an_exponent_and_ordinary_ones_do_not() {
        assert_eq!(Num(-3.469446951953614e-18).to_string(), "-3.469446951953614e-18");
        assert_eq!(Num(-0.0).to_string(), "0");
        assert_eq!(Num(0.0456).to_string(), "0.0456");
        assert_eq!(Num(12.5).to_string(), "12.5");
    }
}
