//! Human-likeness of a written walk, as the gait contract measures it: the mean stride of each
//! leg — every complete cycle from the leg's heel strike (touchdown) to its next, resampled to
//! 0–100 % in 1 % steps and averaged over the walk's full cycles, the first and the last step
//! excluded; the right leg from its own heel strikes — against a normative reference, per sagittal
//! joint: Pearson's r, the RMS difference and the range of motion. Also the walk's spatio-temporal
//! figures: speed, cadence, step length, stance, swing and double-support shares.

use serde::Serialize;

use crate::model::normative::{Bands as Reference, RefPoint};
use crate::rundir::{ANKLE, L, R, Row};

/// Points of a stride: 0 to 100 % in 1 % steps.
pub const POINTS: usize = 101;

/// The sagittal joints compared, in the order of a [`Reference`].
pub const JOINTS: [&str; 3] = ["hip_pitch", "knee_pitch", "ankle_pitch"];

/// The mean stride of one leg.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stride {
    /// `left` or `right`.
    pub leg: &'static str,
    /// Full cycles averaged.
    pub cycles: usize,
    /// Hip, knee and ankle pitch at 0, 1, …, 100 % of the cycle, degrees.
    pub angles: [Vec<f64>; 3],
}

/// One joint of one leg against the reference.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointLikeness {
    /// The joint (`hip_pitch`, `knee_pitch`, `ankle_pitch`).
    pub joint: &'static str,
    /// Pearson's correlation of the mean stride with the reference mean.
    pub r: f64,
    /// Root mean square difference, degrees.
    pub rms_deg: f64,
    /// Range of motion of the mean stride, degrees.
    pub rom_deg: f64,
    /// Range of motion of the reference mean, degrees.
    pub reference_rom_deg: f64,
}

/// The spatio-temporal figures of a walk, over its full cycles.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GaitFigures {
    /// Mean forward speed over the full cycles, m/s.
    pub speed_m_s: f64,
    /// Steps per minute.
    pub cadence_steps_min: f64,
    /// Mean step length (forward distance between successive touchdowns of the two feet), m.
    pub step_length_m: f64,
    /// Share of a leg's cycle with that leg supporting (both legs averaged).
    pub stance_share: f64,
    /// Share of a leg's cycle with that leg in the air.
    pub swing_share: f64,
    /// Share of the cycle with both feet supporting.
    pub double_support_share: f64,
}

fn supports(r: &Row, leg: usize) -> bool {
    r.support == "both" || r.support == if leg == L { "left" } else { "right" }
}

/// Frames at which `leg` touches down: it supports there and did not in the frame before.
pub fn heel_strikes(rows: &[Row], leg: usize) -> Vec<usize> {
    (1..rows.len()).filter(|&i| supports(&rows[i], leg) && !supports(&rows[i - 1], leg)).collect()
}

/// The walk's full cycles of `leg` as frame ranges: from each of its heel strikes to its next,
/// leaving out any cycle that holds part of the first step (from standing to the first
/// touchdown) or of the last step (to the last touchdown).
pub fn full_cycles(rows: &[Row], leg: usize) -> Vec<(usize, usize)> {
    let mut all: Vec<usize> = heel_strikes(rows, L).into_iter().chain(heel_strikes(rows, R)).collect();
    all.sort_unstable();
    if all.len() < 3 {
        return Vec::new();
    }
    let (first, last) = (all[0], all[all.len() - 2]);
    heel_strikes(rows, leg).windows(2).map(|w| (w[0], w[1])).filter(|&(a, b)| a >= first && b <= last).collect()
}

/// Angle column of `joint` (0 hip, 1 knee, 2 ankle pitch) of `leg` in a row's ten angles.
fn column(leg: usize, joint: usize) -> usize {
    let base = if leg == L { 0 } else { 5 };
    base + [0, 2, 3][joint]
}

/// `v` at `t` by linear interpolation over the frames `a..=b`.
fn at(rows: &[Row], a: usize, b: usize, t: f64, col: usize) -> f64 {
    let k = (a..b).find(|&k| rows[k + 1].t >= t).unwrap_or(b.saturating_sub(1).max(a));
    let (t0, t1) = (rows[k].t, rows[(k + 1).min(b)].t);
    let s = if t1 > t0 { ((t - t0) / (t1 - t0)).clamp(0.0, 1.0) } else { 0.0 };
    rows[k].angles[col] + s * (rows[(k + 1).min(b)].angles[col] - rows[k].angles[col])
}

/// The mean stride of `leg`, or `None` when the walk has no full cycle of it.
pub fn mean_stride(rows: &[Row], leg: usize) -> Option<Stride> {
    let cycles = full_cycles(rows, leg);
    if cycles.is_empty() {
        return None;
    }
    let mut angles: [Vec<f64>; 3] = [vec![0.0; POINTS], vec![0.0; POINTS], vec![0.0; POINTS]];
    for &(a, b) in &cycles {
        let (ta, tb) = (rows[a].t, rows[b].t);
        for (j, curve) in angles.iter_mut().enumerate() {
            for (p, v) in curve.iter_mut().enumerate() {
                *v += at(rows, a, b, ta + (tb - ta) * p as f64 / 100.0, column(leg, j)) / cycles.len() as f64;
            }
        }
    }
    Some(Stride { leg: if leg == L { "left" } else { "right" }, cycles: cycles.len(), angles })
}

/// The reference mean at 0, 1, …, 100 %, linearly between its points (`None` without points).
pub fn resample(band: &[RefPoint]) -> Option<Vec<f64>> {
    let first = band.first()?;
    Some(
        (0..POINTS)
            .map(|p| {
                let x = p as f64;
                match band.iter().position(|q| q.percent >= x) {
                    None => band[band.len() - 1].mean,
                    Some(0) => first.mean,
                    Some(i) => {
                        let (a, b) = (band[i - 1], band[i]);
                        a.mean + (b.mean - a.mean) * (x - a.percent) / (b.percent - a.percent).max(1e-12)
                    }
                }
            })
            .collect(),
    )
}

/// Pearson's r of two curves of equal length (0 when either is flat).
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa <= 0.0 || sbb <= 0.0 { 0.0 } else { sab / (saa * sbb).sqrt() }
}

fn range(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::MIN, f64::max) - v.iter().copied().fold(f64::MAX, f64::min)
}

/// Each sagittal joint of `stride` against `reference` (joints the reference lacks are left out).
pub fn likeness(stride: &Stride, reference: &Reference) -> Vec<JointLikeness> {
    let mut out = Vec::new();
    for (j, joint) in JOINTS.iter().enumerate() {
        let Some(mean) = resample(&reference[j]) else { continue };
        let ours = &stride.angles[j];
        let rms = (ours.iter().zip(&mean).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / POINTS as f64).sqrt();
        out.push(JointLikeness {
            joint,
            r: pearson(ours, &mean),
            rms_deg: rms,
            rom_deg: range(ours),
            reference_rom_deg: range(&mean),
        });
    }
    out
}

/// Speed, cadence, step length and the support shares over the walk's full cycles (`None` when
/// it has none).
pub fn gait_figures(rows: &[Row]) -> Option<GaitFigures> {
    let mut strikes: Vec<(usize, usize)> = heel_strikes(rows, L)
        .into_iter()
        .map(|i| (i, L))
        .chain(heel_strikes(rows, R).into_iter().map(|i| (i, R)))
        .collect();
    strikes.sort_unstable();
    // The middle steps: from the first touchdown to the one before the last.
    if strikes.len() < 3 {
        return None;
    }
    let middle = &strikes[..strikes.len() - 1];
    let (a, b) = (middle[0].0, middle[middle.len() - 1].0);
    let steps = (middle.len() - 1) as f64;
    let time = rows[b].t - rows[a].t;
    if steps < 1.0 || time <= 0.0 {
        return None;
    }
    let ankle_x = |i: usize, leg: usize| rows[i].p[leg + ANKLE].x;
    let step_length = middle.windows(2).map(|w| ankle_x(w[1].0, w[1].1) - ankle_x(w[0].0, w[0].1)).sum::<f64>() / steps;
    let mut stance = Vec::new();
    let mut double = Vec::new();
    for leg in [L, R] {
        for (s, e) in full_cycles(rows, leg) {
            let n = (e - s) as f64;
            stance.push((s..e).filter(|&k| supports(&rows[k], leg)).count() as f64 / n);
            double.push((s..e).filter(|&k| rows[k].support == "both").count() as f64 / n);
        }
    }
    let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    let stance_share = mean(&stance);
    Some(GaitFigures {
        speed_m_s: step_length * steps / time,
        cadence_steps_min: 60.0 * steps / time,
        step_length_m: step_length,
        stance_share,
        swing_share: 1.0 - stance_share,
        double_support_share: mean(&double),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::joint::Vec3;

    /// A walk that alternates its feet every `half` frames (each touchdown a double support of
    /// `ds` frames), its left hip following `f` of the left cycle's percent.
    fn synthetic(steps: usize, half: usize, ds: usize, f: impl Fn(f64) -> f64) -> Vec<Row> {
        let n = steps * half + 1;
        (0..n)
            .map(|k| {
                let step = k / half;
                let into = k % half;
                // Step s swings the left foot when s is even; the first `ds` frames of a step are
                // double support (after the previous touchdown).
                let support = if k == 0 || into < ds || step >= steps {
                    "both"
                } else if step.is_multiple_of(2) {
                    "right"
                } else {
                    "left"
                };
                // The left leg's cycle runs from its touchdown (end of an even step) over two steps.
                let pct = ((k + 2 * half - half) % (2 * half)) as f64 / (2 * half) as f64 * 100.0;
                let mut angles = [0.0; 10];
                angles[0] = f(pct);
                let mut p = [Vec3::zeros(); 12];
                p[L + ANKLE].x = 0.1 * ((k + half) / (2 * half)) as f64;
                p[R + ANKLE].x = 0.1 * (k / (2 * half)) as f64;
                Row {
                    frame: k as i64,
                    t: k as f64 * 0.01,
                    phase: if support == "both" { "double".into() } else { "single".into() },
                    support: support.into(),
                    p,
                    angles,
                    com: Vec3::zeros(),
                    margin: 0.0,
                    fitness: 0.0,
                    zmp: None,
                    trunk_yaw: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn a_walk_that_follows_the_reference_correlates_fully() {
        let f = |pct: f64| 20.0 * (pct / 100.0 * std::f64::consts::TAU).cos();
        let rows = synthetic(10, 20, 4, f);
        let stride = mean_stride(&rows, L).expect("full cycles");
        assert!(stride.cycles >= 3, "{}", stride.cycles);
        let band: Vec<RefPoint> =
            (0..=50).map(|i| RefPoint { percent: 2.0 * i as f64, mean: f(2.0 * i as f64), sd: 1.0 }).collect();
        let reference: Reference = [band.clone(), Vec::new(), Vec::new()];
        let l = likeness(&stride, &reference);
        assert_eq!(l.len(), 1);
        assert!(l[0].r > 0.99, "{l:?}");
        assert!(l[0].rms_deg < 1.0, "{l:?}");
        assert!((l[0].rom_deg - 40.0).abs() < 1.0, "{l:?}");
        // Shifted half a cycle, the same curve anti-correlates.
        let shifted: Vec<RefPoint> = band.iter().map(|p| RefPoint { mean: -p.mean, ..*p }).collect();
        assert!(likeness(&stride, &[shifted, Vec::new(), Vec::new()])[0].r < -0.99);
    }

    #[test]
    fn the_figures_of_a_regular_walk() {
        let rows = synthetic(10, 20, 4, |_| 0.0);
        let g = gait_figures(&rows).unwrap();
        // A step every 20 frames of 10 ms: 300 steps a minute.
        assert!((g.cadence_steps_min - 300.0).abs() < 1e-9, "{g:?}");
        assert!((g.double_support_share - 8.0 / 40.0).abs() < 1e-9, "{g:?}");
        assert!((g.stance_share + g.swing_share - 1.0).abs() < 1e-12);
    }

    #[test]
    fn pearson_of_a_curve_with_itself_is_one_and_with_a_flat_one_zero() {
        let a: Vec<f64> = (0..POINTS).map(|i| (i as f64).sin()).collect();
        assert!((pearson(&a, &a) - 1.0).abs() < 1e-12);
        assert_eq!(pearson(&a, &[3.0; POINTS]), 0.0);
    }
}
