//! The validated run configuration: SI units and radians, ready to drive a run.

use crate::config::schema::{LaunchConfig, Pinning, StabilityConfig, StabilityModel};
use crate::model::gait::GaitParams;
use crate::model::joint::JointMask;
use crate::model::objective::{ComRule, Model};
use crate::model::walker::Walker;
use crate::search::pso::PsoParams;

/// A validated controller.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSpec {
    /// Its name.
    pub name: String,
    /// The joints it claims.
    pub claims: JointMask,
    /// Program and arguments.
    pub command: Vec<String>,
    /// Rank (1 is the highest).
    pub rank: u32,
    /// Deadline of one command.
    pub deadline_ms: u64,
}

/// Resolved arbitration parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arbitration {
    /// Agreement tolerance, rad.
    pub tolerance: f64,
    /// Rank of the joint swarms.
    pub swarm_rank: u32,
}

/// Resolved swarm parameters (angles in radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwarmParams {
    /// Search particles per joint swarm.
    pub particles: usize,
    /// Iterations per frame.
    pub iterations: usize,
    /// Exchange rounds per frame.
    pub rounds: usize,
    /// The coefficients of eq. 6.
    pub pso: PsoParams,
    /// Search box half-width per frame, radians.
    pub search_step_rad: f64,
}

impl SwarmParams {
    /// Iterations each swarm runs per exchange round.
    pub fn iterations_per_round(&self) -> usize {
        self.iterations / self.rounds
    }
}

/// A validated configuration, ready to drive a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// Run seed.
    pub seed: u64,
    /// The walker.
    pub walker: Walker,
    /// PSO parameters.
    pub swarm: SwarmParams,
    /// Gait parameters.
    pub gait: GaitParams,
    /// Launch and supervision.
    pub launch: LaunchConfig,
    /// The stability rule.
    pub stability: StabilityConfig,
    /// Arbitration between controllers.
    pub arbitration: Arbitration,
    /// The `[[controller]]` agents, in the file's order.
    pub controllers: Vec<ControllerSpec>,
    /// The servo of each joint (`[servo]`, AX-12 by default).
    pub servo: crate::config::servo::ServoMap,
}

/// Where a run's searches run (from `launch.pin` and the machine, [`RunConfig::placement`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// One core: every agent process pinned to it, one thread in one process.
    OneCore,
    /// One core per leg's swarms: two threads in one process.
    Legs,
    /// Processes where the kernel puts them; two threads in one process.
    Kernel,
}

impl Placement {
    /// Its name in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Placement::OneCore => "one-core",
            Placement::Legs => "legs",
            Placement::Kernel => "kernel",
        }
    }
}

/// Under `launch.pin = "auto"`, the evaluations one swarm makes for one request (particles ×
/// (iterations per round + 1)) from which the legs get a core each, in one process and across
/// processes. Measured on the project's 2-core machine (BENCHMARKS.md, "Both cores"): across
/// processes a core per leg was faster from 4 particles up (the second core pays for its
/// wake-ups even at the smallest searches); in one process a second thread gained nothing at 10
/// particles (60 evaluations per request) and about 15 % at 20 (120).
pub const PARALLEL_REQUEST: [usize; 2] = [100, 0];

impl RunConfig {
    /// Evaluations of one swarm's request: its particles re-scored, then one per particle per
    /// iteration of the round.
    pub fn request_size(&self) -> usize {
        self.swarm.particles * (self.swarm.iterations_per_round() + 1)
    }

    /// Where this run's searches go on a machine with `cores` usable cores, in one process
    /// (`multi_process` false) or many.
    pub fn placement(&self, cores: usize, multi_process: bool) -> Placement {
        let two = cores >= 2;
        match self.launch.pin {
            Pinning::OneCore => Placement::OneCore,
            Pinning::Legs if two => Placement::Legs,
            Pinning::Legs => Placement::OneCore,
            Pinning::None => Placement::Kernel,
            Pinning::Auto if two && self.request_size() >= PARALLEL_REQUEST[multi_process as usize] => Placement::Legs,
            Pinning::Auto => Placement::OneCore,
        }
    }

    /// The model every agent of this run builds: walker, gait and stability rule.
    pub fn model(&self) -> Model {
        model_of(&self.walker, &self.gait, self.stability.rule())
    }

    /// Program and arguments of the stability agent.
    pub fn stability_command(&self) -> Vec<String> {
        if self.launch.stability.is_empty() {
            vec![self.stability.model.program().to_string()]
        } else {
            self.launch.stability.clone()
        }
    }
}

/// At most this many `[[controller]]` entries.
pub const MAX_CONTROLLERS: usize = 8;

impl StabilityConfig {
    /// The rule the swarms search under and the stability agent judges.
    pub fn rule(&self) -> ComRule {
        match self.model {
            StabilityModel::Static => ComRule::Static,
            StabilityModel::Zmp => ComRule::Zmp { gravity: self.gravity_m_s2 },
            StabilityModel::Planned => ComRule::Planned { gravity: self.gravity_m_s2 },
        }
    }
}

/// The model of a walker, gait and rule, built once per process: validating a configuration
/// builds the plan, and every agent (and, in one process, every agent of the run) asks for the
/// same model again. The last few models are kept, keyed by every input (compared exactly), so a
/// configuration changed after it was resolved gets its own.
pub fn model_of(walker: &Walker, gait: &GaitParams, rule: ComRule) -> Model {
    type Memo = Vec<(Walker, GaitParams, ComRule, Model)>;
    static MEMO: std::sync::Mutex<Memo> = std::sync::Mutex::new(Vec::new());
    let mut memo = MEMO.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((.., m)) = memo.iter().find(|(w, g, r, _)| w == walker && g == gait && *r == rule) {
        return m.clone();
    }
    let m = Model::new(walker.clone(), *gait, rule);
    if memo.len() >= 4 {
        memo.remove(0);
    }
    memo.push((walker.clone(), *gait, rule, m.clone()));
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(pin: &str, particles: usize) -> RunConfig {
        let text = format!(
            "[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[swarm]\nparticles = {particles}\n[launch]\npin = \"{pin}\"\n"
        );
        crate::config::parse(&text, "t").unwrap()
    }

    #[test]
    fn the_placement_follows_the_pin_and_the_machine() {
        for multi in [false, true] {
            assert_eq!(with("one-core", 300).placement(2, multi), Placement::OneCore);
            assert_eq!(with("legs", 5).placement(2, multi), Placement::Legs);
            assert_eq!(with("legs", 300).placement(1, multi), Placement::OneCore, "one core has no second leg");
            assert_eq!(with("none", 5).placement(1, multi), Placement::Kernel);
            assert_eq!(with("auto", 300).placement(1, multi), Placement::OneCore);
            let big = with("auto", 300);
            assert!(big.request_size() >= PARALLEL_REQUEST[multi as usize]);
            assert_eq!(big.placement(2, multi), Placement::Legs);
            assert_eq!(big.placement(64, multi), Placement::Legs);
        }
        assert_eq!(with("auto", 20).request_size(), 20 * (5 + 1), "20 iterations in 4 rounds, plus the re-scoring");
        // A small search stays on one thread in one process; across processes a core per leg pays.
        assert_eq!(with("auto", 10).placement(2, false), Placement::OneCore);
        assert_eq!(with("auto", 10).placement(2, true), Placement::Legs);
    }
}
