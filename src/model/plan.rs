//! The walk planned ahead (the dynamic stability rule): footsteps, phase timing, the zero-moment
//! point the walk must keep, the COM path that keeps it, and the swing foot's path. The COM
//! particle (the stability agent) and the coordinator build the same plan from the model, so
//! every frame of the walk is known before the first is searched.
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
use crate::model::walker::Walker;

/// Rest before the first step and after the last, in time constants `√(z_c/g)` of the cart-table
/// model: the COM starts and ends at rest to within e⁻⁴ (2 %) of its walking speed.
pub const REST_TIME_CONSTANTS: f64 = 4.0;

/// Frames of each part of the walk, derived from the gait's times and frame period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
        let frames = |t: f64| (t / gait.dt).round().max(1.0) as usize;
        let tc = (com_z / gait.gravity).sqrt();
        Self {
            single: frames(gait.single_support).max(4),
            double: frames(gait.double_support).max(2),
            rest: frames(REST_TIME_CONSTANTS * tc).max(2),
        }
    }
}

/// One planned frame.
#[derive(Debug, Clone, Copy, PartialEq)]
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
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Every frame, frame 0 the initial stance.
    pub frames: Vec<PlanFrame>,
    /// Height of the cart-table model (the standing COM), m.
    pub com_z: f64,
    /// Pelvis height the walk keeps, m.
    pub pelvis_z: f64,
    /// The frame counts.
    pub timing: Timing,
}

/// `0 → 1` with zero slope at both ends (the quintic of minimum jerk).
pub fn smooth(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

/// The swing sole's height profile: 0 at both ends with zero speed and acceleration, its peak
/// at `s = 4/7`: `s⁴ (1 − s)³`, normalised. The foot leaves the ground slowly and moves forward
/// before it rises, so that a flat foot lifted from behind the hip does not ask the ankle for
/// more dorsiflexion than it has.
pub fn arch(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    const PEAK: f64 = 0.008_393_004_372_570_708; // (4/7)⁴ (3/7)³
    s.powi(4) * (1.0 - s).powi(3) / PEAK
}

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
            touchdown: false,
            target: p,
            zmp: p,
            com: p,
            pelvis_z: stance_height,
        };
        // Frame 0 and the rest before the first shift.
        for _ in 0..=timing.rest {
            frames.push(still(feet, first.other(), centre0, Goal::Centre, 0));
        }
        let mut swing = first;
        let mut from = centre0;
        for step in 1..=gait.steps as u32 {
            let support = swing.other();
            // Double support: the ZMP moves onto the support sole (twice as long before the first
            // step, which starts from standing).
            let to = sole_centre(walker, &feet[support.index()]);
            let n = if step == 1 { 2 * timing.double } else { timing.double };
            for k in 1..=n {
                let p = lerp(from, to, smooth(k as f64 / n as f64));
                frames.push(PlanFrame { goal: Goal::Shift, ..still(feet, support, p, Goal::Shift, step) });
            }
            // Single support: the swing ankle from where it is to its landing point.
            let closing = step == gait.steps as u32 && gait.steps >= 2;
            let ahead = if closing { 0.0 } else { gait.step_length };
            let start = feet[swing.index()];
            let land = Vec3::new(feet[support.index()].x + ahead, start.y, walker.ankle_height);
            for k in 1..=timing.single {
                let s = k as f64 / timing.single as f64;
                let x = start.x + (land.x - start.x) * smooth(s);
                let z = walker.ankle_height + gait.clearance * arch(s) / max_arch(timing.single);
                frames.push(PlanFrame {
                    phase: Phase::Single,
                    goal: Goal::Swing,
                    step,
                    root: support,
                    feet,
                    swing: Some(if k == timing.single { land } else { Vec3::new(x, start.y, z) }),
                    touchdown: k == timing.single,
                    target: to,
                    zmp: to,
                    com: to,
                    pelvis_z: stance_height,
                });
            }
            feet[swing.index()] = land;
            from = to;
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
        let pelvis_z = pelvis_heights(&mut frames, walker, stance_height, reach, com0, timing)?;
        solve_com(&mut frames, above, gait.gravity, gait.dt);
        Ok(Self { frames, com_z: com0.z, pelvis_z, timing })
    }

    /// Moves every frame's cart-table ZMP reference to `target − share · offset` and solves the COM
    /// path again (the pelvis heights stay).
    pub fn shift_references(&mut self, offsets: &[[f64; 2]], share: f64, gravity: f64, dt: f64) {
        for (f, o) in self.frames.iter_mut().zip(offsets) {
            f.zmp = [f.target[0] - share * o[0], f.target[1] - share * o[1]];
        }
        let above = self.com_z - self.frames[0].pelvis_z;
        solve_com(&mut self.frames, above, gravity, dt);
    }

    /// The planned frame `n` (the last one past the end: the walker stands).
    pub fn frame(&self, n: u32) -> &PlanFrame {
        &self.frames[(n as usize).min(self.frames.len() - 1)]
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
    let alpha: Vec<f64> = frames.iter().map(|f| (f.pelvis_z + above) / (gravity * dt * dt)).collect();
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
    timing: Timing,
) -> Result<f64, PlanError> {
    let (ox, r) = (-com0.x, 0.99 * reach);
    let mut limit = Vec::with_capacity(frames.len());
    for f in frames.iter() {
        let mut z = stance_height;
        for side in Side::BOTH {
            let a = match (f.phase, f.swing) {
                (Phase::Single, Some(s)) if side != f.root => s,
                _ => f.feet[side.index()],
            };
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
    let half = (timing.single + timing.double) / 4 + 1;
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
        assert!((top - m.gait.clearance).abs() < 1e-12, "{top}");
        for (k, p) in swings.iter().enumerate().filter(|(_, p)| p.touchdown) {
            let before = swings[k - 1].swing.unwrap().z;
            let speed = (before - p.swing.unwrap().z) / m.gait.dt;
            assert!(speed < 0.02 * (9.81 * w.height).sqrt(), "{speed}");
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
