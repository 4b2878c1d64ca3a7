//! The trunk's counter-rotation: how far the head-arms-trunk turns about the vertical through the
//! pelvis (a waist yaw joint) so that the walk asks no moment about the vertical of the ground.
//!
//! A leg swinging forward beside the body's midline turns the body about the vertical; a walker
//! without a yaw joint must have that moment from its soles' friction alone (the "free moment"),
//! and on the rolling feet of a human-like walk — one foot on its heel edge, the other on its toe
//! edge in each double support — the soles cannot give it: the whole walker turns and the feet
//! slip (docs/PHYSICS.md). A person answers it with the trunk and arms turning the other way.
//!
//! Here the moment is that of the written walk's segment centres (the mass table of GAIT.md, each
//! segment's mass at its centre, accelerations by central differences, rotational inertia
//! neglected) about the vertical through each frame's ZMP; the trunk's yaw `ψ` is the least-squares
//! balance of that moment and of the yaw itself,
//!
//! `min Σ_k (M_k + I · ψ̈_k)² + λ Σ_k ψ_k²`, `λ = (YAW_COST · M g h)²`,
//!
//! with `ψ̈` the second difference over `dt`, `I` the trunk's moment of inertia about the vertical
//! and the walker at rest (ψ = 0 in the first two frames and the last two). Without the second
//! term the yaw would drift by tens of degrees over a walk (the moment has a slow part that the
//! soles give easily); with it the trunk turns a few degrees, as a person's thorax does. The HAT's
//! centre of mass lies on the yaw axis, so turning it moves no written point, COM or ZMP.

use crate::model::joint::Vec3;
use crate::model::kinematics::{Body, segment_centres};
use crate::model::walker::Walker;

/// What one radian of trunk yaw costs in the balance, as the residual moment it weighs as, in
/// units of the walker's weight times its height (1/12: 100 N m a radian, 1.75 N m a degree, for
/// 70 kg and 1.75 m). Smaller turns the trunk further: on the human-like walk the trunk turns
/// −4.6° to 3.7° at 1/12, −9.1° to 8.8° at 1/33, −2.0° to 2.0° at 1/4, and the replay's slip is
/// 1.3–1.6 % of a foot length at every one of them (docs/HUMAN.md, "The trunk turns").
pub const YAW_COST: f64 = 1.0 / 12.0;

/// The share of the HAT's mass and inertia that turns with the trunk; the rest stays with the
/// pelvis, which a physics model needs to carry some mass (`export::mjcf`).
pub const TRUNK_SHARE: f64 = 0.999;

/// Gravity the balance's weight is taken with, m/s².
const G: f64 = 9.81;

/// The turning trunk's moment of inertia about the vertical, kg m²: [`TRUNK_SHARE`] of the HAT,
/// a solid cylinder of the hip centres' half distance in radius (as the physics model has it).
pub fn trunk_yaw_inertia(w: &Walker) -> f64 {
    TRUNK_SHARE * 0.5 * w.segment_mass.hat * (0.5 * w.inter_hip).powi(2)
}

/// The moment about the vertical through `zmp[k]` that frame `k` of the walk needs (N m, positive
/// counter-clockwise seen from above): the rate of change of the segments' angular momentum about
/// that axis. Zero in the first and the last frame (the walker at rest).
pub fn free_moments(w: &Walker, bodies: &[Body], zmp: &[[f64; 2]], dt: f64) -> Vec<f64> {
    let n = bodies.len();
    let centres: Vec<[(f64, Vec3); 7]> = bodies.iter().map(|b| segment_centres(w, b)).collect();
    (0..n)
        .map(|k| {
            if k == 0 || k + 1 == n {
                return 0.0;
            }
            (0..7)
                .map(|i| {
                    let (m, x) = centres[k][i];
                    let a = (centres[k + 1][i].1 - 2.0 * x + centres[k - 1][i].1) / (dt * dt);
                    m * ((x.x - zmp[k][0]) * a.y - (x.y - zmp[k][1]) * a.x)
                })
                .sum()
        })
        .collect()
}

/// The trunk's yaw in every frame, radians (positive turns it counter-clockwise seen from above,
/// toward the walker's left), balancing `moments` ([`free_moments`]) as the module says. Fewer
/// than five frames leave nothing to turn: all zeros.
pub fn counter_rotation(w: &Walker, moments: &[f64], dt: f64) -> Vec<f64> {
    let n = moments.len();
    let mut yaw = vec![0.0; n];
    if n < 5 {
        return yaw;
    }
    let c = trunk_yaw_inertia(w) / (dt * dt);
    let lambda = (YAW_COST * w.mass * G * w.height).powi(2);
    // Unknowns ψ_2 … ψ_{n−3}; every residual row 1 … n−2 holds c·(ψ_{k−1} − 2ψ_k + ψ_{k+1}), so
    // the normal equations are c²·(1, −4, 6, −4, 1) + λ on the diagonal, pentadiagonal, with
    // right-hand side −c·(M_{f−1} − 2M_f + M_{f+1}).
    let m = n - 4;
    let diag = vec![6.0 * c * c + lambda; m];
    let off1 = vec![-4.0 * c * c; m.saturating_sub(1)];
    let off2 = vec![c * c; m.saturating_sub(2)];
    let rhs: Vec<f64> = (0..m)
        .map(|j| {
            let f = j + 2;
            -c * (moments[f - 1] - 2.0 * moments[f] + moments[f + 1])
        })
        .collect();
    let x = solve_pentadiagonal(&diag, &off1, &off2, &rhs);
    yaw[2..n - 2].copy_from_slice(&x);
    yaw
}

/// Solves the symmetric positive definite pentadiagonal system with diagonal `d`, first
/// off-diagonal `e` and second `f` (banded Cholesky, LDLᵀ).
fn solve_pentadiagonal(d: &[f64], e: &[f64], f: &[f64], b: &[f64]) -> Vec<f64> {
    let m = d.len();
    // L is unit lower triangular with bands l1 (below the diagonal) and l2 (two below).
    let (mut dd, mut l1, mut l2) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    for i in 0..m {
        let a2 = if i >= 2 { f[i - 2] } else { 0.0 };
        let a1 = if i >= 1 { e[i - 1] } else { 0.0 };
        // L[i][i−2] · D[i−2] = A[i][i−2]
        l2[i] = if i >= 2 { a2 / dd[i - 2] } else { 0.0 };
        // L[i][i−1] · D[i−1] + L[i][i−2] · D[i−2] · L[i−1][i−2] = A[i][i−1]
        l1[i] = if i >= 1 {
            let t = if i >= 2 { l2[i] * dd[i - 2] * l1[i - 1] } else { 0.0 };
            (a1 - t) / dd[i - 1]
        } else {
            0.0
        };
        let mut s = d[i];
        if i >= 1 {
            s -= l1[i] * l1[i] * dd[i - 1];
        }
        if i >= 2 {
            s -= l2[i] * l2[i] * dd[i - 2];
        }
        dd[i] = s;
    }
    let mut y = vec![0.0; m];
    for i in 0..m {
        let mut s = b[i];
        if i >= 1 {
            s -= l1[i] * y[i - 1];
        }
        if i >= 2 {
            s -= l2[i] * y[i - 2];
        }
        y[i] = s;
    }
    let mut x = vec![0.0; m];
    for i in (0..m).rev() {
        let mut s = y[i] / dd[i];
        if i + 1 < m {
            s -= l1[i + 1] * x[i + 1];
        }
        if i + 2 < m {
            s -= l2[i + 2] * x[i + 2];
        }
        x[i] = s;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::walker::Walker;

    fn human() -> Walker {
        crate::config::parse("[walker]\nheight_m = 1.75\nmass_kg = 70\n", "t").unwrap().walker
    }

    fn dense_solve(d: &[f64], e: &[f64], f: &[f64], b: &[f64]) -> Vec<f64> {
        let m = d.len();
        let mut a = nalgebra::DMatrix::<f64>::zeros(m, m);
        for i in 0..m {
            a[(i, i)] = d[i];
            if i + 1 < m {
                a[(i, i + 1)] = e[i];
                a[(i + 1, i)] = e[i];
            }
            if i + 2 < m {
                a[(i, i + 2)] = f[i];
                a[(i + 2, i)] = f[i];
            }
        }
        a.lu().solve(&nalgebra::DVector::from_column_slice(b)).unwrap().iter().copied().collect()
    }

    #[test]
    fn the_banded_solver_agrees_with_a_dense_one() {
        for m in [1, 2, 3, 7, 40] {
            let d: Vec<f64> = (0..m).map(|i| 7.0 + (i as f64 * 0.37).sin()).collect();
            let e: Vec<f64> = (0..m.max(1) - 1).map(|i| -2.0 + 0.3 * (i as f64).cos()).collect();
            let f: Vec<f64> = (0..m.max(2) - 2).map(|i| 0.8 + 0.1 * (i as f64 * 1.3).sin()).collect();
            let b: Vec<f64> = (0..m).map(|i| (i as f64 * 0.71).cos()).collect();
            let x = solve_pentadiagonal(&d, &e, &f, &b);
            let y = dense_solve(&d, &e, &f, &b);
            for (p, q) in x.iter().zip(&y) {
                assert!((p - q).abs() < 1e-12, "{p} against {q} (m = {m})");
            }
        }
    }

    #[test]
    fn no_moment_no_turn_and_the_ends_are_at_rest() {
        let w = human();
        assert!(counter_rotation(&w, &[0.0; 50], 0.02).iter().all(|&v| v == 0.0));
        let moments: Vec<f64> =
            (0..100).map(|k| if (1..99).contains(&k) { 30.0 * (k as f64 * 0.3).sin() } else { 0.0 }).collect();
        let yaw = counter_rotation(&w, &moments, 0.02);
        assert_eq!(&yaw[..2], &[0.0, 0.0]);
        assert_eq!(&yaw[98..], &[0.0, 0.0]);
        assert!(yaw.iter().any(|v| v.abs() > 1e-3));
        assert!(counter_rotation(&w, &[1.0; 4], 0.02).iter().all(|&v| v == 0.0));
    }

    /// The trunk's turn takes most of a swinging leg's moment off the ground, turning the other way.
    #[test]
    fn the_turn_cancels_most_of_a_swinging_moment() {
        let w = human();
        let dt = 0.02;
        // As in the human-like walk: a swing of about 40 N m one way and back within a tenth of a
        // second in each double support, a step every 0.55 s, alternating with the legs.
        let pulse = |t: f64| {
            let step = (t / 0.55).round();
            let u = (t - 0.55 * step) / 0.05;
            let sign = if step as i64 % 2 == 0 { 1.0 } else { -1.0 };
            sign * 40.0 * -2.0 * u * (-u * u).exp() / (2.0f64.sqrt() * (-0.5f64).exp())
        };
        let moments: Vec<f64> =
            (0..400).map(|k| if (1..399).contains(&k) { pulse(k as f64 * dt) } else { 0.0 }).collect();
        let yaw = counter_rotation(&w, &moments, dt);
        let inertia = trunk_yaw_inertia(&w);
        let residual = |k: usize| moments[k] + inertia * (yaw[k + 1] - 2.0 * yaw[k] + yaw[k - 1]) / (dt * dt);
        let before: f64 = (50..350).map(|k| moments[k].powi(2)).sum();
        let after: f64 = (50..350).map(|k| residual(k).powi(2)).sum();
        assert!(after < 0.25 * before, "residual {after} of {before}");
        let peak = yaw.iter().fold(0.0f64, |a, v| a.max(v.abs())).to_degrees();
        assert!((1.0..15.0).contains(&peak), "the trunk turns {peak}°");
        // Against the moment: the trunk's angular acceleration opposes it where it peaks.
        let k = 100 + (0..100).max_by(|&a, &b| moments[100 + a].abs().total_cmp(&moments[100 + b].abs())).unwrap();
        let acc = (yaw[k + 1] - 2.0 * yaw[k] + yaw[k - 1]) / (dt * dt);
        assert!(acc * moments[k] < 0.0);
    }
}
