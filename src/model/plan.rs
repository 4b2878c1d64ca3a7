//! The walk planned ahead (the dynamic stability rule): footsteps, phase timing, the zero-moment
//! point the walk must keep, the COM path that keeps it, and the swing foot's path. The COM
//! particle (the stability agent) and the coordinator have the same plan (built from the model,
//! or in a multi-process run handed by the launcher: `config::run::Handover`), so every frame of
//! the walk is known before the first is searched.
//!
//! The COM path is the exact solution of the cart-table model on the walk's own frames: with
//! `α = z_c / (g·dt²)`, the ZMP of interior frame `k` by the central difference is
//! `p_k = c_k − α (c_{k+1} − 2 c_k + c_{k−1})`; given the reference ZMP `p_k` of every frame and
//! the walker at rest at both ends (`c_0` and `c_{N−1}` given), that is a symmetric, strictly
//! diagonally dominant tridiagonal system, solved by the Thomas algorithm. It is preview control
//! (Kajita et al. 2003) over the whole walk with an exact tracking weight: the COM starts to move
//! before the ZMP does, and the ZMP of every interior frame equals its reference.

use crate::model::gait::{FirstSwing, GaitParams, Goal, Phase};
use crate::model::joint::{Side, Vec3};
use crate::model::kinematics::m_sg;
use crate::model::normative::Normative;
use crate::model::walker::Walker;

/// Rest before the first step and after the last, in time constants `√(z_c/g)` of the cart-table
/// model: the COM starts and ends at rest to within e⁻⁴ (2 %) of its walking speed.
pub const REST_TIME_CONSTANTS: f64 = 4.0;

/// Frames of each part of the walk, derived from the gait's times and frame period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Timing {
    /// Frames of one single-support phase.
    pub single: usize,
    /// Frames of one double-support phase between steps.
    pub double: usize,
    /// Frames of standing still before the first shift and after the final centring.
    pub rest: usize,
}

impl Timing {
    /// The timing of `gait` for a cart-table model of height `com_z`.
    pub fn of(gait: &GaitParams, com_z: f64) -> Self {
        let (single, double) = Self::phases(gait);
        let tc = (com_z / gait.gravity).sqrt();
        Self { single, double, rest: frames(gait, REST_TIME_CONSTANTS * tc).max(2) }
    }

    /// Frames of one single-support and of one double-support phase: the gait's phase times in
    /// whole frames, as the walk uses them (`summary.json` writes these).
    pub fn phases(gait: &GaitParams) -> (usize, usize) {
        (frames(gait, gait.single_support).max(4), frames(gait, gait.double_support).max(2))
    }
}

/// A time in whole frames of `gait`, at least one.
fn frames(gait: &GaitParams, t: f64) -> usize {
    (t / gait.dt).round().max(1.0) as usize
}

/// One planned frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanFrame {
    /// Single or double support.
    pub phase: Phase,
    /// The phase's task.
    pub goal: Goal,
    /// Step, 1-based (0 for the initial stance and the final centring).
    pub step: u32,
    /// The leg whose planted foot roots the chain: the support leg in single support, the leg the
    /// COM moves onto in double support.
    pub root: Side,
    /// Ankles: both planted in double support; in single support the support foot's and the
    /// swing foot's at lift-off.
    pub feet: [Vec3; 2],
    /// Single support: where the swing ankle is planned in this frame.
    pub swing: Option<Vec3>,
    /// Where each ankle is in this frame: a planted foot's (on its footstep in `feet`, or rolled
    /// about its heel or toe edge) or the swing ankle.
    pub ankles: [Vec3; 2],
    /// Each sole's pitch to the ground, rad, toe up positive: 0 for a flat foot; a planted foot
    /// with a pitch supports on its heel edge (positive) or its toe edge (negative).
    pub pitch: [f64; 2],
    /// The swing foot lands in this frame (the last of a single-support phase).
    pub touchdown: bool,
    /// Where the walk's ZMP should be, m: the support sole's centre, or between the soles.
    pub target: [f64; 2],
    /// The reference of the cart-table ZMP, m: the target, moved against the multi-body ZMP's
    /// offset from the cart-table one so that the two lie about the target.
    pub zmp: [f64; 2],
    /// The planned COM projection, m.
    pub com: [f64; 2],
    /// The planned pelvis height, m: the stance height in frame 0, the walking height (lower
    /// when the footsteps need it) from the end of the first rest to the start of the last.
    pub pelvis_z: f64,
    /// The COM height the cart-table model uses in this frame, m, once known from the frame's
    /// posture (with rolling feet); `None`: the pelvis height plus the standing COM's height
    /// above the pelvis.
    pub table_z: Option<f64>,
}

/// Why a gait cannot be planned (the configuration names the field).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what}")]
pub struct PlanError {
    /// What fails.
    pub what: String,
    /// The walk is too long to plan (rather than out of the legs' reach).
    pub too_long: bool,
}

/// The most frames a planned walk may have (about 80 minutes of walking at 20 ms frames).
pub const MAX_PLAN_FRAMES: u128 = 250_000;

/// The whole walk, frame by frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plan {
    /// Every frame, frame 0 the initial stance.
    pub frames: Vec<PlanFrame>,
    /// Height of the cart-table model (the standing COM), m.
    pub com_z: f64,
    /// Pelvis height the walk keeps, m.
    pub pelvis_z: f64,
    /// The frame counts.
    pub timing: Timing,
    /// With rolling feet: how far inside each frame's support the shifted ZMP references are kept,
    /// m (see [`Plan::shift_references`]).
    pub keep_inside: Option<f64>,
}

/// `0 → 1` with zero slope at both ends (the quintic of minimum jerk).
pub fn smooth(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

/// How far above `gait.clearance` the swing's highest frame aims, m: GAIT.md invariant 11 asks
/// the sole to rise at least the clearance, and aimed at it exactly, the written sole lands a
/// rounding error either side of it.
pub const APEX_GUARD_M: f64 = 1e-6;

/// How much higher a rolling sole's highest frame aims, as a share of the clearance: while its
/// hip is rolled a pitched sole turns (docs/ALGORITHM.md item 21), and its lowest corner sits up
/// to a few tenths of a millimetre below its heel and toe.
pub const ROLLED_APEX_SHARE: f64 = 0.01;

/// The swing sole's height profile: 0 at both ends with zero speed and acceleration, its peak
/// at `s = 4/7`: `s⁴ (1 − s)³`, normalised. The foot leaves the ground slowly and moves forward
/// before it rises, so that a flat foot lifted from behind the hip does not ask the ankle for
/// more dorsiflexion than it has.
pub fn arch(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    const PEAK: f64 = 0.008_393_004_372_570_708; // (4/7)⁴ (3/7)³
    s.powi(4) * (1.0 - s).powi(3) / PEAK
}

/// The share of a flat-footed swing by which the swinging ankle has arrived over its landing
/// point: its forward travel (the quintic [`smooth`]) ends there, and the rest of the swing only
/// lowers it, the last half millimetre or so. A foot that meets the floor a little early (a
/// replay's servos track a fraction of a millimetre low) then lands where it is planned: with
/// the travel ending at the touchdown frame such a foot, still moving forward, bounced at most
/// servo stiffnesses other than the replay's own and landed again 1–3 mm away (docs/PHYSICS.md,
/// "Servo stiffness").
pub const SWING_ARRIVES: f64 = 0.93;

/// Where the ZMP target sits on a supporting sole, ahead of the ankle, in foot lengths: the
/// sole's centre (its heel is 0.25 foot lengths behind the ankle).
pub const ZMP_AHEAD: f64 = 0.08;

/// How far inside the sole's centre line (toward the other foot) the ZMP target sits, in foot
/// breadths.
pub const ZMP_INWARD: f64 = 0.2;

fn sole_centre(w: &Walker, a: &Vec3) -> [f64; 2] {
    [a.x + ZMP_AHEAD * w.foot_length, a.y - a.y.signum() * ZMP_INWARD * w.foot_breadth]
}

fn lerp(a: [f64; 2], b: [f64; 2], s: f64) -> [f64; 2] {
    [a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s]
}

impl Plan {
    /// Plans `gait` for `walker` standing on `ankles` (left, right) with its COM at `com0` and its
    /// pelvis at `stance_height`. `reach` is the farthest the hip may be from a planted ankle.
    pub fn new(
        walker: &Walker,
        gait: &GaitParams,
        ankles: [Vec3; 2],
        com0: Vec3,
        stance_height: f64,
        reach: f64,
    ) -> Result<Self, PlanError> {
        let timing = Timing::of(gait, com0.z);
        // Counted before anything is built: a walk of tiny frames or a crawl is refused, not
        // allocated.
        let (r, s, d, n) = (timing.rest as u128, timing.single as u128, timing.double as u128, gait.steps as u128);
        let total = 2 * r + 2 + n * (s + d) + 3 * d;
        if total > MAX_PLAN_FRAMES {
            return Err(PlanError {
                too_long: true,
                what: format!("the walk would have {total} frames, more than {MAX_PLAN_FRAMES}"),
            });
        }
        let mut frames = Vec::new();
        let mut feet = ankles;
        let first = match gait.first_swing {
            FirstSwing::Left => Side::Left,
            FirstSwing::Right => Side::Right,
        };
        let centre0 = [com0.x, com0.y];
        let still = |feet: [Vec3; 2], root: Side, p: [f64; 2], goal: Goal, step: u32| PlanFrame {
            phase: Phase::Double,
            goal,
            step,
            root,
            feet,
            swing: None,
            ankles: feet,
            pitch: [0.0; 2],
            touchdown: false,
            target: p,
            zmp: p,
            com: p,
            pelvis_z: stance_height,
            table_z: None,
        };
        // Frame 0 and the rest before the first shift.
        for _ in 0..=timing.rest {
            frames.push(still(feet, first.other(), centre0, Goal::Centre, 0));
        }
        let mut swing = first;
        let mut from = centre0;
        let roll = Roll::new(walker, gait);
        // The swing's highest frame: the clearance, a rolling sole's corners included.
        let apex = gait.clearance * (1.0 + if roll.on() { ROLLED_APEX_SHARE } else { 0.0 }) + APEX_GUARD_M;
        // The pitch each foot landed with (its heel edge supports until it rolls flat).
        let mut landed = [0.0f64; 2];
        for step in 1..=gait.steps as u32 {
            let support = swing.other();
            let (front, rear) = (support.index(), swing.index());
            // Double support: the ZMP moves onto the support sole (twice as long before the first
            // step, which starts from standing).
            // With the imitation term the ZMP then rolls along the sole from its heel toward its
            // toe through single support, as a person's centre of pressure does.
            let (to, toward) = roll.single_zmp(walker, &feet[front]);
            let n = if step == 1 { 2 * timing.double } else { timing.double };
            // With the imitation term, and room between the trailing toe and the leading heel,
            // the feet roll (see `Roll`).
            let rolls = roll.on() && step > 1 && roll.gap(walker, &feet[rear], &feet[front]) > 0.0;
            let curve = roll.curve(&timing, rolls);
            for k in 1..=n {
                let s = k as f64 / n as f64;
                let p = if rolls {
                    roll.double_zmp(walker, (&feet[rear], from), (&feet[front], to), s)
                } else {
                    lerp(from, to, smooth(s))
                };
                let mut f = PlanFrame { goal: Goal::Shift, ..still(feet, support, p, Goal::Shift, step) };
                if rolls {
                    f.pitch[front] = landed[front] * (1.0 - smooth(s / ROLL_SPLIT[1]));
                    f.pitch[rear] = curve.at((s - ROLL_SPLIT[0]).max(0.0) * n as f64);
                    f.ankles = [0, 1].map(|i| rolled_ankle(walker, feet[i], f.pitch[i]));
                }
                frames.push(f);
            }
            // Single support: the swing ankle from where it is to its landing point.
            let closing = step == gait.steps as u32 && gait.steps >= 2;
            let ahead = if closing { 0.0 } else { gait.step_length };
            let start = feet[rear];
            let land = Vec3::new(feet[front].x + ahead, start.y, walker.ankle_height);
            let strike = if closing || !roll.on() { 0.0 } else { roll.strike };
            let a1 = rolled_ankle(walker, land, strike);
            let curve = curve.landing(strike);
            for k in 1..=timing.single {
                let s = k as f64 / timing.single as f64;
                let top = apex * arch(s) / max_arch(timing.single);
                let (at, pitch) = if roll.on() {
                    let pitch = curve.at(curve.lift + k as f64);
                    (roll.swing_ankle(walker, s, top, pitch, &start, (&a1, strike)), pitch)
                } else {
                    let x = start.x + (land.x - start.x) * smooth(s / SWING_ARRIVES);
                    (Vec3::new(x, start.y, walker.ankle_height + top), 0.0)
                };
                let at = if k == timing.single { a1 } else { at };
                let mut ankles = feet;
                ankles[rear] = at;
                let mut pitches = [0.0; 2];
                pitches[rear] = if k == timing.single { strike } else { pitch };
                frames.push(PlanFrame {
                    phase: Phase::Single,
                    goal: Goal::Swing,
                    step,
                    root: support,
                    feet,
                    swing: Some(at),
                    ankles,
                    pitch: pitches,
                    touchdown: k == timing.single,
                    target: lerp(to, toward, smooth(s)),
                    zmp: lerp(to, toward, smooth(s)),
                    com: lerp(to, toward, smooth(s)),
                    pelvis_z: stance_height,
                    table_z: None,
                });
            }
            feet[rear] = land;
            landed[rear] = strike;
            from = toward;
            swing = support;
        }
        // The final centring: the ZMP to the middle of both soles, then rest there.
        let last = swing;
        let mid = {
            let (a, b) = (sole_centre(walker, &feet[0]), sole_centre(walker, &feet[1]));
            [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]
        };
        let n = 2 * timing.double;
        for k in 1..=n + timing.rest {
            let p = lerp(from, mid, smooth(k as f64 / n as f64));
            frames.push(still(feet, last, p, Goal::Centre, 0));
        }
        // The COM at the stance height, the heights the legs allow along that path, and the COM
        // again at those heights.
        let above = com0.z - stance_height;
        solve_com(&mut frames, above, gait.gravity, gait.dt);
        let pelvis_z = pelvis_heights(&mut frames, walker, stance_height, reach, com0, (timing, roll.on()))?;
        solve_com(&mut frames, above, gait.gravity, gait.dt);
        let keep_inside = roll.on().then_some(gait.min_margin + KEEP_INSIDE_EXTRA);
        Ok(Self { frames, com_z: com0.z, pelvis_z, timing, keep_inside })
    }

    /// Moves every frame's cart-table ZMP reference to `target − share · offset` and solves the COM
    /// path again (the pelvis heights stay). With rolling feet, whose heel and toe edges leave the
    /// ZMP little room, a reference is moved only as far toward that point as keeps it
    /// `keep_inside` within the frame's support and the next frame's (a frame's ZMP is judged in
    /// both: bisection on the segment from the target).
    /// `heights`, when given, are the COM heights of the frames' postures: the cart-table model
    /// then uses them (the ZMP of the written COM path is computed with the written COM's height).
    pub fn shift_references(
        &mut self,
        w: &Walker,
        offsets: &[[f64; 2]],
        heights: Option<&[f64]>,
        share: f64,
        gravity: f64,
        dt: f64,
    ) {
        if let Some(h) = heights {
            for (f, z) in self.frames.iter_mut().zip(h) {
                f.table_z = Some(*z);
            }
        }
        let keep = self.keep_inside;
        let polys: Vec<_> = match keep {
            Some(_) => self.frames.iter().map(|f| frame_support(w, f)).collect(),
            None => Vec::new(),
        };
        let n = self.frames.len();
        for (k, (f, o)) in self.frames.iter_mut().zip(offsets).enumerate() {
            let shifted = [f.target[0] - share * o[0], f.target[1] - share * o[1]];
            f.zmp = match keep {
                None => shifted,
                Some(m) => {
                    let (a, b) = (&polys[k], &polys[(k + 1).min(n - 1)]);
                    let margin = |p: [f64; 2]| a.margin(p).min(b.margin(p));
                    if margin(shifted) >= m || margin(f.target) < m {
                        shifted
                    } else {
                        let (mut lo, mut hi) = (0.0, 1.0);
                        for _ in 0..40 {
                            let mid = 0.5 * (lo + hi);
                            if margin(lerp(f.target, shifted, mid)) >= m { lo = mid } else { hi = mid }
                        }
                        lerp(f.target, shifted, lo)
                    }
                }
            };
        }
        let above = self.com_z - self.frames[0].pelvis_z;
        solve_com(&mut self.frames, above, gravity, dt);
    }

    /// The planned frame `n` (the last one past the end: the walker stands).
    pub fn frame(&self, n: u32) -> &PlanFrame {
        &self.frames[(n as usize).min(self.frames.len() - 1)]
    }
}

/// How much farther than `min_margin` inside the support a shifted ZMP reference is kept, m: room
/// for the difference between the plan's feet (pitched purely about `y`) and the projected ones,
/// and between the cart-table heights (the last pass's postures) and the committed COM's.
pub const KEEP_INSIDE_EXTRA: f64 = 1e-3;

/// The support polygon of a plan frame: the planted soles (both in double support, the root's in
/// single support), each whole when flat and its heel or toe edge when pitched.
pub fn frame_support(w: &Walker, f: &PlanFrame) -> crate::model::polygon::Polygon {
    use crate::model::polygon::{contact_corners, support_polygon};
    let sole = |i: usize| {
        let (a, p) = (f.ankles[i], f.pitch[i]);
        let point = |along: f64| {
            let q = a + m_sg(p) * Vec3::new(along, 0.0, -w.ankle_height);
            // The pivot of a pitched foot is on the ground by construction.
            Vec3::new(q.x, q.y, if q.z.abs() < 1e-9 { 0.0 } else { q.z })
        };
        contact_corners(&point(w.ankle_to_heel()), &point(w.ankle_to_toe()), w.foot_breadth)
    };
    let r = f.root.index();
    match f.phase {
        Phase::Double => support_polygon(&[sole(r), sole(1 - r)]),
        Phase::Single => support_polygon(&[sole(r)]),
    }
}

/// Where the ankle of a foot whose flat footstep puts its ankle at `flat` is when the sole pitches
/// by `pitch` (rad, toe up positive) about its heel edge (`pitch > 0`) or its toe edge
/// (`pitch < 0`); `flat` itself for a flat foot.
pub fn rolled_ankle(w: &Walker, flat: Vec3, pitch: f64) -> Vec3 {
    if pitch == 0.0 {
        return flat;
    }
    let along = if pitch > 0.0 { w.ankle_to_heel() } else { w.ankle_to_toe() };
    let pivot = flat + Vec3::new(along, 0.0, -w.ankle_height);
    pivot + m_sg(pitch) * Vec3::new(-along, 0.0, w.ankle_height)
}

/// Where in the normative cycle the foot leaves the ground, percent.
pub const TOE_OFF_PERCENT: f64 = 60.0;

/// Where the ZMP reference ends a single support with rolling feet, ahead of the ankle, in foot
/// lengths (the sole's toe is 0.75 foot lengths ahead): far enough for a person's forward roll,
/// short of what would ask the stance ankle for more dorsiflexion than it has.
pub const ZMP_ROLL_END: f64 = 0.35;

/// How much farther than `min_margin` inside a rolling foot's edge the ZMP reference stays while
/// that edge supports, in foot lengths: room for the multi-body correction's shift of the
/// reference (docs/ALGORITHM.md item 19).
pub const ROLL_MARGIN: f64 = 0.15;

/// The imitation term of the plan (docs/ALGORITHM.md item 19): with weight `w` > 0 the feet roll
/// over heel and toe in double support and the swing foot pitches as the normative foot does.
struct Roll {
    w: f64,
    /// The sole's pitch at heel strike, rad (positive).
    strike: f64,
    /// The sole's steepest pitch, toe down, early in the swing, rad (negative): `gait.toe_off_share`
    /// of the normative one (a rigid sole pivots about its toe tip, where a person's foot bends
    /// at the toes; the whole pitch asks more of the support, docs/HUMAN.md).
    toe_off: f64,
    /// Where in the swing the sole is steepest, as a share of the swing (`gait.steepest_in_swing`).
    steepest: f64,
    /// How far inside a supporting edge the ZMP reference must be, m.
    margin: f64,
}

impl Roll {
    fn new(walker: &Walker, gait: &GaitParams) -> Self {
        let n = Normative::builtin();
        let w = gait.imitation;
        Self {
            w,
            strike: w * n.foot_pitch(0.0),
            toe_off: w
                * gait.toe_off_share
                * (0..=15).map(|p| n.foot_pitch(TOE_OFF_PERCENT + p as f64)).fold(0.0, f64::min),
            steepest: gait.steepest_in_swing,
            margin: gait.min_margin + ROLL_MARGIN * walker.foot_length,
        }
    }

    fn on(&self) -> bool {
        self.w > 0.0
    }

    /// Where the ZMP reference is on the support sole of `foot` when single support starts and
    /// when it ends: the sole's centre throughout for the plain gait; with the imitation term from
    /// the margin inside the heel edge toward [`ZMP_ROLL_END`], by the weight.
    fn single_zmp(&self, w: &Walker, foot: &Vec3) -> ([f64; 2], [f64; 2]) {
        let c = sole_centre(w, foot);
        if !self.on() {
            return (c, c);
        }
        let heel = foot.x + w.ankle_to_heel() + self.margin;
        let toe = foot.x + ZMP_ROLL_END * w.foot_length;
        ([c[0] + self.w * (heel - c[0]), c[1]], [c[0] + self.w * (toe - c[0]), c[1]])
    }

    /// How far apart, with the margins, the trailing foot's toe edge and the leading foot's heel
    /// edge are, m: the ZMP crosses that gap while both feet roll.
    fn gap(&self, w: &Walker, rear: &Vec3, front: &Vec3) -> f64 {
        (front.x + w.ankle_to_heel() - self.margin) - (rear.x + w.ankle_to_toe() + self.margin)
    }

    /// The ZMP reference at `s` of a double support in which the feet roll, from `from` on the
    /// trailing sole to `to` on the leading one, in three parts of minimum jerk: over the
    /// trailing toe edge (to the margin past it, the trailing foot flat), across the gap along the
    /// middle of the strip between the two edges (both feet on their edges), onto the leading
    /// sole (past its heel edge, the leading foot flat).
    fn double_zmp(
        &self,
        w: &Walker,
        (rear, from): (&Vec3, [f64; 2]),
        (front, to): (&Vec3, [f64; 2]),
        s: f64,
    ) -> [f64; 2] {
        // On the line from the middle of the trailing toe edge to the middle of the leading heel
        // edge: the middle of the strip the two edges span.
        let (xt, xh) = (rear.x + w.ankle_to_toe(), front.x + w.ankle_to_heel());
        let on_line = |x: f64| [x, rear.y + (front.y - rear.y) * (x - xt) / (xh - xt)];
        let (toe, heel) = (on_line(xt + self.margin), on_line(xh - self.margin));
        let [a, b] = ROLL_SPLIT;
        if s <= a {
            lerp(from, toe, smooth(s / a))
        } else if s <= b {
            lerp(toe, heel, smooth((s - a) / (b - a)))
        } else {
            lerp(heel, to, smooth((s - b) / (1.0 - b)))
        }
    }

    /// The trailing foot's pitch from the moment it may roll to its next heel strike.
    fn curve(&self, t: &Timing, rolls: bool) -> Curve {
        // Frames from the start of the roll to lift-off, and to the steepest pitch.
        let lift = if rolls { (1.0 - ROLL_SPLIT[0]) * t.double as f64 } else { 0.0 };
        // The same time to the steepest pitch whether the heel rose in double support or not
        // (the first step lifts a flat foot).
        let steepest = (1.0 - ROLL_SPLIT[0]) * t.double as f64 + self.steepest * t.single as f64;
        // A foot lifted flat (the first step, from standing) pitches half as steeply: its toe has
        // not pushed off.
        let toe = if rolls { self.toe_off } else { 0.5 * self.toe_off };
        Curve::new(toe, self.strike, lift, steepest, lift + t.single as f64)
    }

    /// The swing ankle at `s` of the swing for the sole pitch `pitch`, from the trailing foot's
    /// footstep `start` to the heel-strike ankle `land` (rolled by `strike`): the toe moves
    /// forward by the minimum-jerk profile, as high as keeps the sole's lowest point `top` above
    /// the ground.
    fn swing_ankle(
        &self,
        w: &Walker,
        s: f64,
        top: f64,
        pitch: f64,
        start: &Vec3,
        (land, strike): (&Vec3, f64),
    ) -> Vec3 {
        let toe_offset = |p: f64| m_sg(p) * Vec3::new(w.ankle_to_toe(), 0.0, -w.ankle_height);
        let t0 = start + toe_offset(0.0);
        let t1 = land + toe_offset(strike);
        let toe = Vec3::new(
            t0.x + (t1.x - t0.x) * smooth(s),
            t0.y,
            top + w.foot_length * smooth_max0(pitch.sin(), blend_half_width(strike, s)),
        );
        toe - toe_offset(pitch)
    }
}

/// The share of a rolling double support at whose end the ZMP reference is past the trailing toe
/// edge (the trailing heel may rise from then on), and at whose end it reaches the leading heel
/// edge (the leading foot is flat by then). The earlier the trailing heel rises, the more time
/// its knee has to flex before lift-off: at a third, the human-like walk's planned motion needed
/// its centre of pressure outside its support in 110 frames, at a fifth in 95 (the physics
/// replay's `needed_cop_*`, docs/HUMAN.md); a quarter and less than a fifth put the ZMP of the
/// double support's second frame outside.
pub const ROLL_SPLIT: [f64; 2] = [0.2, 2.0 / 3.0];

/// Over which share of the swing, from lift-off, the swing toe's blend opens
/// ([`blend_half_width`]): a quarter (with the sole steepest a quarter in, as it was when this
/// was measured; opening it over less, with the sole steepest earlier, the walk's physics replay
/// drifted twice as far from the plan, docs/HUMAN.md).
pub const BLEND_OPENING: f64 = 0.25;

/// The widest half width of the blend of [`smooth_max0`], dimensionless (the sine of the sole's
/// pitch). The swing sole's pitch passes through zero at about 6° a frame; a narrow blend is a
/// kink in the ankle's height there, an impulse of the swing leg's vertical acceleration that the
/// support cannot carry (the physics replay's `needed_cop_*`: with a blend of 0.001 the worst
/// needed centre of pressure was 5.9 m outside the sole, 0.64 m with this one).
pub const SMOOTH_MAX_HALF_WIDTH: f64 = 0.25;

/// The half width of the swing toe's blend at `s` of a swing landing at `strike` (rad): at most
/// [`SMOOTH_MAX_HALF_WIDTH`], and within nine tenths of the landing pitch's sine, so that the heel
/// is exactly the lowest point when the foot lands; opening from zero at lift-off by the quintic
/// step over the first [`BLEND_OPENING`] of the swing, so that a sole lifted flat (pitch zero,
/// where the blend lies above the plain maximum) leaves the ground with zero speed instead of
/// jumping up by a tenth of the blend in one frame.
pub fn blend_half_width(strike: f64, s: f64) -> f64 {
    SMOOTH_MAX_HALF_WIDTH.min(0.9 * strike.sin().abs()) * smooth(s / BLEND_OPENING)
}

/// `max(0, x)`, blended twice continuously differentiably over `|x| < e` and exact outside it:
/// the swing toe's height over the sole's lowest point (the heel is the lowest point when the toe
/// is up). Its slope is the quintic step [`smooth`], so its second derivative has no jump at
/// either end. `e = 0` is the plain maximum.
pub fn smooth_max0(x: f64, e: f64) -> f64 {
    if x <= -e {
        0.0
    } else if x >= e {
        x
    } else {
        let t = (x + e) / (2.0 * e);
        2.0 * e * t.powi(4) * (t * t - 3.0 * t + 2.5)
    }
}

/// The trailing sole's pitch over time, in frames from the moment its heel may rise: from flat to
/// the steepest toe-down pitch (`toe`) early in the swing, then to the heel-strike pitch at
/// touchdown, at rest at all three (lift-off is at frame `lift`). Each part is a quintic at rest at
/// its ends; at the steepest pitch the two share the curvature `bend` (rad per frame²) that makes
/// the largest pitch acceleration of either as small as it can be, where two minimum-jerk parts
/// would both stop accelerating there and so accelerate harder in between.
#[derive(Debug, Clone, Copy)]
struct Curve {
    toe: f64,
    strike: f64,
    lift: f64,
    steepest: f64,
    end: f64,
    bend: f64,
}

/// `½ s³ (1 − s)²`: zero with zero slope at both ends, zero curvature at 0 and curvature 1 at 1.
fn bend_in(s: f64) -> f64 {
    0.5 * s * s * s * (1.0 - s) * (1.0 - s)
}

/// `½ s² (1 − s)³`: zero with zero slope at both ends, curvature 1 at 0 and zero at 1.
fn bend_out(s: f64) -> f64 {
    0.5 * s * s * (1.0 - s).powi(3)
}

impl Curve {
    fn new(toe: f64, strike: f64, lift: f64, steepest: f64, end: f64) -> Self {
        let mut c = Self { toe, strike, lift, steepest, end, bend: 0.0 };
        c.bend = c.least_bend();
        c
    }

    /// The same curve landing at `strike`.
    fn landing(&self, strike: f64) -> Self {
        Self::new(self.toe, strike, self.lift, self.steepest, self.end)
    }

    /// The largest pitch acceleration of both parts with the curvature `bend` at the steepest
    /// pitch, rad per frame² (sampled at 1/128 of each part).
    fn peak(&self, bend: f64) -> f64 {
        let (t1, t2) = (self.steepest, self.end - self.steepest);
        // Curvatures of the quintic step and of the two bends, over s.
        let step = |s: f64| 60.0 * s - 180.0 * s * s + 120.0 * s * s * s;
        let bin = |s: f64| 3.0 * s - 12.0 * s * s + 10.0 * s * s * s;
        let bout = |s: f64| 1.0 - 9.0 * s + 18.0 * s * s - 10.0 * s * s * s;
        (0..=128)
            .map(|i| {
                let s = i as f64 / 128.0;
                let a = (self.toe * step(s) / (t1 * t1) + bend * bin(s)).abs();
                let b = ((self.strike - self.toe) * step(s) / (t2 * t2) + bend * bout(s)).abs();
                a.max(b)
            })
            .fold(0.0, f64::max)
    }

    /// The curvature at the steepest pitch that makes [`Curve::peak`] least: the peak is the
    /// largest of absolute values of affine functions of it, so convex, and a ternary search
    /// finds it.
    fn least_bend(&self) -> f64 {
        let (t1, t2) = (self.steepest, self.end - self.steepest);
        if t1 <= 0.0 || t2 <= 0.0 {
            return 0.0;
        }
        let (mut lo, mut hi) = (0.0, 12.0 * (self.toe.abs() / (t1 * t1) + (self.strike - self.toe).abs() / (t2 * t2)));
        for _ in 0..100 {
            let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
            if self.peak(a) <= self.peak(b) {
                hi = b;
            } else {
                lo = a;
            }
        }
        0.5 * (lo + hi)
    }

    fn at(&self, frame: f64) -> f64 {
        if frame <= self.steepest {
            let s = (frame / self.steepest).clamp(0.0, 1.0);
            self.toe * smooth(s) + self.bend * self.steepest * self.steepest * bend_in(s)
        } else {
            let t = self.end - self.steepest;
            let s = ((frame - self.steepest) / t).clamp(0.0, 1.0);
            self.toe + (self.strike - self.toe) * smooth(s) + self.bend * t * t * bend_out(s)
        }
    }
}

/// The largest value of [`arch`] at the frames of a swing of `n` frames (1 when the middle is a
/// frame), so that the sole reaches the full clearance at its highest frame.
fn max_arch(n: usize) -> f64 {
    (1..n).map(|k| arch(k as f64 / n as f64)).fold(f64::MIN_POSITIVE, f64::max)
}

/// Fills in every frame's COM: the cart-table model's exact solution for the reference ZMP (see
/// the module doc), with the first and the last frame's COM fixed at their ZMP (at rest). The
/// table's height in each frame is the planned pelvis height plus `above`, the COM's height over
/// the pelvis when standing.
fn solve_com(frames: &mut [PlanFrame], above: f64, gravity: f64, dt: f64) {
    let n = frames.len();
    if n < 3 {
        return;
    }
    let alpha: Vec<f64> =
        frames.iter().map(|f| f.table_z.unwrap_or(f.pelvis_z + above) / (gravity * dt * dt)).collect();
    for axis in 0..2 {
        // Unknowns c_1 … c_{n-2}: −a c_{k−1} + (1 + 2a) c_k − a c_{k+1} = p_k.
        let m = n - 2;
        let mut cp = vec![0.0; m];
        let mut dp = vec![0.0; m];
        for i in 0..m {
            let k = i + 1;
            let a = alpha[k];
            let mut d = frames[k].zmp[axis];
            if k == 1 {
                d += a * frames[0].com[axis];
            }
            if k == n - 2 {
                d += a * frames[n - 1].com[axis];
            }
            let (lower, diag, upper) = (if i == 0 { 0.0 } else { -a }, 1.0 + 2.0 * a, -a);
            let den = diag - lower * if i == 0 { 0.0 } else { cp[i - 1] };
            cp[i] = upper / den;
            dp[i] = (d - lower * if i == 0 { 0.0 } else { dp[i - 1] }) / den;
        }
        // Back substitution; the last unknown's upper neighbour, the fixed end, is already in its
        // right-hand side.
        let mut next = dp[m - 1];
        frames[m].com[axis] = next;
        for i in (0..m - 1).rev() {
            next = dp[i] - cp[i] * next;
            frames[i + 1].com[axis] = next;
        }
    }
}

/// Plans the pelvis height of every frame: the stance height where the legs allow it, lower
/// where a planted or swing ankle would otherwise be out of the hip's reach (with the COM standing in for
/// the pelvis), and smooth: the
/// frame-wise limit is eroded over a window of half a step, then averaged twice over half that
/// window, so the height never exceeds the limit of any frame and changes without jumps. The
/// first and the last frame stand at the stance height. Returns the lowest height.
fn pelvis_heights(
    frames: &mut [PlanFrame],
    w: &Walker,
    stance_height: f64,
    reach: f64,
    com0: Vec3,
    (timing, rolls): (Timing, bool),
) -> Result<f64, PlanError> {
    let (ox, r) = (-com0.x, 0.99 * reach);
    let mut limit = Vec::with_capacity(frames.len());
    for f in frames.iter() {
        let mut z = stance_height;
        for side in Side::BOTH {
            let a = f.ankles[side.index()];
            let hip = [f.com[0] + ox, f.com[1] + side.sign() * 0.5 * w.inter_hip];
            let d2 = (hip[0] - a.x).powi(2) + (hip[1] - a.y).powi(2);
            if d2 >= r * r {
                return Err(PlanError {
                    too_long: false,
                    what: format!(
                        "the hip cannot reach the ankle planned {:.4} m away horizontally (reach {:.4} m)",
                        d2.sqrt(),
                        r
                    ),
                });
            }
            z = z.min(a.z + (r * r - d2).sqrt());
        }
        limit.push(z);
    }
    let n = limit.len();
    // Rolling feet (the imitation term) let the pelvis rise over the stance leg and sink in double
    // support, as a person's does: the window is a double support on either side, not a quarter
    // step. Half as wide, the stance knee extended until the trailing heel rose and then reversed
    // at about 280 rad/s² (the physics replay fell at 5.4 s; with this window it stays upright,
    // docs/HUMAN.md).
    let half = if rolls { timing.double + 1 } else { (timing.single + timing.double) / 4 + 1 };
    let eroded: Vec<f64> = (0..n)
        .map(|k| limit[k.saturating_sub(half)..(k + half + 1).min(n)].iter().copied().fold(f64::MAX, f64::min))
        .collect();
    let mean = |v: &[f64], h: usize| -> Vec<f64> {
        (0..n)
            .map(|k| {
                let (lo, hi) = (k.saturating_sub(h), (k + h + 1).min(n));
                v[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
            })
            .collect()
    };
    let smooth_z = mean(&mean(&eroded, half / 2), half / 2);
    let lowest = smooth_z.iter().copied().fold(f64::MAX, f64::min);
    if lowest < 0.85 * stance_height {
        return Err(PlanError {
            too_long: false,
            what: format!(
                "the legs reach the planned footsteps only with the pelvis at {lowest:.4} m, below 85 % of the stance height {stance_height:.4} m"
            ),
        });
    }
    // At rest at both ends: the first and the last rest blend from and to the stance height.
    let rest = timing.rest;
    for (k, f) in frames.iter_mut().enumerate() {
        let s = smooth(k as f64 / rest as f64).min(smooth((n - 1 - k) as f64 / rest as f64));
        f.pelvis_z = stance_height + (smooth_z[k].min(stance_height) - stance_height) * s;
    }
    Ok(lowest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::objective::{ComRule, Model};
    use crate::model::walker::{ComFractions, JointLimits, LengthFractions, MassFractions};

    fn planned(height: f64) -> (Model, std::sync::Arc<Plan>) {
        let w = Walker::new(
            height,
            1.7,
            LengthFractions::default(),
            MassFractions::default(),
            ComFractions::default(),
            JointLimits {
                hip_pitch: [-30f64.to_radians(), 120f64.to_radians()],
                hip_roll: [-30f64.to_radians(), 45f64.to_radians()],
                knee_pitch: [0.0, 140f64.to_radians()],
                ankle_pitch: [-50f64.to_radians(), 30f64.to_radians()],
                ankle_roll: [-25f64.to_radians(), 25f64.to_radians()],
            },
        );
        let scale = (height / 1.75).sqrt();
        let gait = GaitParams {
            steps: 4,
            step_length: 0.14 * height,
            clearance: 0.025 * height,
            dt: 0.02 * scale,
            min_margin: 0.1 * w.foot_breadth,
            max_joint_speed: (300.0 / scale).to_radians(),
            stance_knee: 30f64.to_radians(),
            first_swing: FirstSwing::Left,
            max_phase_frames: 400,
            max_retries: 3,
            single_support: 0.45 * scale,
            double_support: 0.16 * scale,
            gravity: 9.81,
            max_joint_accel: (8000.0 / (scale * scale)).to_radians(),
            max_com_accel: 4.9,
            max_touchdown_speed: 0.1,
            imitation: 0.0,
            toe_off_share: 0.5,
            steepest_in_swing: 0.25,
            trunk_counter_rotation: false,
        };
        let m = Model::new(w, gait, ComRule::Planned { gravity: 9.81 });
        let plan = m.plan.clone().expect("the gait plans");
        (m, plan)
    }

    #[test]
    fn the_com_path_puts_every_interior_frames_zmp_on_its_reference() {
        let (m, plan) = planned(0.4);
        let (dt, above) = (m.gait.dt, plan.com_z - m.stance_height);
        let f = &plan.frames;
        for k in 1..f.len() - 1 {
            for ax in 0..2 {
                let z = f[k].pelvis_z + above;
                let a = (f[k + 1].com[ax] - 2.0 * f[k].com[ax] + f[k - 1].com[ax]) / (dt * dt);
                let p = f[k].com[ax] - z / 9.81 * a;
                assert!((p - f[k].zmp[ax]).abs() < 1e-9, "frame {k} axis {ax}: {p} vs {}", f[k].zmp[ax]);
            }
        }
    }

    #[test]
    fn the_walk_starts_and_ends_at_rest_on_its_footsteps() {
        let (m, plan) = planned(0.4);
        let f = &plan.frames;
        let v = |k: usize| ((f[k + 1].com[0] - f[k].com[0]).hypot(f[k + 1].com[1] - f[k].com[1])) / m.gait.dt;
        let top = (1..f.len() - 1).map(v).fold(0.0, f64::max);
        assert!(v(0) < 0.03 * top && v(f.len() - 2) < 0.03 * top, "{} {} {top}", v(0), v(f.len() - 2));
        // Every swing lands on the planned footstep, the full steps one step length apart.
        let lands: Vec<_> = f.iter().filter(|p| p.touchdown).map(|p| p.swing.unwrap()).collect();
        assert_eq!(lands.len(), 4);
        for w in lands.windows(2).take(2) {
            assert!(((w[1].x - w[0].x) - m.gait.step_length).abs() < 1e-12);
        }
        assert_eq!(f[0].pelvis_z, m.stance_height);
        assert!(f.iter().all(|p| p.pelvis_z <= m.stance_height + 1e-12 && p.pelvis_z > 0.85 * m.stance_height));
    }

    #[test]
    fn the_swing_sole_reaches_the_clearance_and_lands_softly() {
        let (m, plan) = planned(1.75);
        let w = &m.walker;
        let swings: Vec<&PlanFrame> = plan.frames.iter().filter(|p| p.phase == Phase::Single).collect();
        let top = swings.iter().map(|p| p.swing.unwrap().z - w.ankle_height).fold(0.0, f64::max);
        assert!((top - m.gait.clearance - APEX_GUARD_M).abs() < 1e-12, "{top}");
        for (k, p) in swings.iter().enumerate().filter(|(_, p)| p.touchdown) {
            let before = swings[k - 1].swing.unwrap().z;
            let speed = (before - p.swing.unwrap().z) / m.gait.dt;
            assert!(speed < 0.02 * (9.81 * w.height).sqrt(), "{speed}");
        }
        // Each swing is over its landing point from `SWING_ARRIVES` of the swing on, still
        // lowering the foot (above the ground until its touchdown frame), and short of it before.
        let n = plan.timing.single;
        for swing in swings.chunks(n) {
            let land = swing[n - 1].swing.unwrap();
            for (k, p) in swing.iter().enumerate() {
                let (s, a) = ((k + 1) as f64 / n as f64, p.swing.unwrap());
                if s >= SWING_ARRIVES {
                    assert_eq!((a.x, a.y), (land.x, land.y), "frame {k} of the swing");
                } else {
                    assert!(a.x < land.x - 1e-6, "frame {k} of the swing arrived early");
                }
                if k + 1 < n && s >= 0.6 {
                    assert!(a.z > w.ankle_height && a.z > swing[k + 1].swing.unwrap().z - 1e-15, "{k}");
                }
            }
            // At least the frame before the touchdown already holds the landing point.
            let over = swing.iter().filter(|p| (p.swing.unwrap().x, p.swing.unwrap().y) == (land.x, land.y)).count();
            assert!(over >= 2, "the swing arrives only in its touchdown frame");
        }
    }

    #[test]
    fn times_scale_with_the_root_of_the_height_and_frames_do_not() {
        let (small, a) = planned(0.4);
        let (big, b) = planned(1.75);
        assert_eq!(a.timing, b.timing);
        assert_eq!(a.frames.len(), b.frames.len());
        let r = (small.gait.dt / big.gait.dt).powi(2);
        assert!((r - 0.4 / 1.75).abs() < 1e-12);
    }
}

#[cfg(test)]
mod roll_tests {
    use super::*;

    /// The imitation walk's plan at weight `imitation` (built directly: at weight 0 this timing
    /// is one validation refuses, its plain plan asking the ankle for more than its limit).
    fn plan(imitation: f64) -> (crate::model::objective::Model, std::sync::Arc<Plan>) {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/human.toml"));
        let cfg = crate::config::load(path).unwrap();
        let gait = GaitParams { imitation, ..cfg.gait };
        let rule = crate::model::objective::ComRule::Planned { gravity: cfg.stability.gravity_m_s2 };
        let m = crate::model::objective::Model::new(cfg.walker.clone(), gait, rule);
        let p = m.plan.clone().expect("the imitation gait plans");
        (m, p)
    }

    #[test]
    fn rolling_feet_pivot_on_their_footsteps_edges_and_keep_the_zmp_inside() {
        let (m, p) = plan(1.0);
        let w = &m.walker;
        let (mut heel, mut toe) = (0, 0);
        for (k, f) in p.frames.iter().enumerate() {
            for i in 0..2 {
                let planted = f.phase == Phase::Double || i == f.root.index();
                if f.pitch[i] == 0.0 || !planted {
                    continue;
                }
                // Only in double support, about the heel (after a heel strike) or the toe.
                assert_eq!(f.phase, Phase::Double, "frame {k}");
                let along = if f.pitch[i] > 0.0 { w.ankle_to_heel() } else { w.ankle_to_toe() };
                let pivot = f.ankles[i] + m_sg(f.pitch[i]) * Vec3::new(along, 0.0, -w.ankle_height);
                let on_step = f.feet[i] + Vec3::new(along, 0.0, -w.ankle_height);
                assert!((pivot - on_step).norm() < 1e-12, "frame {k}: {pivot:?} vs {on_step:?}");
                if f.pitch[i] > 0.0 { heel += 1 } else { toe += 1 }
            }
            // The cart-table ZMP reference, which the written COM path reproduces, inside this
            // frame's support and the next's.
            let next = p.frame(k as u32 + 1);
            for poly in [frame_support(w, f), frame_support(w, next)] {
                if k > 0 && k + 1 < p.frames.len() {
                    assert!(poly.margin(f.zmp) >= m.gait.min_margin, "frame {k}: {}", poly.margin(f.zmp));
                }
            }
        }
        assert!(heel > 20 && toe > 20, "{heel} {toe}");
    }

    /// The imitation walk's plan with the trailing sole's push-off set.
    fn pushed(share: f64, steepest: f64) -> std::sync::Arc<Plan> {
        let (m, _) = plan(1.0);
        let gait = GaitParams { toe_off_share: share, steepest_in_swing: steepest, ..m.gait };
        let rule = crate::model::objective::ComRule::Planned { gravity: 9.81 };
        crate::model::objective::Model::new(m.walker.clone(), gait, rule).plan.expect("the imitation gait plans")
    }

    /// The steepest toe-down pitch of the walk's soles, rad, and the first frame reaching it.
    fn steepest(p: &Plan) -> (f64, usize) {
        let lowest = p.frames.iter().flat_map(|f| f.pitch).fold(0.0, f64::min);
        (lowest, p.frames.iter().position(|f| f.pitch.contains(&lowest)).unwrap())
    }

    #[test]
    fn the_push_off_is_as_steep_and_as_early_as_configured() {
        let normative =
            (0..=15).map(|p| Normative::builtin().foot_pitch(TOE_OFF_PERCENT + p as f64)).fold(0.0, f64::min);
        for share in [0.5, 0.75] {
            let (lowest, _) = steepest(&pushed(share, 0.25));
            assert!((lowest / (share * normative) - 1.0).abs() < 0.01, "{share}: {lowest} against {normative}");
        }
        // Earlier in the swing: the first steepest frame comes sooner.
        let (early, late) = (steepest(&pushed(0.75, 0.18)).1, steepest(&pushed(0.75, 0.25)).1);
        assert!(early < late, "{early} {late}");
    }

    #[test]
    fn at_weight_zero_no_foot_rolls() {
        let (_, p) = plan(0.0);
        assert!(p.keep_inside.is_none());
        for f in &p.frames {
            assert_eq!(f.pitch, [0.0; 2]);
            let expected = match f.swing {
                Some(s) => {
                    let mut a = f.feet;
                    a[f.root.other().index()] = s;
                    a
                }
                None => f.feet,
            };
            assert_eq!(f.ankles, expected);
        }
    }

    #[test]
    fn a_rolled_ankle_keeps_its_edge_where_the_flat_sole_had_it() {
        let (m, _) = plan(1.0);
        let w = &m.walker;
        let flat = Vec3::new(0.3, 0.1, w.ankle_height);
        for p in [-0.6, -0.1, 0.1, 0.3] {
            let a = rolled_ankle(w, flat, p);
            assert!((a - flat).norm() > 1e-6);
            let along = if p > 0.0 { w.ankle_to_heel() } else { w.ankle_to_toe() };
            let edge = a + m_sg(p) * Vec3::new(along, 0.0, -w.ankle_height);
            assert!((edge - (flat + Vec3::new(along, 0.0, -w.ankle_height))).norm() < 1e-12);
            // The other end of the sole is off the ground.
            let other = a + m_sg(p) * Vec3::new(w.ankle_to_heel() + w.ankle_to_toe() - along, 0.0, -w.ankle_height);
            assert!(other.z > 1e-3, "{p}: {other:?}");
        }
        assert_eq!(rolled_ankle(w, flat, 0.0), flat);
    }
}

#[cfg(test)]
mod smooth_max_tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The blended maximum never lies below the plain one (the swing toe keeps at least its
        /// clearance), is exact outside the blend, and its slope is the quintic step inside it.
        #[test]
        fn the_blend_is_above_the_maximum_and_exact_outside(x in -1.0f64..1.0, e in 1e-3f64..0.3) {
            let f = smooth_max0(x, e);
            prop_assert!(f >= x.max(0.0) - 1e-15);
            prop_assert!(f <= x.max(0.0) + e);
            if x.abs() >= e {
                prop_assert_eq!(f, x.max(0.0));
            }
            let h = 1e-6;
            let slope = (smooth_max0(x + h, e) - smooth_max0(x - h, e)) / (2.0 * h);
            prop_assert!((slope - smooth((x + e) / (2.0 * e))).abs() < 1e-5, "{} at {}", slope, x);
        }
    }

    proptest! {
        /// The trailing sole's pitch curve rests flat at its start, at its steepest pitch and at
        /// the strike, never goes below its steepest pitch, keeps its curvature across the
        /// steepest pitch (no jump in the pitch acceleration), and accelerates no harder than two
        /// minimum-jerk parts would.
        #[test]
        fn the_pitch_curve_rests_at_its_knots_bends_smoothly_and_accelerates_least(
            toe in -1.3f64..-0.05,
            strike in 0.0f64..0.5,
            steepest in 2.0f64..30.0,
            rest in 4.0f64..50.0,
        ) {
            let c = Curve::new(toe, strike, 0.0, steepest, steepest + rest);
            let h = 1e-4;
            let slope = |t: f64| (c.at(t + h) - c.at(t - h)) / (2.0 * h);
            let curvature = |t: f64| (c.at(t + h) - 2.0 * c.at(t) + c.at(t - h)) / (h * h);
            prop_assert!(c.at(0.0) == 0.0 && c.at(-1.0) == 0.0);
            prop_assert!((c.at(steepest) - toe).abs() < 1e-12);
            prop_assert!((c.at(steepest + rest) - strike).abs() < 1e-12);
            for t in [h, steepest, steepest + rest - h] {
                prop_assert!(slope(t).abs() < 1e-3 * (1.0 + toe.abs()), "slope {} at {}", slope(t), t);
            }
            for i in 0..=200 {
                let t = (steepest + rest) * i as f64 / 200.0;
                prop_assert!(c.at(t) >= toe - 1e-12, "{} below the steepest {} at {}", c.at(t), toe, t);
            }
            // Either side of the steepest pitch the same curvature: the bend.
            let (before, after) = (curvature(steepest - 2.0 * h), curvature(steepest + 2.0 * h));
            prop_assert!((before - c.bend).abs() < 1e-2 * (1.0 + c.bend) && (after - c.bend).abs() < 1e-2 * (1.0 + c.bend),
                "{} {} against {}", before, after, c.bend);
            prop_assert!(c.bend >= 0.0);
            prop_assert!(c.peak(c.bend) <= c.peak(0.0) + 1e-12);
        }
    }

    #[test]
    fn the_shipped_push_off_accelerates_the_sole_less_than_two_minimum_jerk_parts() {
        // `human.toml`'s push-off, about: 0.72 of the normative −71° steepest pitch, a
        // 16° heel strike, the heel rising at a fifth of an 8-frame double support, the sole
        // steepest at 19 % of a 23-frame swing.
        let (toe, strike) = (-0.72 * 71f64.to_radians(), 16f64.to_radians());
        let steepest = 0.8 * 8.0 + 0.19 * 23.0;
        let c = Curve::new(toe, strike, 6.4, steepest, 6.4 + 23.0);
        assert!(c.bend > 0.0);
        // The peak, at the start of the pitch-down, is a little lower; the swing's braking
        // toward the strike (the part that pulls the stance foot's centre of pressure back,
        // docs/HUMAN.md) a fifth lower.
        assert!(c.peak(c.bend) < 0.95 * c.peak(0.0), "{} against {}", c.peak(c.bend), c.peak(0.0));
        let plain = Curve { bend: 0.0, ..c };
        let braking = |c: &Curve| {
            let h = 1e-3;
            (1..400)
                .map(|i| steepest + (c.end - steepest) * i as f64 / 400.0)
                .map(|t| (c.at(t + h) - 2.0 * c.at(t) + c.at(t - h)) / (h * h))
                .fold(0.0, f64::min)
        };
        assert!(braking(&c) > 0.85 * braking(&plain), "{} against {}", braking(&c), braking(&plain));
        // The same curve landing flat (the last step) ends flat, at rest.
        let flat = c.landing(0.0);
        assert!(flat.at(flat.end).abs() < 1e-15 && (flat.at(flat.end - 1e-3) - flat.at(flat.end)).abs() < 1e-9);
    }

    #[test]
    fn the_blend_joins_the_maximum_with_no_jump_in_its_curvature() {
        let (e, h) = (0.2, 1e-4);
        let curvature = |x: f64| (smooth_max0(x + h, e) - 2.0 * smooth_max0(x, e) + smooth_max0(x - h, e)) / (h * h);
        for end in [-e, e] {
            // Just inside each end the curvature is near zero, as it is outside.
            assert!(curvature(end - end.signum() * 2.0 * h).abs() < 1e-2, "{end}");
        }
        assert!(curvature(0.0) > 1.0);
        // A landing pitch narrower than the widest blend narrows it: the heel lands exactly.
        let strike = 0.1f64;
        assert!(blend_half_width(strike, 1.0) < strike.sin());
        assert_eq!(smooth_max0(strike.sin(), blend_half_width(strike, 1.0)), strike.sin());
        assert_eq!(smooth_max0(0.0, 0.0), 0.0);
        // The blend opens from nothing at lift-off: a sole lifted flat leaves with zero speed.
        assert_eq!(blend_half_width(0.3, 0.0), 0.0);
        let early = |s: f64| smooth_max0(0.0, blend_half_width(0.3, s));
        // Zero slope at lift-off, and a tenth of the full blend's lift in the first frame of a
        // 20-frame swing (where it was the whole of it).
        assert!(early(1e-3) > 0.0 && early(1e-3) / 1e-3 < 1e-3);
        assert!(early(0.05) < 0.1 * smooth_max0(0.0, blend_half_width(0.3, 1.0)));
        assert_eq!(blend_half_width(0.3, BLEND_OPENING), blend_half_width(0.3, 1.0));
    }
}
