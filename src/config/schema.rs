//! The TOML schema: the file as the user writes it (serde, `deny_unknown_fields`), with every
//! default. [`super::resolve`] validates it into a [`super::RunConfig`].

use serde::{Deserialize, Serialize};

use crate::model::gait::FirstSwing;
use crate::model::walker::{ComFractions, LengthFractions, MassFractions};
use crate::search::pso::{PsoParams, PsoVariant, Topology};

/// The TOML file as written by the user.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// Run seed: one seed gives one gait.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The walker's body.
    #[serde(default)]
    pub walker: WalkerConfig,
    /// The joint swarms' PSO.
    #[serde(default)]
    pub swarm: SwarmConfig,
    /// The walking cycle.
    #[serde(default)]
    pub gait: GaitConfig,
    /// Which programs run the agents, and how they are supervised.
    #[serde(default)]
    pub launch: LaunchConfig,
    /// Which stability rule vetoes postures.
    #[serde(default)]
    pub stability: StabilityConfig,
    /// How the coordinator settles the commands of several controllers on one joint.
    #[serde(default)]
    pub arbitration: ArbitrationConfig,
    /// Controller agents besides the joint swarms (`[[controller]]`).
    #[serde(default, rename = "controller")]
    pub controllers: Vec<ControllerConfig>,
    /// The servo driving each joint on a robot (`[servo.l_knee_pitch]` …: `id`, `centre`,
    /// `direction`, `units_per_rad`, `range`, `max_speed_deg_s`), for `iziman export --to servo`.
    /// A joint left out gets a Dynamixel AX-12 (0–1023 over 300°, centre 512, 354°/s) with ids 1
    /// to 10 in the order l_hip_roll, l_hip_pitch, l_knee_pitch, l_ankle_pitch, l_ankle_roll, then
    /// the right leg.
    #[serde(default)]
    pub servo: std::collections::BTreeMap<String, crate::config::servo::Servo>,
}

/// The `[stability]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct StabilityConfig {
    /// `"planned"` (the default): the walk planned ahead, its zero-moment point on the feet at
    /// its own timing; `"static"`: the paper's rule, the COM projection inside the support
    /// polygon (docs/INVARIANTS.md); `"zmp"`: the cart-table ZMP judged frame by frame, without a plan.
    pub model: StabilityModel,
    /// Gravity of the walker's world, m/s²: the plan's cart-table model, the ZMP columns, `iziman
    /// check`, the exported models and `iziman sim` all use it.
    pub gravity_m_s2: f64,
}

impl Default for StabilityConfig {
    fn default() -> Self {
        Self { model: StabilityModel::Planned, gravity_m_s2: 9.81 }
    }
}

/// Which stability agent judges the postures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum StabilityModel {
    /// Static stability: the COM particle (the paper's P*.0).
    Static,
    /// Dynamic stability: the cart-table zero-moment point, judged frame by frame.
    Zmp,
    /// Dynamic stability over a walk planned ahead: footsteps, timing from the body, the COM path
    /// that keeps the cart-table ZMP on its reference, postures projected onto that path.
    Planned,
}

impl StabilityModel {
    /// The built-in program of this model.
    pub fn program(self) -> &'static str {
        match self {
            StabilityModel::Static => "iziman-stability",
            StabilityModel::Zmp | StabilityModel::Planned => "iziman-zmp",
        }
    }
}

/// The `[arbitration]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ArbitrationConfig {
    /// Commands for one joint that differ by at most this much in every coordinate agree and
    /// are merged (their mean), degrees.
    pub tolerance_deg: f64,
    /// The rank of the built-in joint swarms among the controllers (1 is the highest).
    pub swarm_rank: u32,
}

impl Default for ArbitrationConfig {
    fn default() -> Self {
        Self { tolerance_deg: 0.5, swarm_rank: 10 }
    }
}

/// One `[[controller]]` entry: a controller agent in its own process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// A name for traces and reports (letters, digits, `-`, `_`).
    pub name: String,
    /// What it commands: a joint (`l_knee`, …), a leg (`left_leg`, `right_leg`) or `walker`.
    pub claims: String,
    /// Program and arguments; a program without a `/` is looked up beside `iziman`.
    pub command: Vec<String>,
    /// Its rank: where commands disagree, the lower number wins (1 is the highest).
    pub rank: u32,
    /// A command later than this counts as missing, ms (default `launch.deadline_ms`).
    #[serde(default)]
    pub deadline_ms: Option<u64>,
}

/// The `[launch]` section: the program (and arguments) of each role, deadlines and the restart
/// policy. A program without a `/` is looked up beside the `iziman` executable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LaunchConfig {
    /// A reply later than this, in milliseconds, counts as a dead agent; a coordinator that sends
    /// the launcher nothing for ten of these counts as hung.
    pub deadline_ms: u64,
    /// At most this many restarts within `restart_window_s`; one more stops the run.
    pub max_restarts: usize,
    /// The window of the restart policy, seconds.
    pub restart_window_s: f64,
    /// After `Stop`, how long agents get to exit before SIGTERM, then again before SIGKILL, ms.
    pub grace_ms: u64,
    /// How long every agent gets to say hello at start (or after a restart), ms.
    pub ready_timeout_ms: u64,
    /// After it handled a message, how long an agent process (and the coordinator, waiting for a
    /// reply) keeps polling its inbox before it sleeps on its listener, µs; between polls it yields
    /// its core to whatever else may run there. A message that comes within it is seen in about
    /// a microsecond, where a wake-up costs about 70 µs across cores here (BENCHMARKS.md, "Polling
    /// before sleeping"). 0: sleep at once; on a machine shared with busy work, 0 with `pin =
    /// "one-core"` is the faster setting (BENCHMARKS.md, "The stability agent beside the right
    /// leg"). The walk is the same bytes whatever the value.
    pub spin_us: u64,
    /// Across processes, whether the coordinator asks the next frame's first stage of swarms while
    /// the stability agent judges the frame before (their work overlaps; a veto throws the early
    /// answers away), instead of after its verdict (docs/ALGORITHM.md item 11, "Asking ahead"). Nothing is
    /// committed before its verdict either way, and the walk is the same bytes.
    pub ask_ahead: bool,
    /// Where the searches run. `"one-core"`: every agent process on the core the launcher starts
    /// on (a same-core wake-up costs a few microseconds, one across cores about 70), and in one
    /// process a single thread. `"legs"`: each leg's swarms on a core of their own, so the two
    /// legs' chains search at the same time: the coordinator on the launcher's core with the
    /// swinging leg's swarms, the support leg's on the other, the stability agent beside the
    /// coordinator in double support and beside the support leg in single support (agents that
    /// sleep at once stay where they started: the left leg's beside the coordinator); in one
    /// process, a second thread for the other leg's search. `"none"`: the kernel places the
    /// processes (two threads in one process). `"auto"` (the default): `"legs"` when there are
    /// two cores or more and a swarm's request is large enough for the second core to pay for
    /// its wake-ups (ARCHITECTURE.md, "Two legs, two cores"; BENCHMARKS.md), else `"one-core"`.
    /// The walk is the same bytes in every placement.
    pub pin: Pinning,
    /// Program and arguments of the joint swarms.
    pub swarm: Vec<String>,
    /// Program and arguments of the stability agent; empty (the default) runs the built-in agent
    /// of `[stability] model`.
    pub stability: Vec<String>,
    /// Program and arguments of the coordinator.
    pub coordinator: Vec<String>,
    /// Per-joint overrides of `swarm`, by joint name (`l_hip`, `l_knee`, … `r_ankle`).
    pub joints: std::collections::BTreeMap<String, Vec<String>>,
}

impl Default for LaunchConfig {
    fn default() -> Self {
        Self {
            deadline_ms: 2000,
            max_restarts: 3,
            restart_window_s: 60.0,
            grace_ms: 500,
            ready_timeout_ms: 10_000,
            spin_us: 1000,
            ask_ahead: true,
            pin: Pinning::Auto,
            swarm: vec!["iziman-swarm".into()],
            stability: Vec::new(),
            coordinator: vec!["iziman-coordinator".into()],
            joints: Default::default(),
        }
    }
}

/// CPU placement of the agent processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Pinning {
    /// `Legs` for large searches on two cores or more, else `OneCore`.
    Auto,
    /// Every agent on the core the launcher started on; one thread in one process.
    OneCore,
    /// Each leg's swarms on a core of their own; two threads in one process.
    Legs,
    /// Wherever the kernel puts them.
    None,
}

fn default_seed() -> u64 {
    1
}

/// Walker body: height, mass and Winter's anthropometric fractions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WalkerConfig {
    /// Body height in metres.
    pub height_m: f64,
    /// Body mass in kilograms.
    pub mass_kg: f64,
    /// Segment lengths as fractions of the height.
    #[serde(default)]
    pub lengths: LengthFractions,
    /// Segment masses as fractions of the body mass.
    #[serde(default)]
    pub masses: MassFractions,
    /// Where each segment's centre of mass sits along it.
    #[serde(default)]
    pub com: ComFractions,
    /// Joint limits in degrees, `[min, max]`.
    #[serde(default)]
    pub limits: JointLimitsDeg,
}

impl Default for WalkerConfig {
    fn default() -> Self {
        Self {
            height_m: 0.40,
            mass_kg: 1.7,
            lengths: LengthFractions::default(),
            masses: MassFractions::default(),
            com: ComFractions::default(),
            limits: JointLimitsDeg::default(),
        }
    }
}

/// Joint limits in degrees (anatomical conventions: docs/RUNDIR.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct JointLimitsDeg {
    /// Hip flexion (+) / extension (−).
    pub hip_pitch: [f64; 2],
    /// Hip abduction (+) / adduction (−).
    pub hip_roll: [f64; 2],
    /// Knee flexion, 0 = straight.
    pub knee_pitch: [f64; 2],
    /// Ankle dorsiflexion (+) / plantarflexion (−).
    pub ankle_pitch: [f64; 2],
    /// Ankle eversion (+) / inversion (−).
    pub ankle_roll: [f64; 2],
}

impl Default for JointLimitsDeg {
    fn default() -> Self {
        Self {
            hip_pitch: [-30.0, 120.0],
            hip_roll: [-30.0, 45.0],
            knee_pitch: [0.0, 140.0],
            ankle_pitch: [-50.0, 30.0],
            ankle_roll: [-25.0, 25.0],
        }
    }
}

/// The joint swarms' PSO parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SwarmConfig {
    /// Search particles per joint swarm (the memory particle comes on top).
    pub particles: usize,
    /// PSO iterations per frame (`n1` of Fig. 4a).
    pub iterations: usize,
    /// Exchange rounds per frame: the iterations are split evenly between them, and after each
    /// round every swarm's best travels up the hierarchy.
    pub rounds: usize,
    /// Velocity update variant.
    pub variant: PsoVariant,
    /// Inertia weight `w` (inertia variant).
    pub inertia: f64,
    /// Constriction factor `χ` (constriction variant).
    pub chi: f64,
    /// Personal coefficient `c1`.
    pub c1: f64,
    /// Social coefficient `c2`.
    pub c2: f64,
    /// Neighbourhood topology.
    pub topology: Topology,
    /// Joint speed the search may use, degrees per second: the half-width of a swarm's search box
    /// is `search_speed_deg_s · dt`. Defaults to 0.4 · `gait.max_joint_speed_deg_s`, which keeps
    /// the joints derived by closure within the speed limit too, and under the planned rule to at
    /// most half the plan's fastest joint speed (a wider box only spreads the swarm off the plan).
    pub search_speed_deg_s: Option<f64>,
    /// Iterations in a row that find no better best and end a swarm's share of a round early
    /// (0: every iteration runs). Defaults to 1 under the planned rule (where the stability
    /// agent moves the searched posture onto the plan, so the search's last digits never reach
    /// the committed one) and to 0 under the others (the paper's `n1` iterations).
    pub stall_iterations: Option<usize>,
    /// A frame's search ends after a round that moved no joint of the completed posture (as the
    /// stability rule completes it) by this many degrees or more since the round before, the
    /// round before the first being the start (0: every round runs). Defaults to 1e-6 under the
    /// planned rule and to 0 under the others.
    pub settle_deg: Option<f64>,
}

impl Default for SwarmConfig {
    fn default() -> Self {
        let p = PsoParams::default();
        Self {
            particles: 20,
            iterations: 20,
            rounds: 4,
            variant: p.variant,
            inertia: p.inertia,
            chi: p.chi,
            c1: p.c1,
            c2: p.c2,
            topology: p.topology,
            search_speed_deg_s: None,
            stall_iterations: None,
            settle_deg: None,
        }
    }
}

/// The walking cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {
    /// Number of steps (swing phases), `n2` of Fig. 4a.
    pub steps: usize,
    /// Step length in metres: the forward distance between the two ankles at each footfall.
    /// Defaults to 0.1 · height (0.15 · height under the planned rule).
    pub step_length_m: Option<f64>,
    /// Walking speed in m/s (the planned rule): with the step length it sets the step period.
    /// Give this or `froude`, not both.
    pub speed_m_s: Option<f64>,
    /// Walking speed as a Froude number `v² / (g · leg length)`; defaults to 0.019 (0.42 m/s
    /// for a 1.75 m walker, 0.20 m/s for a 0.40 m one).
    pub froude: Option<f64>,
    /// Share of each step spent in double support (the planned rule). Defaults to 0.25.
    pub double_support_share: f64,
    /// Swing foot clearance above the ground in metres. Defaults to 0.04 · height (0.025 · height
    /// under the planned rule).
    pub clearance_m: Option<f64>,
    /// Time between frames, seconds. Defaults to 0.02 (0.02 · √(height / 1.75 m) under the
    /// planned rule).
    pub dt_s: Option<f64>,
    /// Minimum stability margin in metres. Defaults to 0.1 · foot breadth.
    pub min_margin_m: Option<f64>,
    /// Largest joint speed between frames, degrees per second. Defaults to 300
    /// (300 · √(1.75 m / height) under the planned rule).
    pub max_joint_speed_deg_s: Option<f64>,
    /// Largest joint acceleration, degrees per second² (the planned rule). Defaults to
    /// 8000 · (1.75 m / height), about the peak knee acceleration of human walking.
    pub max_joint_accel_deg_s2: Option<f64>,
    /// Largest COM acceleration at a change of phase, m/s² (the jump of the COM velocity is at
    /// most this times `dt`). Defaults to half of gravity.
    pub max_com_accel_m_s2: Option<f64>,
    /// Largest vertical speed of a swing sole at touchdown, m/s. Defaults to 0.05 · √(g · height).
    pub max_touchdown_speed_m_s: Option<f64>,
    /// Knee flexion of the standing posture, degrees; sets the pelvis height the walk keeps.
    /// Defaults to 40 (30 under the planned rule).
    pub stance_knee_deg: Option<f64>,
    /// Which foot steps first.
    pub first_swing: FirstSwing,
    /// A phase that has not finished after this many committed frames stops the run (stall).
    pub max_phase_frames: usize,
    /// How many times a vetoed frame is searched again before the walker holds its posture.
    pub max_retries: usize,
    /// Weight of the human-likeness (imitation) term, from 0 to 1 (the planned rule): how far the
    /// plan's free motions — the feet rolling over heel and toe in double support, the swing
    /// foot's pitch and path — follow the normative gait. 0, the default, is the plain swarm gait.
    pub imitation: f64,
    /// With rolling feet (`imitation` above 0): how steep the trailing sole's toe-down pitch
    /// becomes, as a share of the normative foot's steepest pitch after toe-off (about −71°).
    /// Steeper pushes off more like a person's ankle and asks more of the support; see
    /// docs/HUMAN.md for the trade, measured.
    pub toe_off_share: f64,
    /// With rolling feet: where in the swing the trailing sole is steepest, as a share of the
    /// swing (from lift-off). Earlier puts the ankle's plantarflexion nearer toe-off, as a
    /// person's is.
    pub steepest_in_swing: f64,
    /// Whether the trunk (head, arms and trunk) turns about the vertical through the pelvis,
    /// against the moment about the vertical that the legs' motion asks of the ground, as a
    /// person's trunk and arms do: the walk's soles then need less friction to hold it (the
    /// human-like walk's rolling feet slip less). Written as `trajectory.csv`'s `trunk_yaw` and
    /// played by `iziman sim` and exported (`iziman export`) on a waist yaw joint.
    /// Moves no written point. Defaults to false.
    pub trunk_counter_rotation: bool,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            steps: 10,
            step_length_m: None,
            speed_m_s: None,
            froude: None,
            double_support_share: 0.25,
            clearance_m: None,
            dt_s: None,
            min_margin_m: None,
            max_joint_speed_deg_s: None,
            max_joint_accel_deg_s2: None,
            max_com_accel_m_s2: None,
            max_touchdown_speed_m_s: None,
            stance_knee_deg: None,
            first_swing: FirstSwing::Left,
            max_phase_frames: 400,
            max_retries: 3,
            imitation: 0.0,
            toe_off_share: 0.5,
            steepest_in_swing: 0.25,
            trunk_counter_rotation: false,
        }
    }
}
