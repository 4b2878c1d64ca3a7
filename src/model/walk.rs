//! What a walk leaves: its committed frames, its steps and its counters. Plain data: no I/O.

use crate::model::gait::{Phase, VetoReason};
use crate::model::joint::Side;
use crate::model::objective::Evaluation;

/// Who supports the walker in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// Both feet.
    Both,
    /// One foot.
    One(Side),
}

impl Support {
    /// Name as written in `trajectory.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Support::Both => "both",
            Support::One(s) => s.name(),
        }
    }
}

/// One committed frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRecord {
    /// Frame number.
    pub frame: u32,
    /// Step (0 outside steps).
    pub step: u32,
    /// Phase.
    pub phase: Phase,
    /// Support.
    pub support: Support,
    /// The committed posture, completed and scored.
    pub eval: Evaluation,
    /// True when this frame holds the previous posture after repeated vetoes.
    pub held: bool,
}

/// One completed step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Step number, 1-based.
    pub step: u32,
    /// The swinging leg.
    pub swing: Side,
    /// Forward distance between the two ankles at footfall, m.
    pub length: f64,
    /// Forward distance the swing foot travelled, m.
    pub travel: f64,
    /// Frames of single support.
    pub swing_frames: usize,
    /// Frames of the double-support shift before it.
    pub shift_frames: usize,
    /// A full step (not the first or last half step).
    pub full: bool,
}

/// Counters of a walk.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WalkStats {
    /// Vetoes per reason, in [`VetoReason::ALL`] order.
    pub vetoes: [u64; VetoReason::ALL.len()],
    /// PSO iterations run by all swarms.
    pub iterations: u64,
    /// Objective evaluations by all swarms.
    pub evaluations: u64,
    /// Frames committed as holds.
    pub holds: u64,
    /// Search rounds run.
    pub rounds: u64,
}

impl WalkStats {
    /// Total vetoes.
    pub fn total_vetoes(&self) -> u64 {
        self.vetoes.iter().sum()
    }

    /// Adds the counters of one committed frame (`held`: it holds the previous posture).
    pub fn add(&mut self, f: &FrameStats, held: bool) {
        for (total, v) in self.vetoes.iter_mut().zip(f.vetoes) {
            *total += v as u64;
        }
        self.iterations += f.iterations;
        self.evaluations += f.evaluations;
        self.rounds += f.rounds;
        self.holds += held as u64;
    }
}

/// The counters of one frame, journaled with it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Vetoes per reason, in [`VetoReason::ALL`] order.
    pub vetoes: [u32; VetoReason::ALL.len()],
    /// PSO iterations run by all swarms.
    pub iterations: u64,
    /// Objective evaluations by all swarms.
    pub evaluations: u64,
    /// Search rounds run.
    pub rounds: u64,
}

/// A completed walk.
#[derive(Debug, Clone, PartialEq)]
pub struct Walk {
    /// Every committed frame, in order.
    pub frames: Vec<FrameRecord>,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// Counters.
    pub stats: WalkStats,
}

/// The steps of a walk, read off its committed frames: a step is a run of single-support frames
/// ending in a touchdown; its length is the forward distance between the ankles then.
pub fn steps_of(frames: &[FrameRecord], requested: usize) -> Vec<StepRecord> {
    let mut steps = Vec::new();
    let Some(first) = frames.first() else { return steps };
    let mut feet = [first.eval.body.legs[0].ankle, first.eval.body.legs[1].ankle];
    let (mut i, mut doubles) = (1, 0);
    while i < frames.len() {
        let Support::One(support) = frames[i].support else {
            doubles += 1;
            i += 1;
            continue;
        };
        let start = i;
        while i < frames.len() && frames[i].support == Support::One(support) {
            i += 1;
        }
        let last = &frames[i - 1];
        if !last.eval.touchdown {
            break;
        }
        let swing = support.other();
        let landed = last.eval.body.legs[swing.index()].ankle;
        let step = steps.len() as u32 + 1;
        let closing = step as usize == requested && requested >= 2;
        steps.push(StepRecord {
            step,
            swing,
            length: landed.x - feet[support.index()].x,
            travel: landed.x - feet[swing.index()].x,
            swing_frames: i - start,
            shift_frames: doubles,
            full: step > 1 && !closing,
        });
        feet[swing.index()] = landed;
        doubles = 0;
    }
    steps
}
