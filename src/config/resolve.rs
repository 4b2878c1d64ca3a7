//! Validation of the parsed file into a [`RunConfig`]: every field checked against its range,
//! every error naming the field, the value and what was expected.

use crate::config::error::{ConfigError, invalid};
use crate::config::fields;
use crate::config::run::{Arbitration, ControllerSpec, MAX_CONTROLLERS, RunConfig, SwarmParams};
use crate::config::schema::{
    ConfigFile, GaitConfig, JointLimitsDeg, LaunchConfig, StabilityConfig, StabilityModel, SwarmConfig, WalkerConfig,
};
use crate::model::gait::{GaitParams, VetoReason};
use crate::model::joint::{JointId, JointMask, Side};
use crate::model::objective::{ComRule, PlanBreach};
use crate::model::walker::{JointLimits, Walker};
use crate::search::pso::{PsoParams, PsoVariant};

fn claims_of(field: &str, claims: &str) -> Result<JointMask, ConfigError> {
    let leg = |side: Side| JointId::ALL.into_iter().filter(|j| j.side == side).fold(JointMask::NONE, JointMask::with);
    match claims {
        "walker" => Ok(JointMask::ALL),
        "left_leg" => Ok(leg(Side::Left)),
        "right_leg" => Ok(leg(Side::Right)),
        j => JointId::ALL.into_iter().find(|id| id.name() == j).map(JointMask::of).ok_or_else(|| {
            invalid(
                field,
                format!("{j:?}"),
                "must be walker, left_leg, right_leg or a joint: l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle",
            )
        }),
    }
}

fn controllers(file: &ConfigFile, deadline_ms: u64) -> Result<(Vec<ControllerSpec>, Arbitration), ConfigError> {
    let a = &file.arbitration;
    checked("arbitration.tolerance_deg", a.tolerance_deg)?;
    if a.swarm_rank == 0 {
        return Err(invalid("arbitration.swarm_rank", a.swarm_rank, "must be 1 or more (1 is the highest rank)"));
    }
    if file.controllers.len() > MAX_CONTROLLERS {
        return Err(invalid(
            "controller",
            format!("{} entries", file.controllers.len()),
            format!("at most {MAX_CONTROLLERS} controllers"),
        ));
    }
    let mut out: Vec<ControllerSpec> = Vec::new();
    for (i, c) in file.controllers.iter().enumerate() {
        let f = |k: &str| format!("controller[{i}].{k}");
        let ok_name = !c.name.is_empty()
            && c.name.len() <= 32
            && c.name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
        if !ok_name {
            return Err(invalid(&f("name"), format!("{:?}", c.name), "must be 1 to 32 letters, digits, - or _"));
        }
        if c.name == "swarm" || out.iter().any(|o| o.name == c.name) {
            return Err(invalid(&f("name"), format!("{:?}", c.name), "must be unique and not \"swarm\""));
        }
        let claims = claims_of(&f("claims"), &c.claims)?;
        if c.command.is_empty() || c.command[0].is_empty() {
            return Err(invalid(&f("command"), format!("{:?}", c.command), "must name a program, then its arguments"));
        }
        if c.rank == 0 {
            return Err(invalid(&f("rank"), c.rank, "must be 1 or more (1 is the highest rank)"));
        }
        if c.rank == a.swarm_rank {
            return Err(invalid(
                &f("rank"),
                c.rank,
                format!("must differ from arbitration.swarm_rank ({}): ranks settle disagreements", a.swarm_rank),
            ));
        }
        if let Some(o) = out.iter().find(|o| o.rank == c.rank) {
            return Err(invalid(&f("rank"), c.rank, format!("must differ from controller {:?}'s rank", o.name)));
        }
        let deadline = c.deadline_ms.unwrap_or(deadline_ms);
        if !fields::of("controller.deadline_ms").holds(deadline as f64) {
            return Err(invalid(
                &f("deadline_ms"),
                deadline,
                format!("must be {}", fields::of("controller.deadline_ms").text()),
            ));
        }
        out.push(ControllerSpec {
            name: c.name.clone(),
            claims,
            command: c.command.clone(),
            rank: c.rank,
            deadline_ms: deadline,
        });
    }
    Ok((out, Arbitration { tolerance: a.tolerance_deg.to_radians(), swarm_rank: a.swarm_rank }))
}

fn positive(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(invalid(field, format!("{v:?}"), "must be a finite number > 0")) }
}

/// `v` in `[lo, hi]` (and finite); the error names the range in `unit`.
fn within(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else if hi == f64::MAX {
        // `{:?}` writes tiny and huge values as 1e-300, not as three hundred zeros.
        Err(invalid(field, format!("{v:?}"), format!("must be a finite number of at least {lo} {unit}")))
    } else {
        Err(invalid(field, format!("{v:?}"), format!("must be from {lo} to {hi} {unit}")))
    }
}

fn fraction(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("{v:?}"), "must be a fraction in (0, 1)"))
    }
}

fn limit_pair(field: &str, v: [f64; 2]) -> Result<[f64; 2], ConfigError> {
    let ok = v.iter().all(|x| x.is_finite() && x.abs() <= 180.0) && v[0] < v[1];
    if ok {
        Ok([v[0].to_radians(), v[1].to_radians()])
    } else {
        Err(invalid(
            field,
            format!("[{}, {}]", v[0], v[1]),
            "must be [min, max] in degrees with -180 <= min < max <= 180",
        ))
    }
}

/// `v` within the range, open or closed, [`fields::BOUNDS`] gives `field`.
fn bounded(field: &str, v: f64) -> Result<f64, ConfigError> {
    let b = fields::of(field);
    if b.holds(v) { Ok(v) } else { Err(invalid(field, format!("{v:?}"), format!("must be {}", b.text()))) }
}

/// `v` within the range [`fields::BOUNDS`] gives `field`.
fn checked(field: &str, v: f64) -> Result<f64, ConfigError> {
    let b = fields::of(field);
    within(field, v, b.lo, b.hi, b.unit)
}

/// An integer `v` within the range [`fields::BOUNDS`] gives `field`.
fn counted(field: &str, v: usize) -> Result<usize, ConfigError> {
    let b = fields::of(field);
    count(field, v, b.lo as usize, b.hi as usize)
}

fn count(field: &str, v: usize, min: usize, max: usize) -> Result<usize, ConfigError> {
    if (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(invalid(field, v, format!("must be an integer from {min} to {max}")))
    }
}

/// Validates a parsed file into a [`RunConfig`], section by section in the file's order.
pub fn resolve(file: ConfigFile) -> Result<RunConfig, ConfigError> {
    resolve_marked(file).map_err(|(e, _)| e)
}

/// [`resolve`], the error marked `true` when it is the planned walk's refusal (every field in
/// range, the walk they plan not carried): what [`super::resolve_given`] looks for a field to blame.
pub(crate) fn resolve_marked(file: ConfigFile) -> Result<RunConfig, (ConfigError, bool)> {
    let (config, plan) = resolve_unplanned(file).map_err(|e| (e, false))?;
    let (walker, gait, stability, speed) = plan;
    planned(&walker, &gait, &stability, speed).map_err(|e| (e, true))?;
    Ok(config)
}

/// What [`resolve_unplanned`] hands to the plan's check: the body, the gait, the rule and the field
/// that set the walk's speed, with its value.
type PlanCheck = (Walker, GaitParams, StabilityConfig, (&'static str, String));

/// Every check of [`resolve`] but the planned walk's, and what that one needs.
fn resolve_unplanned(file: ConfigFile) -> Result<(RunConfig, PlanCheck), ConfigError> {
    let walker = walker(&file.walker)?;
    stability(&file.stability)?;
    let gait = gait(&file.gait, &file.walker.limits, &walker, &file.stability)?;
    // The joint speed limit in degrees as the file (or its default) gives it, not converted to
    // radians and back: `effective` prints the default search speed from that value, and the
    // printed file must give the same search (500 °/s comes back 6e-14 °/s larger).
    let speed_deg =
        file.gait.max_joint_speed_deg_s.unwrap_or(GaitDefaults::of(&walker, &file.stability).max_joint_speed_deg_s);
    let search = default_search_speed(&walker, &gait, &file.stability, speed_deg);
    let swarm = swarm(&file.swarm, speed_deg, search, gait.dt, &file.stability)?;
    launch(&file.launch)?;
    // The field a walk too fast for its feet is refused under: the one that set its speed.
    let speed = match (file.gait.speed_m_s, file.gait.froude) {
        (None, Some(f)) => ("gait.froude", format!("{f}")),
        _ => ("gait.speed_m_s", format!("{:.3}", asked_speed(&gait))),
    };
    let (controllers, arbitration) = controllers(&file, file.launch.deadline_ms)?;
    let servo = crate::config::servo::ServoMap::with(&file.servo)?;
    let check = (walker.clone(), gait, file.stability, speed);
    let config = RunConfig {
        seed: file.seed,
        walker,
        swarm,
        gait,
        launch: file.launch,
        stability: file.stability,
        arbitration,
        controllers,
        servo,
    };
    Ok((config, check))
}

/// `[walker]`: the body, its fractions and its joint limits (also what a run directory's
/// `summary.json` says the walker was, `rundir::walker_of`).
pub(crate) fn walker(w: &WalkerConfig) -> Result<Walker, ConfigError> {
    let height = checked("walker.height_m", w.height_m)?;
    let mass = checked("walker.mass_kg", w.mass_kg)?;
    let l = &w.lengths;
    for (name, v) in [
        ("foot_length", l.foot_length),
        ("foot_breadth", l.foot_breadth),
        ("shank", l.shank),
        ("thigh", l.thigh),
        ("ankle_height", l.ankle_height),
        ("inter_hip", l.inter_hip),
        ("hat", l.hat),
        ("ankle_from_heel", l.ankle_from_heel),
    ] {
        bounded(&format!("walker.lengths.{name}"), v)?;
    }
    if l.inter_hip <= l.foot_breadth {
        return Err(invalid(
            "walker.lengths.inter_hip",
            l.inter_hip,
            format!("must exceed walker.lengths.foot_breadth ({}) so the feet stand apart", l.foot_breadth),
        ));
    }
    let m = &w.masses;
    for (name, v) in [("hat", m.hat), ("thigh", m.thigh), ("shank", m.shank), ("foot", m.foot)] {
        fraction(&format!("walker.masses.{name}"), v)?;
    }
    let total = m.hat + 2.0 * (m.thigh + m.shank + m.foot);
    if (total - 1.0).abs() > 0.01 {
        return Err(invalid(
            "walker.masses",
            format!("sum {total:.4}"),
            "hat + 2·(thigh + shank + foot) must be 1 (within 0.01)",
        ));
    }
    let c = &w.com;
    for (name, v) in [("hat", c.hat), ("thigh", c.thigh), ("shank", c.shank)] {
        fraction(&format!("walker.com.{name}"), v)?;
    }
    let lim = &w.limits;
    let limits = JointLimits {
        hip_pitch: limit_pair("walker.limits.hip_pitch", lim.hip_pitch)?,
        hip_roll: limit_pair("walker.limits.hip_roll", lim.hip_roll)?,
        knee_pitch: limit_pair("walker.limits.knee_pitch", lim.knee_pitch)?,
        ankle_pitch: limit_pair("walker.limits.ankle_pitch", lim.ankle_pitch)?,
        ankle_roll: limit_pair("walker.limits.ankle_roll", lim.ankle_roll)?,
    };
    Ok(Walker::new(height, mass, *l, *m, *c, limits))
}

/// `[gait]`, checked against the walker it moves (reach, stance within the limits, margins),
/// its times and limits scaled to the body by dynamic similarity where left out.
fn gait(
    g: &GaitConfig,
    limits_deg: &JointLimitsDeg,
    walker: &Walker,
    st: &StabilityConfig,
) -> Result<GaitParams, ConfigError> {
    let height = walker.height;
    let dynamic = st.model == StabilityModel::Planned;
    let d = GaitDefaults::of(walker, st);
    let steps = counted("gait.steps", g.steps)?;
    // Below a millisecond a phase cannot finish within `max_phase_frames` at the joint speed limit.
    let dt = checked("gait.dt_s", g.dt_s.unwrap_or(d.dt_s))?;
    let max_joint_speed_deg =
        checked("gait.max_joint_speed_deg_s", g.max_joint_speed_deg_s.unwrap_or(d.max_joint_speed_deg_s))?;
    let stance_knee_deg = g.stance_knee_deg.unwrap_or(d.stance_knee_deg);
    stance(stance_knee_deg, limits_deg, walker, dynamic)?;
    let step_length = match g.step_length_m {
        // Shorter than 1 % of the height, and the landing tolerance (2.5 % of a step) is below
        // what the search can resolve: the swing never touches down.
        Some(v) => within("gait.step_length_m", v, 0.01 * height, f64::MAX, "m (at least 1 % of walker.height_m)")?,
        None => d.step_length_m,
    };
    let stance_knee = stance_knee_deg.to_radians();
    // The static walk swings from a pelvis held over the support foot; the planned walk is
    // checked against its own plan (`planned`).
    let reach = walker.max_step_length(stance_knee);
    if !dynamic && step_length > reach {
        return Err(invalid(
            "gait.step_length_m",
            step_length,
            format!(
                "must be at most {reach:.4} m: the swing leg cannot reach further from a pelvis held over the support foot at the stance height of walker.height_m {height}"
            ),
        ));
    }
    let (clearance, min_margin) = clearance_and_margin(g, walker, &d)?;
    let max_phase_frames = counted("gait.max_phase_frames", g.max_phase_frames)?;
    let max_retries = counted("gait.max_retries", g.max_retries)?;
    let gravity = st.gravity_m_s2;
    let (single_support, double_support) = phase_times(g, walker, step_length, gravity)?;
    let max_joint_accel =
        checked("gait.max_joint_accel_deg_s2", g.max_joint_accel_deg_s2.unwrap_or(d.max_joint_accel_deg_s2))?;
    let max_com_accel = checked("gait.max_com_accel_m_s2", g.max_com_accel_m_s2.unwrap_or(d.max_com_accel_m_s2))?;
    let max_touchdown_speed =
        checked("gait.max_touchdown_speed_m_s", g.max_touchdown_speed_m_s.unwrap_or(d.max_touchdown_speed_m_s))?;
    Ok(GaitParams {
        steps,
        step_length,
        clearance,
        dt,
        min_margin,
        max_joint_speed: max_joint_speed_deg.to_radians(),
        stance_knee,
        first_swing: g.first_swing,
        max_phase_frames,
        max_retries,
        single_support,
        double_support,
        gravity,
        max_joint_accel: max_joint_accel.to_radians(),
        max_com_accel,
        max_touchdown_speed,
        imitation: checked("gait.imitation", g.imitation)?,
        toe_off_share: checked("gait.toe_off_share", g.toe_off_share)?,
        steepest_in_swing: checked("gait.steepest_in_swing", g.steepest_in_swing)?,
        trunk_counter_rotation: g.trunk_counter_rotation,
    })
}

/// The defaults of the `[gait]` fields a file may leave out, for this walker under this rule:
/// the one place they are computed, for the validation and for `iziman config`.
#[derive(Debug, Clone, Copy)]
struct GaitDefaults {
    dt_s: f64,
    max_joint_speed_deg_s: f64,
    max_joint_accel_deg_s2: f64,
    max_com_accel_m_s2: f64,
    max_touchdown_speed_m_s: f64,
    stance_knee_deg: f64,
    step_length_m: f64,
    clearance_m: f64,
    min_margin_m: f64,
}

impl GaitDefaults {
    fn of(walker: &Walker, st: &StabilityConfig) -> Self {
        let height = walker.height;
        let gravity = st.gravity_m_s2;
        let dynamic = st.model == StabilityModel::Planned;
        // Times scale with √(h/g), speeds with √(g·h), accelerations with g (GAIT.md invariant 8).
        // The static and the frame-by-frame ZMP rules keep the paper's fixed clock.
        let time_scale = if dynamic { (height / REFERENCE_HEIGHT_M).sqrt() } else { 1.0 };
        Self {
            dt_s: 0.02 * time_scale,
            max_joint_speed_deg_s: 300.0 / time_scale,
            max_joint_accel_deg_s2: 8000.0 / (time_scale * time_scale),
            max_com_accel_m_s2: 0.5 * gravity,
            max_touchdown_speed_m_s: 0.05 * (gravity * height).sqrt(),
            stance_knee_deg: if dynamic { 30.0 } else { 40.0 },
            step_length_m: if dynamic { 0.15 * height } else { 0.1 * height },
            // A flat foot lifted from behind the hip runs into the ankle's dorsiflexion limit
            // sooner the higher it rises: the planned walk's faster swing keeps it lower.
            clearance_m: if dynamic { 0.025 * height } else { 0.04 * height },
            min_margin_m: 0.1 * walker.foot_breadth,
        }
    }
}

/// The file with every default written in: each field the file leaves out gets the value the
/// validation would use, so that loading the result gives the same run. Validates first.
pub fn effective(file: &ConfigFile) -> Result<ConfigFile, ConfigError> {
    let resolved = resolve(file.clone())?;
    let mut out = file.clone();
    let body = walker(&file.walker)?;
    let d = GaitDefaults::of(&body, &file.stability);
    let g = &mut out.gait;
    g.dt_s.get_or_insert(d.dt_s);
    let speed = *g.max_joint_speed_deg_s.get_or_insert(d.max_joint_speed_deg_s);
    g.max_joint_accel_deg_s2.get_or_insert(d.max_joint_accel_deg_s2);
    g.max_com_accel_m_s2.get_or_insert(d.max_com_accel_m_s2);
    g.max_touchdown_speed_m_s.get_or_insert(d.max_touchdown_speed_m_s);
    g.stance_knee_deg.get_or_insert(d.stance_knee_deg);
    g.step_length_m.get_or_insert(d.step_length_m);
    g.clearance_m.get_or_insert(d.clearance_m);
    g.min_margin_m.get_or_insert(d.min_margin_m);
    if g.speed_m_s.is_none() {
        g.froude.get_or_insert(DEFAULT_FROUDE);
    }
    let search = default_search_speed(&resolved.walker, &resolved.gait, &file.stability, speed);
    out.swarm.search_speed_deg_s.get_or_insert(search);
    let (stall, settle) = search_end(&file.stability);
    out.swarm.stall_iterations.get_or_insert(stall);
    out.swarm.settle_deg.get_or_insert(settle);
    for c in &mut out.controllers {
        c.deadline_ms.get_or_insert(file.launch.deadline_ms);
    }
    out.servo = crate::config::servo::ServoMap::with(&file.servo)?.joints;
    Ok(out)
}

/// The default search speed, as a share of the joint speed limit.
const SEARCH_SPEED_SHARE: f64 = 0.4;

/// The most the default search speed may be under the planned rule, as a share of the plan's
/// fastest joint speed.
const PLAN_SEARCH_SHARE: f64 = 0.5;

/// The default `swarm.search_speed_deg_s`: [`SEARCH_SPEED_SHARE`] of the joint speed limit
/// (`speed_deg`) and, under the planned rule, at most [`PLAN_SEARCH_SHARE`] of the plan's fastest
/// joint. The stability agent moves every searched posture onto the plan, so a box wider than the
/// plan's motions only spreads the swarm away from it: with a fast servo's limit (human.toml at
/// 1 m/s with `gait.max_joint_speed_deg_s = 1500`, a box of ±600°/s · dt) the search's best was
/// off the plan by 0.1 m in frame 109, every retry too, and the walk stopped. The shipped walks'
/// limits keep their share (0.4 of the limit is under half the plan's fastest joint in each).
fn default_search_speed(walker: &Walker, gait: &GaitParams, st: &StabilityConfig, speed_deg: f64) -> f64 {
    let share = SEARCH_SPEED_SHARE * speed_deg;
    let fastest = crate::config::run::plan_fastest_step_of(walker, gait, st.rule());
    if fastest > 0.0 { share.min(PLAN_SEARCH_SHARE * (fastest / gait.dt).to_degrees()) } else { share }
}

/// The height the default times, speeds and limits are given for; other walkers scale from it.
pub const REFERENCE_HEIGHT_M: f64 = 1.75;

/// Default walking speed as a Froude number `v² / (g · leg length)`.
pub const DEFAULT_FROUDE: f64 = 0.019;

/// Single- and double-support durations, s: the step period is the step length over the walking
/// speed, shared by `double_support_share`.
fn phase_times(g: &GaitConfig, walker: &Walker, step_length: f64, gravity: f64) -> Result<(f64, f64), ConfigError> {
    let leg = walker.thigh + walker.shank + walker.ankle_height;
    let speed = match (g.speed_m_s, g.froude) {
        (Some(_), Some(f)) => {
            return Err(invalid("gait.froude", f, "must be left out when gait.speed_m_s is given"));
        }
        (Some(v), None) => checked("gait.speed_m_s", v)?,
        (None, f) => {
            let f = checked("gait.froude", f.unwrap_or(DEFAULT_FROUDE))?;
            (f * gravity * leg).sqrt()
        }
    };
    let share = checked("gait.double_support_share", g.double_support_share)?;
    let period = step_length / speed;
    Ok(((1.0 - share) * period, share * period))
}

/// The speed a gait asks for (its phase times as configured, not yet whole frames), m/s.
fn asked_speed(gait: &GaitParams) -> f64 {
    gait.step_length / (gait.single_support + gait.double_support)
}

/// The steps a gait asks for, for an error message.
fn asks(gait: &GaitParams) -> String {
    format!("{:.3} m steps at {:.3} m/s", gait.step_length, asked_speed(gait))
}

/// `v` rounded up to the next multiple of `1 / per` (a printed limit that holds what it names).
fn up(v: f64, per: f64) -> f64 {
    (v * per).ceil() / per
}

/// What slowing down does for steps too fast for the walker ([`fastest_planned`]).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slower {
    /// They plan at this speed (m/s, to a thousandth) and, as far as the search saw, below it.
    At(f64),
    /// Nothing down to this speed (m/s) plans: slower walks would have more frames than the
    /// search plans (`SLOWER_SEARCH_FRAMES`).
    None(f64),
    /// Not searched: the walk has more steps than the search plans (`SLOWER_SEARCH_STEPS`), or
    /// its first slower version more frames (`SLOWER_SEARCH_FRAMES`).
    NotSearched,
}

/// The longest walk, in steps, whose slower versions [`fastest_planned`] plans: each try plans
/// the whole walk again (the frame budget below bounds it too; this bounds it before any
/// arithmetic on a walk of a million steps).
const SLOWER_SEARCH_STEPS: usize = 100;

/// The most frames a slower version of the walk may have for [`fastest_planned`] to plan it:
/// about ten default walks (the default walk has 473), so that a refusal takes a fraction of a
/// second, not the many seconds a crawl's plan would.
const SLOWER_SEARCH_FRAMES: f64 = 5000.0;

/// The fastest speed, to a thousandth of a m/s, at which `gait`'s steps plan when they are too
/// fast for the walker: its phases slowed alike (the same share of double support, the same
/// steps) by half again at a time until the plan holds, then bisected.
fn fastest_planned(walker: &Walker, gait: &GaitParams, rule: ComRule) -> Slower {
    if gait.steps > SLOWER_SEARCH_STEPS {
        return Slower::NotSearched;
    }
    let asked = asked_speed(gait);
    let period = gait.single_support + gait.double_support;
    // Whether the gait plans at `v` m/s: its phases as `phase_times` makes them at that speed.
    let plans = |v: f64| {
        let k = asked / v;
        let g =
            GaitParams { single_support: gait.single_support * k, double_support: gait.double_support * k, ..*gait };
        crate::config::run::model_of(walker, &g, rule).plan.is_ok()
            && crate::config::run::plan_breach_of(walker, &g, rule).is_none()
    };
    let frames = |v: f64| gait.steps as f64 * period * asked / v / gait.dt;
    if frames(asked / 1.5) > SLOWER_SEARCH_FRAMES {
        return Slower::NotSearched;
    }
    let (mut fails, mut holds) = (asked, None);
    while frames(fails / 1.5) <= SLOWER_SEARCH_FRAMES {
        let v = fails / 1.5;
        if plans(v) {
            holds = Some(v);
            break;
        }
        fails = v;
    }
    let Some(mut holds) = holds else { return Slower::None(fails) };
    for _ in 0..10 {
        let mid = 0.5 * (fails + holds);
        if plans(mid) { holds = mid } else { fails = mid }
    }
    // Printed to a thousandth, rounded down; confirmed, since the search assumed that slower
    // always plans.
    let printed = (holds * 1e3).floor() / 1e3;
    if printed > 0.0 && plans(printed) { Slower::At(printed) } else { Slower::None(printed) }
}

/// Under the planned rule the whole walk is planned before it starts: a gait the plan cannot
/// carry (footsteps out of the legs' reach, a posture the walker cannot take — its chain not
/// closing, a sole under the ground, the feet crossing —, a posture beyond a joint limit, a joint
/// turning or accelerating faster than the gait allows, a COM jumping in velocity at a change of
/// phase, a ZMP too near the support's edge) is refused here, not after a stalled walk; `speed`
/// names the field that set the walk's speed and its value.
fn planned(
    walker: &Walker,
    gait: &GaitParams,
    st: &StabilityConfig,
    (speed_field, speed): (&str, String),
) -> Result<(), ConfigError> {
    if st.model != StabilityModel::Planned {
        return Ok(());
    }
    let rule = ComRule::Planned { gravity: st.gravity_m_s2 };
    match crate::config::run::model_of(walker, gait, rule).plan {
        Ok(_) => match crate::config::run::plan_breach_of(walker, gait, rule) {
            None => Ok(()),
            // The walk commits the plan's postures: one outside a limit would stall it.
            Some(PlanBreach::Limit { frame, joint: id, dof, value }) => {
                let joint = ["hip", "knee", "ankle"][id.joint as usize];
                let field = format!("walker.limits.{joint}_{}", if dof == 0 { "pitch" } else { "roll" });
                let [lo, hi] = walker.limits.of(id.joint)[dof];
                Err(invalid(
                    &field,
                    format!("[{:.1}, {:.1}]", lo.to_degrees(), hi.to_degrees()),
                    format!(
                        "must hold every posture of the planned walk: frame {frame} needs {} {} = {:.2}° \
                         (the gait asks {}: widen the limit, or take shorter or slower steps)",
                        id.name(),
                        if dof == 0 { "pitch" } else { "roll" },
                        value.to_degrees(),
                        asks(gait),
                    ),
                ))
            }
            // So would one that turns or accelerates a joint faster than the gait allows.
            Some(PlanBreach::Speed { frame, joint: id, dof, value, needed }) => Err(invalid(
                "gait.max_joint_speed_deg_s",
                format!("{:.1}", gait.max_joint_speed.to_degrees()),
                format!(
                    "must allow every motion of the planned walk: frame {frame} turns {} {} at {:.1}°/s, and \
                     the whole walk needs at least {:.1}°/s (the gait asks {}: raise the limit, or take slower \
                     or shorter steps)",
                    id.name(),
                    if dof == 0 { "pitch" } else { "roll" },
                    value.abs().to_degrees(),
                    up(needed.to_degrees(), 10.0),
                    asks(gait),
                ),
            )),
            Some(PlanBreach::Accel { frame, joint: id, dof, value, needed }) => Err(invalid(
                "gait.max_joint_accel_deg_s2",
                format!("{:.0}", gait.max_joint_accel.to_degrees()),
                format!(
                    "must allow every motion of the planned walk: frame {frame} accelerates {} {} at {:.0}°/s², \
                     and the whole walk needs at least {:.0}°/s² (the gait asks {}: raise the limit, or take \
                     slower or shorter steps)",
                    id.name(),
                    if dof == 0 { "pitch" } else { "roll" },
                    value.abs().to_degrees(),
                    up(needed.to_degrees(), 1.0),
                    asks(gait),
                ),
            )),
            // One whose COM jumps in velocity at a change of phase would break the contract.
            Some(PlanBreach::ComJump { frame, jump }) => Err(invalid(
                "gait.max_com_accel_m_s2",
                gait.max_com_accel,
                format!(
                    "must allow every change of phase of the planned walk: at frame {frame} the COM's velocity \
                     jumps by {jump:.4} m/s, more than gait.max_com_accel_m_s2 × gait.dt_s = {:.4} m/s (the \
                     gait asks {}: raise the limit, or take slower or shorter steps)",
                    gait.max_com_accel * gait.dt,
                    asks(gait),
                ),
            )),
            // One the walker cannot take as planned would be vetoed, with nothing to take instead.
            Some(PlanBreach::Posture { frame, reason, value }) => Err(invalid(
                speed_field,
                speed,
                format!(
                    "gives a planned walk this walker cannot take: in frame {frame} {} (the gait asks {}: take \
                     shorter steps, or another speed)",
                    match reason {
                        VetoReason::KinematicInconsistency => format!(
                            "a leg does not reach its planned foot, missing it by {:.2} mm (eq. 10's residual)",
                            value * 1e3
                        ),
                        VetoReason::GroundPenetration => format!("a sole goes {:.2} mm below the ground", -value * 1e3),
                        VetoReason::FeetCrossing => format!("the feet cross, overlapping by {:.2} mm", -value * 1e3),
                        other => format!("the posture is refused ({})", other.name()),
                    },
                    asks(gait),
                ),
            )),
            // And one whose ZMP leaves the support would be vetoed, with nothing to hold. Shorter
            // steps at the same speed come faster, so the advice is the speed at which these
            // steps plan, when there is one.
            Some(PlanBreach::Zmp { frame, margin }) => Err(invalid(
                speed_field,
                speed,
                format!(
                    "too fast for this walker: in frame {frame} of the planned walk its zero-moment point's \
                     margin in the support polygon is {margin:.4} m, under gait.min_margin_m {:.4} (the gait \
                     asks {}: {})",
                    gait.min_margin,
                    asks(gait),
                    match fastest_planned(walker, gait, rule) {
                        Slower::At(v) => format!("these steps plan at gait.speed_m_s = {v:.3} or slower"),
                        Slower::None(v) => {
                            format!("no slower walk down to {v:.3} m/s plans these steps either: change the steps")
                        }
                        Slower::NotSearched => "take slower or shorter steps".to_string(),
                    },
                ),
            )),
        },
        Err(e) if e.too_long => Err(invalid(
            "gait.dt_s",
            gait.dt,
            format!(
                "must give a walk of at most {} frames at this speed and step length: {e}",
                crate::model::plan::MAX_PLAN_FRAMES
            ),
        )),
        Err(e) => Err(invalid(
            "gait.step_length_m",
            gait.step_length,
            format!(
                "must let the legs reach every planned footstep: {e} (a shorter step or a smaller gait.stance_knee_deg)"
            ),
        )),
    }
}

/// The stance knee flexion: within its range and the knee's limits, and the standing posture
/// within every joint's limits.
fn stance(
    stance_knee_deg: f64,
    limits_deg: &JointLimitsDeg,
    walker: &Walker,
    planned: bool,
) -> Result<(), ConfigError> {
    // Straighter, and the swing leg cannot reach forward from the stance height; more crouched,
    // and the ankles run into their dorsiflexion limit while the COM shifts (measured: 50° stalls).
    // The planned walk lowers the pelvis where its footsteps need it, so it may stand straighter.
    let lo = if planned { 10.0 } else { 30.0 };
    if !(stance_knee_deg.is_finite() && (lo..=45.0).contains(&stance_knee_deg)) {
        return Err(invalid("gait.stance_knee_deg", stance_knee_deg, format!("must be from {lo} to 45 degrees")));
    }
    let [klo, khi] = limits_deg.knee_pitch;
    if stance_knee_deg <= klo || stance_knee_deg >= khi {
        return Err(invalid(
            "gait.stance_knee_deg",
            stance_knee_deg,
            format!("must lie strictly inside walker.limits.knee_pitch [{klo}, {khi}]"),
        ));
    }
    // The standing posture (feet under the hips, knees at the stance flexion) must itself be
    // within the joint limits, or not even frame 0 is valid.
    let k = stance_knee_deg.to_radians();
    let hip = (walker.shank * k.sin()).atan2(walker.thigh + walker.shank * k.cos());
    for (field, value, range) in [
        ("walker.limits.hip_pitch", hip, walker.limits.hip_pitch),
        ("walker.limits.ankle_pitch", k - hip, walker.limits.ankle_pitch),
        ("walker.limits.hip_roll", 0.0, walker.limits.hip_roll),
        ("walker.limits.ankle_roll", 0.0, walker.limits.ankle_roll),
    ] {
        if value < range[0] || value > range[1] {
            return Err(invalid(
                field,
                format!("[{:.1}, {:.1}]", range[0].to_degrees(), range[1].to_degrees()),
                format!(
                    "must contain the standing posture's {:.1}° (gait.stance_knee_deg {stance_knee_deg})",
                    value.to_degrees()
                ),
            ));
        }
    }
    Ok(())
}

/// The swing clearance and the stability margin, checked against the body they apply to.
fn clearance_and_margin(g: &GaitConfig, walker: &Walker, d: &GaitDefaults) -> Result<(f64, f64), ConfigError> {
    let height = walker.height;
    let clearance = match g.clearance_m {
        Some(v) => within("gait.clearance_m", v, 0.001 * height, f64::MAX, "m (at least 0.1 % of walker.height_m)")?,
        None => d.clearance_m,
    };
    if clearance > 0.5 * walker.shank {
        return Err(invalid(
            "gait.clearance_m",
            clearance,
            format!("must be at most half the shank ({:.4} m)", 0.5 * walker.shank),
        ));
    }
    let min_margin = match g.min_margin_m {
        Some(v) if v.is_finite() && v >= 0.0 => v,
        Some(v) => {
            return Err(invalid("gait.min_margin_m", v, "must be a finite number >= 0"));
        }
        None => d.min_margin_m,
    };
    if min_margin >= 0.4 * walker.foot_breadth {
        return Err(invalid(
            "gait.min_margin_m",
            min_margin,
            format!(
                "must be below 0.4 · foot breadth ({:.4} m), or no single-support posture is stable",
                0.4 * walker.foot_breadth
            ),
        ));
    }
    Ok((clearance, min_margin))
}

/// `[swarm]`; the search speed is checked against the gait's joint speed limit (degrees per second).
fn swarm(
    s: &SwarmConfig,
    max_joint_speed_deg: f64,
    default_search_speed: f64,
    dt: f64,
    st: &StabilityConfig,
) -> Result<SwarmParams, ConfigError> {
    let particles = counted("swarm.particles", s.particles)?;
    let iterations = counted("swarm.iterations", s.iterations)?;
    if !(1..=iterations).contains(&s.rounds) {
        let why =
            format!("must be an integer from 1 to swarm.iterations ({iterations}): each round runs a share of them");
        return Err(invalid("swarm.rounds", s.rounds, why));
    }
    let rounds = s.rounds;
    if iterations % rounds != 0 {
        return Err(invalid("swarm.rounds", rounds, format!("must divide swarm.iterations ({iterations}) evenly")));
    }
    let coef = |name: &str, v: f64| -> Result<f64, ConfigError> {
        if fields::of(name).holds(v) { Ok(v) } else { Err(invalid(name, v, "must be a number in [0, 4]")) }
    };
    let c1 = coef("swarm.c1", s.c1)?;
    let c2 = coef("swarm.c2", s.c2)?;
    let inertia = coef("swarm.inertia", s.inertia)?;
    let chi = coef("swarm.chi", s.chi)?;
    if inertia >= 1.0 && s.variant == PsoVariant::Inertia {
        return Err(invalid("swarm.inertia", inertia, "must be below 1, or the swarm diverges"));
    }
    if chi >= 1.0 && s.variant == PsoVariant::Constriction {
        return Err(invalid("swarm.chi", chi, "must be below 1, or the swarm diverges"));
    }
    let search_speed = match s.search_speed_deg_s {
        Some(v) => positive("swarm.search_speed_deg_s", v)?,
        None => default_search_speed,
    };
    if search_speed > 0.5 * max_joint_speed_deg {
        return Err(invalid(
            "swarm.search_speed_deg_s",
            search_speed,
            format!(
                "must be at most half gait.max_joint_speed_deg_s ({}): joints derived by closure move up to twice as fast",
                0.5 * max_joint_speed_deg
            ),
        ));
    }
    let (stall_default, settle_default) = search_end(st);
    let stall_iterations = counted("swarm.stall_iterations", s.stall_iterations.unwrap_or(stall_default))?;
    let settle = bounded("swarm.settle_deg", s.settle_deg.unwrap_or(settle_default))?;
    Ok(SwarmParams {
        particles,
        iterations,
        rounds,
        pso: PsoParams { variant: s.variant, inertia, chi, c1, c2, topology: s.topology },
        search_step_rad: (search_speed * dt).to_radians(),
        stall_iterations,
        settle_rad: settle.to_radians(),
    })
}

/// `(swarm.stall_iterations, swarm.settle_deg)` by default under `st`: where a frame's search
/// ends. Under the planned rule once it has stalled or settled (the stability agent moves the
/// searched posture onto the plan: the committed walk is the same to 1e-9 rad as with every
/// iteration run, `docs/ALGORITHM.md`), under the others after every iteration and round, as the
/// paper runs them.
fn search_end(st: &StabilityConfig) -> (usize, f64) {
    if st.model == StabilityModel::Planned { (1, 1e-6) } else { (0, 0.0) }
}

/// `[launch]`: programs, deadlines, the restart policy.
fn launch(l: &LaunchConfig) -> Result<(), ConfigError> {
    for (key, v) in [
        ("launch.deadline_ms", l.deadline_ms),
        ("launch.grace_ms", l.grace_ms),
        ("launch.ready_timeout_ms", l.ready_timeout_ms),
        ("launch.spin_us", l.spin_us),
    ] {
        // Milli- and microseconds: exact in an f64 far beyond any accepted value.
        if !fields::of(key).holds(v as f64) {
            return Err(invalid(key, v, format!("must be {}", fields::of(key).text())));
        }
    }
    if !(l.restart_window_s > 0.0 && fields::of("launch.restart_window_s").holds(l.restart_window_s)) {
        return Err(invalid("launch.restart_window_s", l.restart_window_s, "must be a number > 0 and at most 86400 s"));
    }
    for (name, cmd) in [("launch.swarm", &l.swarm), ("launch.coordinator", &l.coordinator)] {
        if cmd.is_empty() || cmd[0].is_empty() {
            return Err(invalid(name, format!("{cmd:?}"), "must name a program, then its arguments"));
        }
    }
    for (joint, cmd) in &l.joints {
        if !JointId::ALL.iter().any(|j| j.name() == joint) {
            return Err(invalid(
                "launch.joints",
                joint,
                "must be a joint name: l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle",
            ));
        }
        if cmd.is_empty() || cmd[0].is_empty() {
            return Err(invalid(
                &format!("launch.joints.{joint}"),
                format!("{cmd:?}"),
                "must name a program, then its arguments",
            ));
        }
    }

    if !l.stability.is_empty() && l.stability[0].is_empty() {
        return Err(invalid(
            "launch.stability",
            format!("{:?}", l.stability),
            "must name a program, then its arguments",
        ));
    }
    Ok(())
}

/// `[stability]`.
fn stability(st: &StabilityConfig) -> Result<(), ConfigError> {
    checked("stability.gravity_m_s2", st.gravity_m_s2)?;
    Ok(())
}
