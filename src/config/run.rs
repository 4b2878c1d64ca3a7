//! The validated run configuration: SI units and radians, ready to drive a run.

use crate::config::schema::{LaunchConfig, Pinning, StabilityConfig, StabilityModel};
use crate::model::gait::GaitParams;
use crate::model::joint::JointMask;
use crate::model::objective::{ComRule, Model, PlanBreach, PlanVerdict};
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
    /// Iterations in a row without a better best that end a swarm's share of a round (0: none).
    pub stall_iterations: usize,
    /// A frame's search ends after a round that moved no joint of the completed posture by this
    /// much or more, radians (0: every round runs).
    pub settle_rad: f64,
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

/// Across processes under the legs placement, the particles per swarm from which each swarm
/// process has a helper thread on the other core that scores part of its batches while it searches
/// alone in its stage (double support), as the second thread does in one process. A batch is
/// about half the particles, so at 100 particles about 50 candidates (some 10 µs of work) share
/// one hand-over. Measured on the project's 2-core machine (BENCHMARKS.md, "A lone swarm on both
/// cores, across processes"): the default walk 0.98 of its time at 50 particles, 0.905 at 100,
/// 0.84 at 200 and 0.80 at 300, but 1.16 at the default 20.
pub const SWARM_HELPER_PARTICLES: usize = 100;

impl RunConfig {
    /// Whether a swarm process under the legs placement has a helper thread
    /// ([`SWARM_HELPER_PARTICLES`]).
    pub fn swarm_helper(&self) -> bool {
        self.swarm.particles >= SWARM_HELPER_PARTICLES
    }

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

/// One model this process knows: its inputs, the model and, once asked, its plan's verdict: the
/// first planned posture it could not commit and its fastest joint
/// ([`crate::model::objective::plan_verdict`]).
type Known = (Walker, GaitParams, ComRule, Model, Option<PlanVerdict>);

/// The models of this process, the last few (a configuration changed after it was resolved
/// gets its own).
static MEMO: std::sync::Mutex<Vec<Known>> = std::sync::Mutex::new(Vec::new());

/// The planned model the launcher handed this process, if any ([`receive_handover`]).
static HANDED: std::sync::Mutex<Option<Handover>> = std::sync::Mutex::new(None);

static HANDED_TAKEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether this process's planned model is the one the launcher handed it ([`receive_handover`]).
pub fn handed_plan_taken() -> bool {
    HANDED_TAKEN.load(std::sync::atomic::Ordering::Relaxed)
}

/// Whether a plan was handed to this process and not taken: no model it made had the inputs the
/// plan was made for (its configuration is not the launcher's).
pub fn handed_plan_unused() -> bool {
    HANDED.lock().unwrap_or_else(|e| e.into_inner()).is_some()
}

/// A planned model made in another process of the run: the exact bytes of its inputs (walker,
/// gait, rule), its plan and its plan's verdict ([`plan_breach_of`]). An agent whose own
/// configuration gives the same bytes takes the plan instead of making it again (the same code on
/// the same inputs makes the same bits); any other configuration makes its own.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Handover {
    key: Vec<u8>,
    plan: crate::model::plan::Plan,
    verdict: PlanVerdict,
}

/// The exact bytes of a model's inputs (every `f64` by its bits).
fn key_of(walker: &Walker, gait: &GaitParams, rule: ComRule) -> Vec<u8> {
    postcard::to_allocvec(&(walker, gait, rule)).unwrap_or_default()
}

fn known<T>(walker: &Walker, gait: &GaitParams, rule: ComRule, f: impl FnOnce(&mut Known) -> T) -> T {
    let mut memo = MEMO.lock().unwrap_or_else(|e| e.into_inner());
    let i = match memo.iter().position(|(w, g, r, ..)| w == walker && g == gait && *r == rule) {
        Some(i) => i,
        None => {
            let handed =
                HANDED.lock().unwrap_or_else(|e| e.into_inner()).take_if(|h| h.key == key_of(walker, gait, rule));
            let (model, verdict) = match handed {
                Some(h) => {
                    HANDED_TAKEN.store(true, std::sync::atomic::Ordering::Relaxed);
                    (Model::with_plan(walker.clone(), *gait, rule, Ok(std::sync::Arc::new(h.plan))), Some(h.verdict))
                }
                None => (Model::new(walker.clone(), *gait, rule), None),
            };
            if memo.len() >= 4 {
                memo.remove(0);
            }
            memo.push((walker.clone(), *gait, rule, model, verdict));
            memo.len() - 1
        }
    };
    f(&mut memo[i])
}

/// The model of a walker, gait and rule, built once per process (or taken from the launcher's
/// [`Handover`]): validating a configuration builds the plan, and every agent (and, in one
/// process, every agent of the run) asks for the same model again. Models are keyed by every
/// input (compared exactly).
pub fn model_of(walker: &Walker, gait: &GaitParams, rule: ComRule) -> Model {
    known(walker, gait, rule, |k| k.3.clone())
}

/// The first planned posture of [`model_of`]'s model that could not be committed, or whose COM
/// jumps too much at a change of phase ([`crate::model::objective::PlanBreach`]; `None` when
/// every one can, or the rule plans nothing), found once per process.
pub fn plan_breach_of(walker: &Walker, gait: &GaitParams, rule: ComRule) -> Option<PlanBreach> {
    verdict_of(walker, gait, rule).breach
}

/// The largest change of any joint angle from one planned frame to the next, rad (0 for a rule
/// that plans nothing): found in the same pass as [`plan_breach_of`].
pub fn plan_fastest_step_of(walker: &Walker, gait: &GaitParams, rule: ComRule) -> f64 {
    verdict_of(walker, gait, rule).fastest_step
}

fn verdict_of(walker: &Walker, gait: &GaitParams, rule: ComRule) -> PlanVerdict {
    known(walker, gait, rule, |k| *k.4.get_or_insert_with(|| crate::model::objective::plan_verdict(&k.3)))
}

/// The bytes that hand this configuration's planned model to the agents it starts (`None` when
/// it plans nothing): see [`Handover`].
pub fn handover(cfg: &RunConfig) -> Option<Vec<u8>> {
    let (w, g, rule) = (&cfg.walker, &cfg.gait, cfg.stability.rule());
    let plan = model_of(w, g, rule).plan.ok()?;
    encode(w, g, rule, &plan, verdict_of(w, g, rule))
}

fn encode(
    w: &Walker,
    g: &GaitParams,
    rule: ComRule,
    plan: &crate::model::plan::Plan,
    verdict: PlanVerdict,
) -> Option<Vec<u8>> {
    postcard::to_allocvec(&Handover { key: key_of(w, g, rule), plan: plan.clone(), verdict }).ok()
}

/// Takes a planned model handed by the launcher ([`handover`]'s bytes), for the configuration
/// this process is about to load. Bytes that do not decode are an error (nothing is taken).
pub fn receive_handover(bytes: &[u8]) -> Result<(), String> {
    let h: Handover = postcard::from_bytes(bytes).map_err(|e| format!("the handed plan does not decode: {e}"))?;
    *HANDED.lock().unwrap_or_else(|e| e.into_inner()) = Some(h);
    Ok(())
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

    /// A handed plan is what the agent's model takes, for exactly the inputs it was made for:
    /// any other configuration plans its own walk, and bytes that do not decode are refused.
    #[test]
    fn a_handed_plan_is_taken_only_by_the_configuration_it_was_made_for() {
        // Gaits no other test asks for: this process has made no model of them yet.
        let cfg = crate::config::parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n", "t").unwrap();
        let (w, rule) = (&cfg.walker, cfg.stability.rule());
        assert!(matches!(rule, ComRule::Planned { .. }));
        let handed = GaitParams { steps: 7, ..cfg.gait };
        let other = GaitParams { steps: 6, ..cfg.gait };
        let mut plan = (*Model::new(w.clone(), handed, rule).plan.unwrap()).clone();
        // Marked, to tell the handed plan from one made here.
        plan.pelvis_z += 1e-3;
        assert!(receive_handover(b"not a plan").is_err());
        receive_handover(&encode(w, &handed, rule, &plan, PlanVerdict::default()).unwrap()).unwrap();
        let own = model_of(w, &other, rule);
        assert_eq!(own.plan, Model::new(w.clone(), other, rule).plan, "another gait plans its own walk");
        assert!(!handed_plan_taken() && handed_plan_unused());
        assert_eq!(*model_of(w, &handed, rule).plan.unwrap(), plan);
        assert!(handed_plan_taken() && !handed_plan_unused());
        assert_eq!(plan_breach_of(w, &handed, rule), None, "the handed verdict");
    }
}
