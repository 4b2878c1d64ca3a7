//! The gait model: what one frame's search is for, and how a candidate posture is completed,
//! checked and scored. One pure function, [`evaluate`], serves the joint swarms (fitness), the
//! stability agent (veto) and the recorder (the written frame), so all three always agree.
//!
//! A candidate carries the [`Coords`] the active swarms chose: each swarm searches its joint in
//! leg-axis coordinates (see [`Coords`]), which decouple the joints of one leg. [`evaluate`] turns
//! them into joint angles and closes the chain exactly (GAIT.md "exact closure", by construction
//! and by projection):
//! 1. root leg, bottom up from its planted flat foot: ankle and knee are searched, the hip
//!    follows so that the pelvis is level; in double support a pelvis the other leg cannot reach
//!    is lowered until it can (projection);
//! 2. other leg, top down from the pelvis: in double support it reaches its planted foot by
//!    inverse kinematics (the eq. 10 residual is the miss distance, zero when reachable); in
//!    single support its hip and knee are searched and the ankle follows so the foot stays flat.
//!    A swing foot that comes within the landing tolerance of its target is projected onto the
//!    ground (touchdown).

use nalgebra::Rotation3;

use crate::model::coords::{Coords, knee_offset};
use crate::model::gait::{GaitParams, Goal, Phase, VetoReason};
use crate::model::joint::{Joint, JointId, LegAngles, Pose, Side, Vec3};
use crate::model::kinematics::{
    Body, LegChain, LegPoints, body_from_pelvis, centre_of_mass, flat_foot, flat_leg_chain, flat_leg_chain_from,
    hip_offset, leg_forward, leg_inverse, m_ft, m_sg, segment_centres,
};
use crate::model::plan::{Plan, PlanError, PlanFrame};
use crate::model::polygon::{P2, Polygon, contact_corners, sole_corners, support_polygon};
use crate::model::walker::Walker;
use crate::model::zmp;

/// Weight of the pelvis-height term, per (deviation / 5 % of the height)².
pub const W_HEIGHT: f64 = 1.0;
/// Weight of the motion term, per radian moved in one frame.
pub const W_MOTION: f64 = 0.002;
/// Weight of the swing foot's lateral error relative to its forward error.
pub const W_LATERAL: f64 = 2.0;
/// Weight of the swing sole's clearance error (in clearances) relative to its forward and lateral
/// error (in step lengths).
pub const W_CLEARANCE: f64 = 0.3;
/// Weight of eq. 14 during the swing, per (distance / half the foot breadth)².
pub const W_COM: f64 = 1.0;
/// Where on its sine arch the swing sole's reference clearance starts: lift-off asks for
/// `sin(π · LIFT_PHASE)` of the clearance at once, so the foot rises before it moves forward.
pub const LIFT_PHASE: f64 = 0.25;
/// Fraction of the swing's forward travel at which the reference clearance is back to zero: the
/// foot arrives low and touches down within the landing tolerance.
pub const ARCH_END: f64 = 0.95;
/// In double support the leg that reaches its planted foot by inverse kinematics keeps at least
/// this knee flexion, degrees: the pelvis is lowered rather than the leg locked straight.
pub const MIN_IK_KNEE: f64 = 8.0;
/// Rounding of the task norms at zero (in units of their scale).
pub const SMOOTHING: f64 = 0.01;
/// Fitness added to any candidate that violates a constraint, plus its excess.
pub const INFEASIBLE: f64 = 10.0;

/// The walker and the gait with the tolerances derived from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The body.
    pub walker: Walker,
    /// The gait parameters.
    pub gait: GaitParams,
    /// Pelvis height the walk keeps, m.
    pub stance_height: f64,
    /// Single-sole margin the COM must reach before the swing foot may lift, m.
    pub liftoff_margin: f64,
    /// Horizontal distance to the landing point within which the swing foot touches down, m.
    pub landing_xy: f64,
    /// Sole height below which a swing foot near its target touches down, m.
    pub landing_z: f64,
    /// Horizontal distance from the landing point over which the swing foot's reference clearance
    /// falls to zero, m.
    pub landing_span: f64,
    /// Horizontal distance from lift-off over which the reference clearance rises, m.
    pub lift_span: f64,
    /// The final centring ends when the COM is this close to the polygon centre, m.
    pub centre_tolerance: f64,
    /// Hip-to-ankle distance with the knee at `MIN_IK_KNEE`: the farthest the leg that reaches
    /// its planted foot by inverse kinematics may be stretched, m.
    pub ik_reach: f64,
    /// The stability rule the swarms search under and the stability agent judges.
    pub rule: ComRule,
    /// Under the planned rule, the walk planned ahead (`Err` when the gait cannot be planned).
    pub plan: Result<std::sync::Arc<Plan>, PlanError>,
}

impl Model {
    /// The model of a walker walking this gait under this stability rule.
    pub fn new(walker: Walker, gait: GaitParams, rule: ComRule) -> Self {
        let (w, g) = (&walker, gait);
        let plan = match rule {
            ComRule::Static | ComRule::Zmp { .. } => {
                Err(PlanError { what: "only the planned rule plans ahead".into(), too_long: false })
            }
            ComRule::Planned { .. } => {
                let stance_height = w.stance_height(g.stance_knee);
                let ik_reach = w.hip_ankle_distance(MIN_IK_KNEE.to_radians());
                let (pose, ankles) = standing(w, stance_height);
                let com0 = centre_of_mass(w, &body_from_pelvis(w, Vec3::new(0.0, 0.0, stance_height), &pose));
                Plan::new(w, &g, ankles, com0, stance_height, ik_reach)
                    .map(|p| std::sync::Arc::new(multibody_corrected(w, g.gravity, g.dt, p)))
            }
        };
        Self::with_plan(walker, gait, rule, plan)
    }

    /// The model of a walker, gait and rule with its plan already made (by [`Model::new`] for the
    /// same three, in this process or another: `config::run::Handover`).
    pub fn with_plan(
        walker: Walker,
        gait: GaitParams,
        rule: ComRule,
        plan: Result<std::sync::Arc<Plan>, PlanError>,
    ) -> Self {
        let (w, g) = (&walker, gait);
        let stance_height = w.stance_height(g.stance_knee);
        let ik_reach = w.hip_ankle_distance(MIN_IK_KNEE.to_radians());
        Self {
            plan,
            stance_height,
            liftoff_margin: g.min_margin + 0.5 * (0.5 * w.foot_breadth - g.min_margin),
            landing_xy: 0.025 * g.step_length,
            landing_z: 0.002 * w.height,
            landing_span: 0.5 * g.step_length,
            lift_span: 0.25 * g.step_length,
            centre_tolerance: 0.1 * w.foot_breadth,
            ik_reach,
            rule,
            walker,
            gait,
        }
    }
}

/// What one frame's search is for (carried to the agents as a `protocol::FrameTask`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Task {
    /// Frame.
    pub frame: u32,
    /// Step (1-based; 0 outside steps).
    pub step: u32,
    /// Support phase.
    pub phase: Phase,
    /// Task term.
    pub goal: Goal,
    /// Root leg.
    pub root: Side,
    /// Root foot's ankle.
    pub root_ankle: Vec3,
    /// Other planted ankle (double support).
    pub other_ankle: Vec3,
    /// COM target or landing point.
    pub target: Vec3,
    /// Memory particles.
    pub memory: Pose,
    /// Initial velocity scale per swarm (the transferred particle dynamics).
    pub velocity_scale: [[f64; 2]; 6],
    /// COM of the last two committed frames, `[n-1, n-2]`.
    pub com_history: [Vec3; 2],
    /// The pose committed before the memory's (frame `n-2`; the memory itself at the start).
    pub memory_prev: Pose,
}

impl Task {
    /// The swarms that search in this task, in the order of the hierarchy (GAIT.md): along the
    /// root leg ankle then knee, along the swinging leg knee then hip. The others are derived by
    /// closure.
    pub fn active_joints(&self) -> Vec<JointId> {
        // The chains of [`Task::stages`], one after the other.
        let stages = self.stages();
        stages.iter().map(|s| s[0]).chain(stages.iter().filter_map(|s| s.get(1).copied())).collect()
    }

    /// The searched joints of one exchange round, stage by stage: each leg's chain bottom to
    /// top (the supporting leg's ankle then knee; the swinging leg's knee then hip), the two
    /// chains side by side. The swarms of one stage search at the same time, each in the context
    /// of the bests of the stages before; a stage's bests are merged before the next.
    pub fn stages(&self) -> Vec<Vec<JointId>> {
        let root = [JointId::new(self.root, Joint::Ankle), JointId::new(self.root, Joint::Knee)];
        let s = self.root.other();
        let swing = [JointId::new(s, Joint::Knee), JointId::new(s, Joint::Hip)];
        (0..2).map(|k| if self.phase == Phase::Single { vec![root[k], swing[k]] } else { vec![root[k]] }).collect()
    }
}

/// A constraint a candidate breaks: what the stability agent vetoes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    /// The reason.
    pub reason: VetoReason,
    /// The joint concerned, for limit and speed violations.
    pub joint: Option<JointId>,
    /// The offending value (angle, depth, residual, margin).
    pub value: f64,
}

/// The zero-moment point of a candidate under the ZMP rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZmpEval {
    /// Signed margin of the ZMP in the support polygon, m.
    pub margin: f64,
    /// Signed margin, in the same polygon, of the ZMP the walker would have if it held this
    /// posture in the next frame (stopped at once), m. Keeping it inside keeps a hold possible:
    /// a one-frame search cannot plan a deceleration, so it must never need one.
    pub stop_margin: f64,
    /// The same stop ZMP's margin in the root sole alone, m: a shift ends only once the walker
    /// could stop over the sole it is about to stand on.
    pub stop_root_margin: f64,
}

/// How far the COM particle may move a searched posture onto the planned one (the pelvis, or the
/// swing ankle), in units of the walker's height: farther, and the swarms have not found the
/// plan's posture ([`VetoReason::OffPlan`]).
pub const OFF_PLAN: f64 = 0.03;

/// The fitness the swarms minimise for `candidate`: under the dynamic rule the searched posture's
/// distance from the planned one, before the COM particle's projection (which a single swarm's
/// move must not be hidden by); under the static rule [`evaluate`]'s fitness.
pub fn search_fitness(m: &Model, t: &Task, candidate: &Coords) -> f64 {
    search_fitness_memo(m, t, candidate, &mut LegMemo::default())
}

/// [`search_fitness`] for many candidates of one task, remembering each leg's closure: a swarm
/// moves one joint, so the other leg (and, for a swing joint, the supporting one) is the same for
/// every particle and is solved once. The memo is keyed by the exact bits of the leg's
/// coordinates, so the values are those [`search_fitness`] gives; use one memo per task.
pub fn search_fitness_memo(m: &Model, t: &Task, candidate: &Coords, memo: &mut LegMemo) -> f64 {
    match (m.rule, &m.plan) {
        (ComRule::Planned { .. }, Ok(plan)) => planned_search_fitness(m, t, candidate, plan, memo),
        _ => evaluate_memo(m, t, candidate, m.rule, memo).fitness,
    }
}

/// The legs [`search_fitness_memo`] has solved for one task: per leg, the coordinates' bits and
/// the leg's angles, segments and hip-to-ankle offset.
#[derive(Debug, Clone, Default)]
pub struct LegMemo {
    legs: [Option<SolvedLeg>; 2],
    /// Per leg: the last knee flexion's bits, its [`knee_offset`] and its rotation `m_sg(−knee)`
    /// (a hip or ankle swarm moves the leg at a fixed knee).
    knees: [Option<(u64, f64, Rotation3<f64>)>; 2],
    /// Per leg: the last signed hip roll's bits and its rotation `m_ft` (a knee swarm moves the
    /// leg at a fixed roll).
    rolls: [Option<(u64, Rotation3<f64>)>; 2],
}

/// One leg [`LegMemo`] holds: its coordinates' bits, angles, segments and hip-to-ankle offset.
type SolvedLeg = ([u64; 3], LegAngles, LegChain, Vec3);

impl LegMemo {
    /// The leg of `side` for coordinates `key` (`[axis pitch, roll, knee]`), solved the first
    /// time these exact coordinates are asked for.
    fn leg(&mut self, w: &Walker, side: Side, key: [f64; 3]) -> (LegAngles, Vec3) {
        let bits = key.map(f64::to_bits);
        if let Some((k, a, _, d)) = &self.legs[side.index()]
            && *k == bits
        {
            return (*a, *d);
        }
        let i = side.index();
        let (offset, knee) = match self.knees[i] {
            Some((b, o, r)) if b == bits[2] => (o, r),
            _ => {
                let k = (knee_offset(w, key[2]), m_sg(-key[2]));
                self.knees[i] = Some((bits[2], k.0, k.1));
                k
            }
        };
        let a = LegAngles::flat_from_hip(key[0] + offset, key[1], key[2]);
        let signed = side.sign() * a.hip_roll;
        let roll = match self.rolls[i] {
            Some((b, r)) if b == signed.to_bits() => r,
            _ => {
                let r = m_ft(signed);
                self.rolls[i] = Some((signed.to_bits(), r));
                r
            }
        };
        let c = flat_leg_chain_from(w, &roll, a.hip_pitch, &knee);
        let d = c.hip_to_ankle();
        self.legs[i] = Some((bits, a, c, d));
        (a, d)
    }

    /// The segments of the leg of `side` last asked for ([`LegMemo::leg`]), if any.
    fn chain(&self, side: Side) -> Option<&LegChain> {
        self.legs[side.index()].as_ref().map(|(_, _, c, _)| c)
    }
}

/// A completed, checked and scored candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// The complete pose (derived joints filled in).
    pub pose: Pose,
    /// Every point.
    pub body: Body,
    /// Whole-body COM.
    pub com: Vec3,
    /// Signed margin of the COM projection in the support polygon, m.
    pub margin: f64,
    /// Signed margin of the COM projection in the root sole alone, m.
    pub root_margin: f64,
    /// Eq. 14: distance of the COM projection from the support polygon's centroid, m.
    pub eq14: f64,
    /// The task term (dimensionless).
    pub task: f64,
    /// The fitness the swarms minimise.
    pub fitness: f64,
    /// Under the ZMP rule, the zero-moment point's margins.
    pub zmp: Option<ZmpEval>,
    /// The first constraint broken, if any.
    pub violation: Option<Violation>,
    /// The swing foot touched down in this candidate.
    pub touchdown: bool,
    /// Under the dynamic rule, how far the COM particle moved the searched posture onto the
    /// plan (the larger of the pelvis's and the swing ankle's displacement), m.
    pub projection: f64,
}

fn planted(w: &Walker, leg: &mut LegPoints, ankle: Vec3) {
    let (heel, toe) = flat_foot(w, ankle);
    leg.ankle = ankle;
    leg.heel = heel;
    leg.toe = toe;
}

fn xy(v: &Vec3) -> P2 {
    [v.x, v.y]
}

fn horizontal(a: &Vec3, b: &Vec3) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

/// Which point must stay inside the support polygon (by `min_margin`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum ComRule {
    /// GAIT.md's static stability: the COM projection.
    Static,
    /// Dynamic stability: the zero-moment point of the cart-table model ([`crate::model::zmp`]) at the
    /// walk's own timing, from the candidate's COM and the two committed before it.
    Zmp {
        /// Gravity, m/s².
        gravity: f64,
    },
    /// Dynamic stability over the walk planned ahead ([`crate::model::plan`]): the contract's
    /// central-difference ZMP of every frame on the planned COM path.
    Planned {
        /// Gravity, m/s².
        gravity: f64,
    },
}

/// Completes, checks and scores one candidate (see the module doc) under the model's stability
/// rule, so the swarms search for what the stability agent accepts.
pub fn evaluate(m: &Model, t: &Task, candidate: &Coords) -> Evaluation {
    evaluate_with(m, t, candidate, m.rule)
}

/// The posture a candidate's coordinates give by themselves: the chain closed (derived joints
/// filled in), before the COM particle moves it onto the plan. What `inspect --joint` compares
/// the committed posture with.
pub fn searched_pose(m: &Model, t: &Task, candidate: &Coords) -> Pose {
    close_chain(m, t, candidate, true, &mut LegMemo::default()).pose
}

/// Where a violation is: the joint it names, or for a sole below the ground the lowest sole
/// point (`l_heel`, `r_toe`, …); empty when it is the whole posture's.
pub fn violation_place(v: &Violation, body: &Body) -> String {
    if let Some(id) = v.joint {
        return id.name().to_string();
    }
    if v.reason == VetoReason::GroundPenetration {
        let mut lowest = (f64::INFINITY, String::new());
        for (leg, side) in body.legs.iter().zip(["l", "r"]) {
            for (p, name) in [(leg.heel, "heel"), (leg.toe, "toe")] {
                if p.z < lowest.0 {
                    lowest = (p.z, format!("{side}_{name}"));
                }
            }
        }
        return lowest.1;
    }
    String::new()
}

/// [`evaluate`] under a COM rule.
pub fn evaluate_with(m: &Model, t: &Task, candidate: &Coords, rule: ComRule) -> Evaluation {
    evaluate_memo(m, t, candidate, rule, &mut LegMemo::default())
}

fn evaluate_memo(m: &Model, t: &Task, candidate: &Coords, rule: ComRule, memo: &mut LegMemo) -> Evaluation {
    if let (ComRule::Planned { gravity }, Ok(plan)) = (rule, &m.plan) {
        return evaluate_planned(m, t, candidate, (plan, gravity));
    }
    let Closed { pose, body, pelvis, residual, touchdown } = close_chain(m, t, candidate, true, memo);
    let com = centre_of_mass(&m.walker, &body);
    let Judged { margin, root_margin, eq14, zmp } = judge(m, t, &body, &com, rule);
    let judged = match zmp {
        None => (margin, VetoReason::OutsidePolygon),
        Some(z) => (z.margin.min(z.stop_margin), VetoReason::ZmpOutside),
    };
    let (violation, excess) = constraints(m, t, &pose, &body, judged, residual);
    let task = task_term(m, t, &body, &com, eq14, touchdown);
    let h = m.walker.height;
    let mut fitness =
        task + W_HEIGHT * ((pelvis.z - m.stance_height) / (0.05 * h)).powi(2) + W_MOTION * motion(&pose, &t.memory);
    if violation.is_some() {
        fitness += INFEASIBLE + excess;
    }
    if !fitness.is_finite() {
        fitness = f64::MAX;
    }
    Evaluation { pose, body, com, margin, root_margin, eq14, task, fitness, zmp, violation, touchdown, projection: 0.0 }
}

/// [`evaluate`] under the dynamic rule (see `docs/ALGORITHM.md`, "the planned walk"): the
/// searched posture is scored by its distance from the plan's frame (the COM projection, the
/// pelvis height, the swing ankle); the COM particle then moves it onto the
/// plan — the pelvis so that the COM is the planned one to 1e-12 m, the swing ankle onto its
/// planned point, both legs closed by inverse kinematics — and judges that posture: the ZMP of
/// this frame (with the plan's next COM) and of the one before (with the committed history), the
/// joint speeds and accelerations, and how far it had to be moved.
fn evaluate_planned(m: &Model, t: &Task, candidate: &Coords, (plan, gravity): (&Plan, f64)) -> Evaluation {
    let w = &m.walker;
    let pf = plan.frame(t.frame);
    let searched = close_chain(m, t, candidate, false, &mut LegMemo::default());
    let task = planned_task(m, t, pf, &searched);
    let (pose, body, residual, projection) = onto_plan(m, t, pf, &searched);
    let com = centre_of_mass(w, &body);
    let Judged { margin, root_margin, eq14, .. } = judge(m, t, &body, &com, ComRule::Static);
    let mut fitness = task + W_MOTION * motion(&pose, &t.memory);
    let z = planned_zmp(m, t, plan, &body, &com, gravity);
    let (first, mut excess) =
        constraints(m, t, &pose, &body, (z.margin.min(z.stop_margin), VetoReason::ZmpOutside), residual);
    let mut tally = Tally { first, excess: 0.0 };
    accelerations(m, t, &pose, &mut tally);
    let limit = OFF_PLAN * w.height;
    if projection > limit {
        let v = Violation { reason: VetoReason::OffPlan, joint: None, value: projection };
        tally.flag(v, (projection - limit) / w.height);
    }
    excess += tally.excess;
    let violation = tally.first;
    if violation.is_some() {
        fitness += INFEASIBLE + excess;
    }
    if !fitness.is_finite() {
        fitness = f64::MAX;
    }
    Evaluation {
        pose,
        body,
        com,
        margin,
        root_margin,
        eq14,
        task,
        fitness,
        zmp: Some(z),
        violation,
        touchdown: pf.touchdown,
        projection,
    }
}

/// What a swarm minimises under the planned rule: the searched posture's distance from the plan's
/// frame and its motion, with the constraints the projection does not change (its limits, the
/// ground, the feet, the closure) — the searched posture before the COM particle projects it, so
/// no projection, margins or ZMP ([`evaluate_planned`] judges the projected one).
fn planned_search_fitness(m: &Model, t: &Task, candidate: &Coords, plan: &Plan, memo: &mut LegMemo) -> f64 {
    let pf = plan.frame(t.frame);
    let searched = close_chain(m, t, candidate, false, memo);
    let task = planned_task(m, t, pf, &searched);
    let mut fitness = task + W_MOTION * motion(&searched.pose, &t.memory);
    let (violation, excess) = search_constraints(m, &searched.pose, &searched.body, searched.residual);
    if violation.is_some() {
        fitness += INFEASIBLE + excess;
    }
    if fitness.is_finite() { fitness } else { f64::MAX }
}

/// The planned rule's task term: how far the searched posture's COM, pelvis height and swing
/// ankle are from the plan's frame (dimensionless, half a foot breadth as the unit).
fn planned_task(m: &Model, t: &Task, pf: &PlanFrame, searched: &Closed) -> f64 {
    let scale = 0.5 * m.walker.foot_breadth;
    let com0 = centre_of_mass(&m.walker, &searched.body);
    let rounded = |e: f64| (e * e + SMOOTHING * SMOOTHING).sqrt();
    let mut task = rounded(horizontal(&com0, &Vec3::new(pf.com[0], pf.com[1], 0.0)) / scale)
        + rounded((searched.pelvis.z - pf.pelvis_z) / scale);
    if let Some(g) = pf.swing {
        task += rounded((searched.body.legs[t.root.other().index()].ankle - g).norm() / scale);
    }
    task
}

/// How far a pose is from the committed one: the sum of every angle's change, rad.
fn motion(pose: &Pose, memory: &Pose) -> f64 {
    let mut motion = 0.0;
    for j in 0..6 {
        motion += (pose.q[j][0] - memory.q[j][0]).abs() + (pose.q[j][1] - memory.q[j][1]).abs();
    }
    motion
}

/// The COM particle's projection of a searched posture onto the plan's frame (see
/// [`onto_plan_from`]). Returns the pose, the body, the closure's residual and how far the pelvis
/// or the swing ankle moved.
fn onto_plan(m: &Model, t: &Task, pf: &PlanFrame, searched: &Closed) -> (Pose, Body, f64, f64) {
    let (pose, body, residual) = onto_plan_from(&m.walker, pf, searched.pelvis);
    let moved_pelvis = (body.pelvis - searched.pelvis).norm();
    let moved_swing = match pf.swing {
        Some(g) => (g - searched.body.legs[t.root.other().index()].ankle).norm(),
        None => 0.0,
    };
    (pose, body, residual, moved_pelvis.max(moved_swing))
}

/// The posture of a plan frame from a pelvis guess: the pelvis at the plan's height and moved
/// horizontally (secant steps per axis) until the COM is the planned one, both legs closed by
/// inverse kinematics to the plan's ankles (the root's planted foot, the other's planted foot or
/// swing ankle) with the plan's sole pitches. Returns the pose, the body and the closure's
/// residual.
fn onto_plan_from(w: &Walker, pf: &PlanFrame, guess: Vec3) -> (Pose, Body, f64) {
    let (root, other) = (pf.root, pf.root.other());
    let (root_ankle, other_ankle) = (pf.ankles[root.index()], pf.ankles[other.index()]);
    let (root_pitch, other_pitch) = (pf.pitch[root.index()], pf.pitch[other.index()]);
    let other_planted = pf.swing.is_none() || pf.touchdown;
    let mut pelvis = Vec3::new(guess.x, guess.y, pf.pelvis_z);
    let mut gain = [1.0; 2];
    let mut last: Option<([f64; 2], [f64; 2])> = None;
    let mut out = None;
    for _ in 0..40 {
        let (rl, r1) = pitched_leg(w, root, pelvis + hip_offset(w, root), root_ankle, root_pitch);
        let (ol, r2) = pitched_leg(w, other, pelvis + hip_offset(w, other), other_ankle, other_pitch);
        let mut pose = Pose::default();
        pose.set_leg(root, rl);
        pose.set_leg(other, ol);
        let mut body = body_from_pelvis(w, pelvis, &pose);
        if root_pitch == 0.0 {
            planted(w, &mut body.legs[root.index()], root_ankle);
        }
        if other_planted && other_pitch == 0.0 {
            planted(w, &mut body.legs[other.index()], other_ankle);
        }
        let com = centre_of_mass(w, &body);
        out = Some((pose, body, r1 + r2));
        let err = [pf.com[0] - com.x, pf.com[1] - com.y];
        if err[0].abs().max(err[1].abs()) < 1e-13 {
            break;
        }
        let now = ([pelvis.x, pelvis.y], [com.x, com.y]);
        if let Some((p, c)) = last {
            for ax in 0..2 {
                let dc = now.1[ax] - c[ax];
                if dc.abs() > 1e-14 {
                    gain[ax] = ((now.0[ax] - p[ax]) / dc).clamp(0.5, 2.0);
                }
            }
        }
        last = Some(now);
        pelvis.x += gain[0] * err[0];
        pelvis.y += gain[1] * err[1];
    }
    out.expect("at least one iteration")
}

/// Inverse kinematics of a leg whose sole pitches by `pitch` (rad, toe up positive; 0 is
/// [`leg_inverse`]'s flat foot): the hip and knee put the ankle near `ankle`, the ankle pitch
/// tilts the sole. The sole's leading end of the roll — its heel edge's centre for `pitch > 0`,
/// its toe edge's for `pitch < 0` — is put exactly where the plan's ankle puts it with a pure
/// pitch, the ankle moved (fixed-point steps) for it, whatever the hip roll does to the ankle's
/// axis (a leg of five joints turns a pitched foot about the vertical while its hip is rolled).
/// A planted foot so keeps the edge it stands on, and a swinging foot the same end, so that a
/// foot lifting off its toe or landing on its heel leaves or reaches the ground without a jump
/// (placing a swinging foot by its ankle instead moved the lifting toe 4–8 mm sideways in one
/// frame; docs/ALGORITHM.md item 21). Returns the angles and eq. 10's residual.
fn pitched_leg(w: &Walker, side: Side, hip: Vec3, ankle: Vec3, pitch: f64) -> (LegAngles, f64) {
    if pitch == 0.0 {
        return leg_inverse(w, side, hip, ankle);
    }
    let along = if pitch > 0.0 { w.ankle_to_heel() } else { w.ankle_to_toe() };
    let pivot = ankle + m_sg(pitch) * Vec3::new(along, 0.0, -w.ankle_height);
    let mut target = ankle;
    let mut out = (LegAngles::default(), 0.0);
    for _ in 0..12 {
        let (mut a, r) = leg_inverse(w, side, hip, target);
        a.ankle_pitch += pitch;
        out = (a, r);
        let p = leg_forward(w, side, hip, &a);
        let miss = pivot - if pitch > 0.0 { p.heel } else { p.toe };
        if miss.norm() < 1e-14 {
            break;
        }
        target += miss;
    }
    out
}

/// Every plan frame's posture as the COM particle projects it, in order (each frame's pelvis
/// guess the frame before's), with its closure's residual.
fn plan_postures<'a>(w: &'a Walker, plan: &'a Plan) -> impl Iterator<Item = (Pose, Body, f64)> + 'a {
    plan.frames.iter().scan(Vec3::new(0.0, 0.0, plan.frames[0].pelvis_z), move |guess, pf| {
        let (pose, body, residual) = onto_plan_from(w, pf, *guess);
        *guess = body.pelvis;
        Some((pose, body, residual))
    })
}

/// How many times the plan's COM path is solved again for the multi-body ZMP of its own postures.
pub const MULTIBODY_PASSES: usize = 3;

/// Corrects the plan for the walker's segments: the cart-table model puts the whole mass at the
/// COM, but a swinging leg accelerates its own mass and moves the real (multi-body) ZMP by up to
/// half a foot length. From the plan's postures (every frame projected as the COM particle does)
/// the multi-body ZMP of every frame is compared with the cart-table one, and the COM path solved
/// again so that the two lie symmetrically about the target: both inside the sole when the sole
/// can hold both. Returns the corrected plan.
fn multibody_corrected(w: &Walker, gravity: f64, dt: f64, mut plan: Plan) -> Plan {
    for _ in 0..MULTIBODY_PASSES {
        let segments: Vec<_> = plan_postures(w, &plan).map(|(_, body, _)| segment_centres(w, &body)).collect();
        let offsets: Vec<[f64; 2]> = (0..segments.len())
            .map(|k| {
                if k == 0 || k + 1 == segments.len() {
                    return [0.0; 2];
                }
                let (mb, ct) = zmp::multibody(&segments[k - 1], &segments[k], &segments[k + 1], dt, gravity);
                [mb[0] - ct[0], mb[1] - ct[1]]
            })
            .collect();
        let heights: Option<Vec<f64>> = plan.keep_inside.map(|_| {
            segments.iter().map(|seg| seg.iter().map(|(m, c)| m * c.z).sum::<f64>() / w.segment_mass.total()).collect()
        });
        plan.shift_references(w, &offsets, heights.as_deref(), 0.5, gravity, dt);
    }
    plan
}

/// The zero-moment points the dynamic rule judges, by the contract's central difference: this
/// frame's (with the plan's next COM; the standing walker's COM in frame 0) as `margin`, the
/// previous frame's (now that this frame's COM is known; none before frame 2) as `stop_margin`,
/// both in this frame's support polygon.
fn planned_zmp(m: &Model, t: &Task, plan: &Plan, body: &Body, com: &Vec3, g: f64) -> ZmpEval {
    let (poly, _) = support(&m.walker, t, body);
    let (margin, stop_margin) = planned_margins(&poly, plan, t.frame, com, &t.com_history, g, m.gait.dt);
    ZmpEval { margin, stop_margin, stop_root_margin: margin }
}

/// The planned rule's two ZMP margins of frame `frame` in its support polygon `poly`, its COM
/// `com` and the two committed before it (`history`, latest first): this frame's cart-table ZMP
/// with the plan's next COM, and the frame before's with this COM (infinite before frame 2).
fn planned_margins(
    poly: &Polygon,
    plan: &Plan,
    frame: u32,
    com: &Vec3,
    history: &[Vec3; 2],
    g: f64,
    dt: f64,
) -> (f64, f64) {
    let dt2 = dt * dt;
    let cart = |base: &Vec3, before: &Vec3, after: &Vec3| {
        let a = (after - 2.0 * base + before) / dt2;
        [base.x - base.z / g * a.x, base.y - base.z / g * a.y]
    };
    let now = if frame == 0 {
        [com.x, com.y]
    } else {
        let n = plan.frame(frame + 1).com;
        cart(com, &history[0], &Vec3::new(n[0], n[1], com.z))
    };
    let stop = if frame >= 2 { poly.margin(cart(&history[0], &history[1], com)) } else { f64::INFINITY };
    (poly.margin(now), stop)
}

/// The joint accelerations against the two committed poses before this one.
fn accelerations(m: &Model, t: &Task, pose: &Pose, tally: &mut Tally) {
    let step2 = m.gait.max_joint_step2();
    for id in JointId::ALL {
        let (q, q1, q2) = (pose.joint(id), t.memory.joint(id), t.memory_prev.joint(id));
        for d in 0..2 {
            let a = q[d] - 2.0 * q1[d] + q2[d];
            let out = a.abs() - step2;
            if out > 1e-12 {
                tally.flag(
                    Violation { reason: VetoReason::JointAccel, joint: Some(id), value: a / (m.gait.dt * m.gait.dt) },
                    out,
                );
            }
        }
    }
}

/// The constraints of a searched posture that its projection onto the plan leaves as they are.
fn search_constraints(m: &Model, pose: &Pose, body: &Body, residual: f64) -> (Option<Violation>, f64) {
    if !finite(pose, body) {
        return (Some(Violation { reason: VetoReason::NonFinite, joint: None, value: f64::NAN }), 1e6);
    }
    let mut tally = Tally::default();
    closure(&m.walker, residual, &mut tally);
    joint_limits(m, pose, &mut tally);
    ground(&m.walker, body, &mut tally);
    (tally.first, tally.excess)
}

/// Every angle and every point is a number.
fn finite(pose: &Pose, body: &Body) -> bool {
    // Every value looked at, without branching or copying (it runs for every candidate).
    let mut ok = true;
    let mut look = |p: &Vec3| ok &= p.x.is_finite() & p.y.is_finite() & p.z.is_finite();
    look(&body.pelvis);
    look(&body.neck);
    for l in &body.legs {
        for p in [&l.hip, &l.knee, &l.ankle, &l.heel, &l.toe] {
            look(p);
        }
    }
    for q in &pose.q {
        ok &= q[0].is_finite() & q[1].is_finite();
    }
    ok
}

/// Eq. 10's residual: a planted foot the chain does not reach.
fn closure(w: &Walker, residual: f64, tally: &mut Tally) {
    if residual > 1e-9 {
        let v = Violation { reason: VetoReason::KinematicInconsistency, joint: None, value: residual };
        tally.flag(v, residual / w.height);
    }
}

/// No sole point below the ground.
fn ground(w: &Walker, body: &Body, tally: &mut Tally) {
    for leg in &body.legs {
        let low = leg.heel.z.min(leg.toe.z);
        if low < -1e-9 {
            tally.flag(Violation { reason: VetoReason::GroundPenetration, joint: None, value: low }, -low / w.height);
        }
    }
}

/// The feet apart: the left sole's inner edge left of the right sole's.
fn feet(w: &Walker, body: &Body, tally: &mut Tally) {
    let [l, r] = &body.legs;
    let gap = (l.heel.y.min(l.toe.y) - 0.5 * w.foot_breadth) - (r.heel.y.max(r.toe.y) + 0.5 * w.foot_breadth);
    if gap <= 0.0 {
        tally.flag(Violation { reason: VetoReason::FeetCrossing, joint: None, value: gap }, -gap / w.height + 1e-3);
    }
}

/// A candidate with its chain closed: both legs' angles and every point, the planted feet flat.
struct Closed {
    pose: Pose,
    body: Body,
    pelvis: Vec3,
    /// Eq. 10's residual: how far a planted foot is missed, m.
    residual: f64,
    touchdown: bool,
}

/// Closes the chain of a candidate (steps 1 and 2 of the module doc).
fn close_chain(m: &Model, t: &Task, candidate: &Coords, landing: bool, memo: &mut LegMemo) -> Closed {
    let w = &m.walker;
    let root = t.root;
    let other = root.other();
    let ra = candidate[JointId::new(root, Joint::Ankle).index()];
    let rk = candidate[JointId::new(root, Joint::Knee).index()][0];
    // Each leg's rotations are computed once: the chain found here is placed on the pelvis below.
    let (mut root_leg, to_ankle) = memo.leg(w, root, [ra[0], -ra[1], rk]);
    let root_hip = t.root_ankle - to_ankle;
    // Per leg, whether its segments are the memo's (else they follow from its angles below).
    let mut from_memo = [false; 2];
    from_memo[root.index()] = true;
    let mut pelvis = root_hip - hip_offset(w, root);
    let mut residual = 0.0;
    if t.phase == Phase::Double {
        // Projection: a pelvis the other leg cannot reach without straightening past
        // `MIN_IK_KNEE` is lowered until it can, and the root leg solved again for it.
        let r = t.other_ankle - (pelvis + hip_offset(w, other));
        let reach = m.ik_reach;
        let rxy2 = r.x * r.x + r.y * r.y;
        if r.norm() > reach && rxy2 < reach * reach && r.z < 0.0 {
            pelvis.z -= -(reach * reach - rxy2).sqrt() - r.z;
            let (a, res) = leg_inverse(w, root, pelvis + hip_offset(w, root), t.root_ankle);
            root_leg = a;
            from_memo[root.index()] = false;
            residual += res;
        }
    }
    let other_hip = pelvis + hip_offset(w, other);

    let mut touchdown = false;
    let mut other_planted = None;
    let other_leg = match t.phase {
        Phase::Double => {
            let (a, r) = leg_inverse(w, other, other_hip, t.other_ankle);
            residual += r;
            other_planted = Some(t.other_ankle);
            a
        }
        Phase::Single => {
            let h = candidate[JointId::new(other, Joint::Hip).index()];
            let k = candidate[JointId::new(other, Joint::Knee).index()][0];
            let (a, to_ankle) = memo.leg(w, other, [h[0], h[1], k]);
            let ankle = other_hip + to_ankle;
            let near = horizontal(&ankle, &t.target) <= m.landing_xy;
            let low = landing && t.goal == Goal::Swing && near && ankle.z - w.ankle_height <= m.landing_z;
            // The foot is set down only where setting it down keeps the leg within one frame's
            // joint step of the committed posture: at a short `dt` the last `landing_z` is more
            // than a frame's step of the knee, and a foot set down from there would be vetoed in
            // every candidate, hovering at `landing_z` until the phase stalled.
            let down = low.then(|| Vec3::new(ankle.x, ankle.y, w.ankle_height));
            match down.map(|down| (down, leg_inverse(w, other, other_hip, down))) {
                Some((down, (a2, r))) if within_step(m, &a2, &t.memory.leg(other)) => {
                    residual += r;
                    touchdown = true;
                    other_planted = Some(down);
                    a2
                }
                _ => {
                    from_memo[other.index()] = true;
                    a
                }
            }
        }
    };
    let mut pose = Pose::default();
    pose.set_leg(root, root_leg);
    pose.set_leg(other, other_leg);
    // Every leg closed here has a flat foot (the supporting legs solved by inverse kinematics too).
    // As `body_from_chains`, without copying the memo's segments.
    let leg = |s: Side| {
        let hip = pelvis + hip_offset(w, s);
        match memo.chain(s).filter(|_| from_memo[s.index()]) {
            Some(c) => c.at(hip),
            None => flat_leg_chain(w, s, &pose.leg(s)).at(hip),
        }
    };
    // Written out: `array::map` copies each leg's points several times on the way.
    let legs = [leg(Side::BOTH[0]), leg(Side::BOTH[1])];
    let mut body = Body { pelvis, neck: pelvis + Vec3::new(0.0, 0.0, w.hat), legs };
    planted(w, &mut body.legs[root.index()], t.root_ankle);
    if let Some(a) = other_planted {
        planted(w, &mut body.legs[other.index()], a);
    }
    Closed { pose, body, pelvis, residual, touchdown }
}

/// Every angle of leg `a` within one frame's joint step of `from` (as [`joint_constraints`]
/// judges it).
fn within_step(m: &Model, a: &LegAngles, from: &LegAngles) -> bool {
    let step = m.gait.max_joint_step() + 1e-12;
    [
        a.hip_pitch - from.hip_pitch,
        a.hip_roll - from.hip_roll,
        a.knee - from.knee,
        a.ankle_pitch - from.ankle_pitch,
        a.ankle_roll - from.ankle_roll,
    ]
    .iter()
    .all(|d| d.abs() <= step)
}

/// Where a candidate's COM (and, under the ZMP rule, its ZMP) stands in the support polygon.
struct Judged {
    margin: f64,
    root_margin: f64,
    eq14: f64,
    zmp: Option<ZmpEval>,
}

fn judge(m: &Model, t: &Task, body: &Body, com: &Vec3, rule: ComRule) -> Judged {
    let (poly, root_poly) = support(&m.walker, t, body);
    let c = xy(com);
    let margin = poly.margin(c);
    let root_margin = match t.phase {
        Phase::Double => root_poly.margin(c),
        Phase::Single => margin,
    };
    let centre = poly.centroid();
    let eq14 = ((c[0] - centre[0]).powi(2) + (c[1] - centre[1]).powi(2)).sqrt();
    let zmp = match rule {
        ComRule::Static | ComRule::Planned { .. } => None,
        ComRule::Zmp { gravity } => {
            // Frame 0 has no history: the walker stood still.
            let [p1, p2] = if t.frame == 0 { [*com, *com] } else { t.com_history };
            let dt = m.gait.dt;
            let z = zmp::zmp(com, &p1, &p2, dt, gravity);
            // Holding this posture in the next frame stops the COM at once: the ZMP of that stop.
            let stop = zmp::zmp(com, com, &p1, dt, gravity);
            Some(ZmpEval {
                margin: poly.margin(z),
                stop_margin: poly.margin(stop),
                stop_root_margin: root_poly.margin(stop),
            })
        }
    };
    Judged { margin, root_margin, eq14, zmp }
}

/// The task term of the phase (dimensionless). Every term is smooth (a norm rounded at zero, or a
/// square), so that the swarms, each moving one joint in the context of the others, never meet a
/// kink that no single joint can get over; the task terms are norms, so their pull does not fade
/// near the goal.
fn task_term(m: &Model, t: &Task, body: &Body, com: &Vec3, eq14: f64, touchdown: bool) -> f64 {
    let w = &m.walker;
    let half_breadth = 0.5 * w.foot_breadth;
    match t.goal {
        Goal::Shift | Goal::Centre => {
            ((horizontal(com, &t.target) / half_breadth).powi(2) + SMOOTHING * SMOOTHING).sqrt()
        }
        Goal::Swing => {
            let ankle = body.legs[t.root.other().index()].ankle;
            let span = (t.target.x - t.other_ankle.x).abs().max(0.25 * m.gait.step_length);
            let progress = (1.0 - (t.target.x - ankle.x) / span).clamp(0.0, 1.0);
            let z_ref = m.gait.clearance
                * (std::f64::consts::PI * (LIFT_PHASE + (1.0 - LIFT_PHASE) * (progress / ARCH_END).min(1.0))).sin();
            let z = if touchdown { z_ref } else { ankle.z - w.ankle_height };
            let l2 = m.gait.step_length.powi(2);
            let e2 = ((t.target.x - ankle.x).powi(2) + W_LATERAL * (t.target.y - ankle.y).powi(2)) / l2;
            let c = m.gait.clearance;
            (e2 + SMOOTHING * SMOOTHING).sqrt()
                + W_CLEARANCE * (((z - z_ref) / c).powi(2) + SMOOTHING * SMOOTHING).sqrt()
                + W_COM * (eq14 / half_breadth).powi(2)
        }
    }
}

/// The constraints a candidate breaks: the first (in the order checked) and the summed excess
/// of all, normalised.
#[derive(Default)]
struct Tally {
    first: Option<Violation>,
    excess: f64,
}

impl Tally {
    fn flag(&mut self, v: Violation, amount: f64) {
        self.excess += amount;
        if self.first.is_none() {
            self.first = Some(v);
        }
    }
}

/// Checks every constraint of GAIT.md's invariants that a single frame can break. Returns the
/// first violation (in the order of [`VetoReason`]'s severity used here) and the summed excess
/// of all of them, normalised, which gives the swarms a slope back to feasibility.
fn constraints(
    m: &Model,
    t: &Task,
    pose: &Pose,
    body: &Body,
    (margin, outside): (f64, VetoReason),
    residual: f64,
) -> (Option<Violation>, f64) {
    let w = &m.walker;
    if !finite(pose, body) {
        return (Some(Violation { reason: VetoReason::NonFinite, joint: None, value: f64::NAN }), 1e6);
    }
    let mut tally = Tally::default();
    closure(w, residual, &mut tally);
    joint_constraints(m, t, pose, &mut tally);
    ground(w, body, &mut tally);
    feet(w, body, &mut tally);
    if margin < m.gait.min_margin {
        let v = Violation { reason: outside, joint: None, value: margin };
        tally.flag(v, (m.gait.min_margin - margin) / w.height);
    }
    (tally.first, tally.excess)
}

/// Joint limits, then joint speeds against the memory particles.
fn joint_constraints(m: &Model, t: &Task, pose: &Pose, tally: &mut Tally) {
    joint_limits(m, pose, tally);
    let step = m.gait.max_joint_step();
    for id in JointId::ALL {
        let (q, q0) = (pose.joint(id), t.memory.joint(id));
        for d in 0..2 {
            let out = (q[d] - q0[d]).abs() - step;
            if out > 1e-12 {
                tally.flag(Violation { reason: VetoReason::JointSpeed, joint: Some(id), value: q[d] - q0[d] }, out);
            }
        }
    }
}

fn joint_limits(m: &Model, pose: &Pose, tally: &mut Tally) {
    for id in JointId::ALL {
        let lim = m.walker.limits.of(id.joint);
        let q = pose.joint(id);
        for d in 0..2 {
            let [lo, hi] = lim[d];
            let out = (lo - q[d]).max(q[d] - hi);
            if out > 1e-12 {
                tally.flag(Violation { reason: VetoReason::JointLimit, joint: Some(id), value: q[d] }, out);
            }
        }
    }
}

/// Why a planned walk cannot be walked: the first of its postures that the COM particle, which
/// commits exactly these postures, would veto.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum PlanBreach {
    /// A joint outside its limit.
    Limit {
        /// The planned frame.
        frame: usize,
        /// The joint.
        joint: JointId,
        /// Its degree of freedom: 0 pitch, 1 roll.
        dof: usize,
        /// The angle the plan needs, rad.
        value: f64,
    },
    /// A joint turning faster than `max_joint_speed` from the frame before.
    Speed {
        /// The planned frame.
        frame: usize,
        /// The joint.
        joint: JointId,
        /// Its degree of freedom: 0 pitch, 1 roll.
        dof: usize,
        /// The speed the plan needs, rad/s.
        value: f64,
        /// The least limit that would hold every frame of the plan, rad/s: its fastest joint's
        /// speed with [`PLAN_GUARD_RAD`]'s margin.
        needed: f64,
    },
    /// A joint accelerating faster than `max_joint_accel` over this frame and the two before.
    Accel {
        /// The planned frame.
        frame: usize,
        /// The joint.
        joint: JointId,
        /// Its degree of freedom: 0 pitch, 1 roll.
        dof: usize,
        /// The acceleration the plan needs, rad/s².
        value: f64,
        /// The least limit that would hold every frame of the plan, rad/s²: its fastest joint's
        /// acceleration with [`PLAN_GUARD_RAD`]'s margin.
        needed: f64,
    },
    /// The COM's velocity jumping by more than `max_com_accel · dt` at a change of phase: the
    /// horizontal second difference of the COM over this frame, the one before and the one after,
    /// over `dt` (GAIT.md invariant 10, as `iziman check` measures it).
    ComJump {
        /// The planned frame, the first of its phase.
        frame: usize,
        /// The jump, m/s.
        jump: f64,
    },
    /// A posture the walker cannot take as planned: its chain not closing on the planned feet
    /// (eq. 10's residual over 1e-9 m), a sole below the ground, the feet crossing, or a value that
    /// is not a number.
    Posture {
        /// The planned frame.
        frame: usize,
        /// Which: [`VetoReason::KinematicInconsistency`], [`VetoReason::GroundPenetration`],
        /// [`VetoReason::FeetCrossing`] or [`VetoReason::NonFinite`].
        reason: VetoReason,
        /// The residual, the lowest sole point's height or the feet's gap, m (NaN for a value
        /// that is not a number).
        value: f64,
    },
    /// The contract's ZMP less than `min_margin` inside the frame's support polygon (this frame's,
    /// or the frame before's with this frame's COM, as [`evaluate`] judges them).
    Zmp {
        /// The planned frame.
        frame: usize,
        /// The smaller of the two margins, m.
        margin: f64,
    },
}

/// How far inside the joint speed and acceleration limits [`plan_breach`] keeps the plan, rad (a
/// joint's change over one frame, and its second difference). The committed postures are the
/// plan's own only to the projection's tolerance (about 1e-12 m), so a plan exactly at a limit
/// could be vetoed at it; 1e-9 rad a frame is 1e-7 rad/s at the default `dt`.
pub const PLAN_GUARD_RAD: f64 = 1e-9;

/// How far under `max_com_accel · dt` [`plan_breach`] keeps the COM's velocity jumps, m/s, for the
/// same reason: `iziman check` measures them on the written COM, whose second difference over
/// `dt` differs from the plan's by about 1e-9 m/s.
pub const PLAN_GUARD_M_S: f64 = 1e-7;

/// The first posture of the planned walk that the COM particle would veto (its chain not
/// closing, a joint limit, a joint's speed or acceleration, a sole under the ground, the feet
/// crossing, or its ZMP too close to the support's edge), or whose COM jumps
/// in velocity at a change of phase by more than the gait allows ([`PlanBreach`]), judged as the
/// agent judges the committed postures (each against the two committed before it; the first
/// against the stance it starts from, itself) and as `iziman check` judges the jump: validation
/// refuses such a walk before it starts, since it would stop there or break the contract.
pub fn plan_breach(m: &Model) -> Option<PlanBreach> {
    plan_verdict(m).breach
}

/// What validation learns of a planned walk in one pass over its postures: its first
/// [`PlanBreach`], and its fastest joint.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PlanVerdict {
    /// The first planned posture that could not be committed ([`plan_breach`]).
    pub breach: Option<PlanBreach>,
    /// The largest change of any joint angle from one planned frame to the next, rad: over the
    /// whole plan without a breach or with a joint's speed or acceleration breached, else over the
    /// frames before the breach; 0 for a rule that plans nothing.
    pub fastest_step: f64,
}

/// [`plan_breach`], with the plan's fastest joint step ([`PlanVerdict`]).
pub fn plan_verdict(m: &Model) -> PlanVerdict {
    let breach = |b: PlanBreach, fastest_step: f64| PlanVerdict { breach: Some(b), fastest_step };
    let Ok(plan) = m.plan.as_ref() else { return PlanVerdict::default() };
    let ComRule::Planned { gravity } = m.rule else { return PlanVerdict::default() };
    let mut fastest = 0.0f64;
    let w = &m.walker;
    let mut history = [Vec3::zeros(); 2];
    let mut before: Option<[Pose; 2]> = None;
    let dt = m.gait.dt;
    for (k, (pose, body, residual)) in plan_postures(w, plan).enumerate() {
        // In the order the COM particle judges them: the chain, the limits, the speeds, then the
        // ground and the feet.
        if !finite(&pose, &body) {
            return breach(PlanBreach::Posture { frame: k, reason: VetoReason::NonFinite, value: f64::NAN }, fastest);
        }
        let mut tally = Tally::default();
        closure(w, residual, &mut tally);
        if let Some(Violation { reason, value, .. }) = tally.first {
            return breach(PlanBreach::Posture { frame: k, reason, value }, fastest);
        }
        joint_limits(m, &pose, &mut tally);
        if let Some(Violation { joint: Some(id), value, .. }) = tally.first {
            let dof = usize::from(pose.joint(id)[0] != value);
            return breach(PlanBreach::Limit { frame: k, joint: id, dof, value }, fastest);
        }
        let [q1, q2] = before.unwrap_or([pose, pose]);
        for id in JointId::ALL {
            let (q, a, b) = (pose.joint(id), q1.joint(id), q2.joint(id));
            for dof in 0..2 {
                // The comparisons of `joint_constraints` and `accelerations`, kept a guard inside.
                fastest = fastest.max((q[dof] - a[dof]).abs());
                if (q[dof] - a[dof]).abs() - m.gait.max_joint_step() > -PLAN_GUARD_RAD {
                    let [step, _] = plan_joint_peaks(w, plan);
                    let needed = (step + PLAN_GUARD_RAD) / dt;
                    let value = (q[dof] - a[dof]) / dt;
                    return breach(PlanBreach::Speed { frame: k, joint: id, dof, value, needed }, step);
                }
                let second = q[dof] - 2.0 * a[dof] + b[dof];
                if second.abs() - m.gait.max_joint_step2() > -PLAN_GUARD_RAD {
                    let [step, peak] = plan_joint_peaks(w, plan);
                    let needed = (peak + PLAN_GUARD_RAD) / (dt * dt);
                    return breach(
                        PlanBreach::Accel { frame: k, joint: id, dof, value: second / (dt * dt), needed },
                        step,
                    );
                }
            }
        }
        ground(w, &body, &mut tally);
        feet(w, &body, &mut tally);
        if let Some(Violation { reason, value, .. }) = tally.first {
            return breach(PlanBreach::Posture { frame: k, reason, value }, fastest);
        }
        let pf = &plan.frames[k];
        let com = centre_of_mass(w, &body);
        if k >= 2 && plan.frames[k - 1].phase != plan.frames[k - 2].phase {
            let d = (com - 2.0 * history[0] + history[1]) / dt;
            let jump = (d.x * d.x + d.y * d.y).sqrt();
            if jump > m.gait.max_com_accel * dt - PLAN_GUARD_M_S {
                return breach(PlanBreach::ComJump { frame: k - 1, jump }, fastest);
            }
        }
        let (poly, _) = support_of(w, pf.phase, pf.root, &body);
        let (now, stop) = planned_margins(&poly, plan, k as u32, &com, &history, gravity, dt);
        let margin = now.min(stop);
        if margin < m.gait.min_margin {
            return breach(PlanBreach::Zmp { frame: k, margin }, fastest);
        }
        history = [com, history[0]];
        before = Some([pose, q1]);
    }
    PlanVerdict { breach: None, fastest_step: fastest }
}

/// The plan's largest joint step and second difference over all its frames, joints and degrees
/// of freedom, rad, taken as [`plan_breach`] takes them (the first frame from itself).
fn plan_joint_peaks(w: &Walker, plan: &Plan) -> [f64; 2] {
    let mut peaks = [0.0f64; 2];
    let mut before: Option<[Pose; 2]> = None;
    for (pose, _, _) in plan_postures(w, plan) {
        let [q1, q2] = before.unwrap_or([pose, pose]);
        for id in JointId::ALL {
            let (q, a, b) = (pose.joint(id), q1.joint(id), q2.joint(id));
            for dof in 0..2 {
                peaks[0] = peaks[0].max((q[dof] - a[dof]).abs());
                peaks[1] = peaks[1].max((q[dof] - 2.0 * a[dof] + b[dof]).abs());
            }
        }
        before = Some([pose, q1]);
    }
    peaks
}

/// The support polygon of a completed body under a task, and the root sole's alone.
pub fn support(w: &Walker, t: &Task, body: &Body) -> (Polygon, Polygon) {
    support_of(w, t.phase, t.root, body)
}

/// [`support`] of a body in this phase with this root leg.
fn support_of(w: &Walker, phase: Phase, root: Side, body: &Body) -> (Polygon, Polygon) {
    let fb = w.foot_breadth;
    let r = &body.legs[root.index()];
    let root_sole = contact_corners(&r.heel, &r.toe, fb);
    let root_poly = support_polygon(&[root_sole]);
    let poly = match phase {
        Phase::Double => {
            let o = &body.legs[root.other().index()];
            support_polygon(&[root_sole, contact_corners(&o.heel, &o.toe, fb)])
        }
        Phase::Single => root_poly,
    };
    (poly, root_poly)
}

/// The initial standing posture: feet side by side under the hips, ankles at `y = ±inter_hip/2`
/// on the line `x = 0`, pelvis above their midpoint at the stance height.
pub fn initial_pose(m: &Model) -> (Pose, [Vec3; 2]) {
    standing(&m.walker, m.stance_height)
}

fn standing(w: &Walker, stance_height: f64) -> (Pose, [Vec3; 2]) {
    let pelvis = Vec3::new(0.0, 0.0, stance_height);
    let mut pose = Pose::default();
    let mut ankles = [Vec3::zeros(); 2];
    for side in Side::BOTH {
        let ankle = Vec3::new(0.0, side.sign() * 0.5 * w.inter_hip, w.ankle_height);
        let (a, _) = leg_inverse(w, side, pelvis + hip_offset(w, side), ankle);
        pose.set_leg(side, a);
        ankles[side.index()] = ankle;
    }
    (pose, ankles)
}

/// Centre of a planted sole whose ankle is at `ankle`.
pub fn sole_centre(w: &Walker, ankle: &Vec3) -> Vec3 {
    Vec3::new(ankle.x + w.ankle_to_sole_centre(), ankle.y, 0.0)
}

/// Centroid of the hull of two planted soles.
pub fn double_centre(w: &Walker, a: &Vec3, b: &Vec3) -> Vec3 {
    let (ha, ta) = flat_foot(w, *a);
    let (hb, tb) = flat_foot(w, *b);
    let p = support_polygon(&[sole_corners(&ha, &ta, w.foot_breadth), sole_corners(&hb, &tb, w.foot_breadth)]);
    let c = p.centroid();
    Vec3::new(c[0], c[1], 0.0)
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    proptest! {
        /// Whatever the hip's roll, a pitched sole's leading end of the roll (its toe edge's
        /// centre pitched down, its heel edge's pitched up) is where the plan's ankle puts it with
        /// a pure pitch, the sole pitched by `pitch` along its length, and the leg reaches it.
        #[test]
        fn a_pitched_sole_keeps_its_leading_end_whatever_the_hip_roll(
            pitch in prop_oneof![-0.9f64..-0.01, 0.01f64..0.6],
            out in -0.08f64..0.08,
            ahead in -0.1f64..0.2,
            right in any::<bool>(),
        ) {
            let w = crate::config::parse("[walker]\nheight_m = 1.75\nmass_kg = 70\n", "t").unwrap().walker;
            let side = if right { Side::Right } else { Side::Left };
            let hip = Vec3::new(0.0, side.sign() * 0.5 * w.inter_hip, 0.82);
            let ankle = crate::model::plan::rolled_ankle(&w, Vec3::new(ahead, hip.y + side.sign() * out, w.ankle_height), pitch);
            let (a, residual) = pitched_leg(&w, side, hip, ankle, pitch);
            prop_assert!(residual < 1e-12, "residual {residual}");
            let p = leg_forward(&w, side, hip, &a);
            let along = if pitch > 0.0 { w.ankle_to_heel() } else { w.ankle_to_toe() };
            let pivot = ankle + m_sg(pitch) * Vec3::new(along, 0.0, -w.ankle_height);
            let end = if pitch > 0.0 { p.heel } else { p.toe };
            prop_assert!((end - pivot).norm() < 1e-9, "missed by {:e}: {:?}", (end - pivot).norm(), a);
            let sole = (p.toe - p.heel) / w.foot_length;
            prop_assert!((sole.z.asin() - pitch).abs() < 0.03 * pitch.abs(), "sole {sole}, pitch {pitch}");
        }
    }

    /// A candidate is finite only if every angle and every point is: one non-finite value
    /// anywhere, whichever, makes it not.
    #[test]
    fn one_non_finite_value_anywhere_is_found() {
        let w = crate::config::parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n", "t").unwrap().walker;
        let (pose, _) = standing(&w, 0.9 * w.leg_length);
        let body = body_from_pelvis(&w, Vec3::new(0.0, 0.0, 0.3), &pose);
        assert!(finite(&pose, &body));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for j in 0..6 {
                for a in 0..2 {
                    let mut p = pose;
                    p.q[j][a] = bad;
                    assert!(!finite(&p, &body), "angle {j} {a} = {bad}");
                }
            }
            for k in 0..12 * 3 {
                let mut b = body;
                let (point, c) = (k / 3, k % 3);
                let v = match point {
                    0 => &mut b.pelvis,
                    1 => &mut b.neck,
                    n => {
                        let l = &mut b.legs[(n - 2) / 5];
                        [&mut l.hip, &mut l.knee, &mut l.ankle, &mut l.heel, &mut l.toe]
                            .into_iter()
                            .nth((n - 2) % 5)
                            .unwrap()
                    }
                };
                v[c] = bad;
                assert!(!finite(&pose, &b), "point {point} axis {c} = {bad}");
            }
        }
    }
}
