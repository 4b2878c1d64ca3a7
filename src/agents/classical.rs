//! The `classical` controller: the paper's baseline, a classical kinematics gait generator. It
//! plans, from the committed pose alone, where the pelvis and the swing ankle go next and solves
//! both legs by inverse kinematics (flat feet, level pelvis):
//! - double support (shift, centre): the pelvis moves so that the COM goes straight to the task's
//!   target, at a bounded speed;
//! - single support (swing): the swing ankle follows a planned path from its lift-off point to
//!   its landing point — a straight line on the ground, a half sine of the clearance in height,
//!   in equal steps — while the pelvis keeps the COM over the centre of the support sole.
//!
//! A planned move whose joints would exceed the joint speed limit is shortened (halved until it
//! fits); one a leg cannot reach is not commanded (the joint swarms take that frame). The
//! controller keeps no state: every request carries the committed pose, so it works from
//! whatever pose was committed, its own or another controller's.

use crate::agents::AgentError;
use crate::agents::controller::{Commands, Controller, Request};
use crate::model::coords::coords;
use crate::model::gait::{Goal, Phase};
use crate::model::joint::{JointMask, Pose, Side, Vec3};
use crate::model::kinematics::{hip_offset, leg_inverse};
use crate::model::objective::{Model, Task, evaluate, sole_centre};

/// Fraction of the joint speed limit a planned move may use.
const SPEED_SHARE: f64 = 0.8;
/// How far a leg may miss its planned ankle, m (eq. 10's residual, as the stability agent allows).
const REACH_TOLERANCE: f64 = 1e-9;
/// Fraction of the COM error the pelvis corrects in one frame.
const COM_GAIN: f64 = 1.0;

/// The classical kinematics gait generator.
#[derive(Debug, Clone)]
pub struct Classical {
    model: Model,
}

impl Classical {
    /// A classical controller for this model.
    pub fn new(model: Model) -> Self {
        Self { model }
    }

    /// The pose that puts the pelvis at `pelvis` and the ankles at `ankles` (IK of both legs),
    /// with the largest IK miss.
    fn solve(&self, pelvis: Vec3, ankles: [Vec3; 2]) -> (Pose, f64) {
        let w = &self.model.walker;
        let mut pose = Pose::default();
        let mut miss: f64 = 0.0;
        for side in Side::BOTH {
            let (a, r) = leg_inverse(w, side, pelvis + hip_offset(w, side), ankles[side.index()]);
            pose.set_leg(side, a);
            miss = miss.max(r);
        }
        (pose, miss)
    }

    fn largest_step(from: &Pose, to: &Pose) -> f64 {
        from.q.iter().flatten().zip(to.q.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    }

    /// The next pose of the plan for this task, `None` when a leg cannot reach where the plan
    /// puts its ankle.
    pub fn plan(&self, task: &Task) -> Option<Pose> {
        let m = &self.model;
        let w = &m.walker;
        let now = evaluate(m, task, &coords(w, &task.memory));
        let pelvis0 = now.body.pelvis;
        let com = now.com;
        let root = task.root;
        let swing = root.other();
        let mut ankles = [Vec3::zeros(); 2];
        ankles[root.index()] = task.root_ankle;
        let swing_now = now.body.legs[swing.index()].ankle;
        ankles[swing.index()] = if task.phase == Phase::Double { task.other_ankle } else { swing_now };
        let limit = SPEED_SHARE * m.gait.max_joint_step();
        let leg = w.thigh + w.shank;

        // Where the COM should go, and where the swing ankle goes next on its path.
        let (com_goal, swing_goal) = match (task.phase, task.goal) {
            (Phase::Single, Goal::Swing) => {
                let (start, end) = (task.other_ankle, task.target);
                let span = Vec3::new(end.x - start.x, end.y - start.y, 0.0);
                let length = span.norm();
                let done = if length > 1e-9 {
                    ((swing_now - start).dot(&span) / (length * length)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                // Equal steps along the path, each a share of what the leg can move in a frame.
                let du = if length > 1e-9 { (0.35 * limit * leg / length).min(1.0) } else { 1.0 };
                let u = (done + du).min(1.0);
                let lift = w.ankle_height + m.gait.clearance * (std::f64::consts::PI * u).sin();
                let next =
                    Vec3::new(start.x + u * span.x, start.y + u * span.y, if u >= 1.0 { w.ankle_height } else { lift });
                (sole_centre(w, &task.root_ankle), Some(next))
            }
            _ => (task.target, None),
        };
        let err = Vec3::new(com_goal.x - com.x, com_goal.y - com.y, m.stance_height - pelvis0.z);
        let max_pelvis = 0.35 * limit * leg;
        let mut d = Vec3::new(COM_GAIN * err.x, COM_GAIN * err.y, err.z);
        if d.norm() > max_pelvis {
            d *= max_pelvis / d.norm();
        }
        // Shorten the move until every joint stays within its speed limit.
        let mut best = (task.memory, 0.0);
        let mut f = 1.0;
        for _ in 0..8 {
            let mut a = ankles;
            if let Some(g) = swing_goal {
                a[swing.index()] = swing_now + (g - swing_now) * f;
            }
            let (pose, miss) = self.solve(pelvis0 + d * f, a);
            best = (pose, miss);
            if Self::largest_step(&task.memory, &pose) <= limit {
                break;
            }
            f *= 0.5;
        }
        // A leg that does not reach its planned ankle (a path or a pelvis out of its reach) gives
        // no plan: the same unreachable move would be commanded again in every frame.
        (best.1 <= REACH_TOLERANCE).then_some(best.0)
    }
}

impl Controller for Classical {
    fn command(&mut self, req: &Request) -> Result<Commands, AgentError> {
        // Without a plan it commands nothing: the joint swarms take the frame.
        let Some(pose) = self.plan(&req.task) else { return Ok(Commands::none()) };
        let c = coords(&self.model.walker, &pose);
        // Only the joints searched in this frame: the others follow from the chain's closure.
        Ok(Commands::from_coords(JointMask(req.claims.0 & req.active.0), &c))
    }
}
