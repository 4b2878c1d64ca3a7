//! The run configuration: the TOML schema (serde, `deny_unknown_fields`) and its validation into
//! the resolved parameters the engine uses ([`RunConfig`]).
//!
//! Every length a user may leave out defaults to a fraction of the walker's height, so one file
//! scales from a 0.40 m Bioloid to a 1.75 m human. Validation names the field, the value and what
//! was expected; nothing here does I/O except [`load`].

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::walker::Walker;

/// Why a configuration was refused. Every variant is a user error (exit code 2 at the binary).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration {path:?}: {source}")]
    Io {
        /// The path given by the user.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema (unknown field, wrong type, ...).
    #[error("invalid configuration {path:?}: {message}")]
    Parse {
        /// The path given by the user.
        path: String,
        /// The parser's message, which names the field.
        message: String,
    },
    /// A value is out of its range.
    #[error("invalid {field} {value}: {expected}")]
    Invalid {
        /// Dotted path of the field, e.g. `walker.height_m`.
        field: String,
        /// The offending value as the user wrote it.
        value: String,
        /// What was expected.
        expected: String,
    },
}

fn invalid(field: &str, value: impl std::fmt::Display, expected: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { field: field.to_string(), value: value.to_string(), expected: expected.into() }
}

/// The TOML file as written by the user.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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
}

/// The `[stability]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StabilityConfig {
    /// `"static"`: the COM projection stays inside the support polygon (GAIT.md); `"zmp"`: the
    /// zero-moment point of the cart-table model at the walk's own timing does.
    pub model: StabilityModel,
    /// Gravity for the cart-table model, m/s².
    pub gravity_m_s2: f64,
}

impl Default for StabilityConfig {
    fn default() -> Self {
        Self { model: StabilityModel::Static, gravity_m_s2: 9.81 }
    }
}

/// Which stability agent judges the postures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StabilityModel {
    /// Static stability: the COM particle (the paper's P*.0).
    Static,
    /// Dynamic stability: the cart-table zero-moment point.
    Zmp,
}

impl StabilityModel {
    /// The built-in program of this model.
    pub fn program(self) -> &'static str {
        match self {
            StabilityModel::Static => "iziman-stability",
            StabilityModel::Zmp => "iziman-zmp",
        }
    }
}

/// The `[arbitration]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// A validated controller.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSpec {
    /// Its name.
    pub name: String,
    /// The joints it claims.
    pub claims: crate::protocol::JointMask,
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

/// The `[launch]` section: the program (and arguments) of each role, deadlines and the restart
/// policy. A program without a `/` is looked up beside the `iziman` executable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaunchConfig {
    /// A reply later than this, in milliseconds, counts as a dead agent.
    pub deadline_ms: u64,
    /// At most this many restarts within `restart_window_s`; one more stops the run.
    pub max_restarts: usize,
    /// The window of the restart policy, seconds.
    pub restart_window_s: f64,
    /// After `Stop`, how long agents get to exit before SIGTERM, then again before SIGKILL, ms.
    pub grace_ms: u64,
    /// How long every agent gets to say hello at start (or after a restart), ms.
    pub ready_timeout_ms: u64,
    /// Where the agents run: `"one-core"` pins every agent to the core the launcher starts on
    /// (the protocol asks one agent at a time, so nothing runs in parallel to lose, and a
    /// same-core wake-up costs a few microseconds instead of about 70); `"none"` lets the kernel
    /// place them.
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
            pin: Pinning::OneCore,
            swarm: vec!["iziman-swarm".into()],
            stability: Vec::new(),
            coordinator: vec!["iziman-coordinator".into()],
            joints: Default::default(),
        }
    }
}

/// CPU placement of the agent processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pinning {
    /// Every agent on the core the launcher started on.
    OneCore,
    /// Wherever the kernel puts them.
    None,
}

fn default_seed() -> u64 {
    1
}

/// Walker body: height, mass and Winter's fractions (GAIT.md tables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// Segment lengths as fractions of the body height (Winter; GAIT.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LengthFractions {
    /// Foot length, heel to toe (eq. 1).
    pub foot_length: f64,
    /// Foot breadth (eq. 2).
    pub foot_breadth: f64,
    /// Shank, knee to ankle (eq. 3).
    pub shank: f64,
    /// Thigh, hip to knee (0.53 − 0.246 − 0.039).
    pub thigh: f64,
    /// Ankle height above the sole.
    pub ankle_height: f64,
    /// Inter-hip distance, hip centre to hip centre (eq. 5).
    pub inter_hip: f64,
    /// Head-arms-trunk, pelvis to neck.
    pub hat: f64,
    /// Where the ankle's ground projection lies along the sole, as a fraction of the foot length
    /// from the heel.
    pub ankle_from_heel: f64,
}

impl Default for LengthFractions {
    fn default() -> Self {
        Self {
            foot_length: 0.152,
            foot_breadth: 0.055,
            shank: 0.246,
            thigh: 0.245,
            ankle_height: 0.039,
            inter_hip: 0.191,
            hat: 0.288,
            ankle_from_heel: 0.25,
        }
    }
}

/// Segment masses as fractions of the body mass (Winter).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassFractions {
    /// Head, arms and trunk.
    pub hat: f64,
    /// Each thigh.
    pub thigh: f64,
    /// Each shank.
    pub shank: f64,
    /// Each foot.
    pub foot: f64,
}

impl Default for MassFractions {
    fn default() -> Self {
        Self { hat: 0.678, thigh: 0.100, shank: 0.0465, foot: 0.0145 }
    }
}

/// Position of each segment's centre of mass along the segment, from its proximal end (Winter).
/// The foot's centre is the centroid of ankle, heel and toe and has no fraction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ComFractions {
    /// Along pelvis → neck.
    pub hat: f64,
    /// Along hip → knee.
    pub thigh: f64,
    /// Along knee → ankle.
    pub shank: f64,
}

impl Default for ComFractions {
    fn default() -> Self {
        Self { hat: 0.626, thigh: 0.433, shank: 0.433 }
    }
}

/// Joint limits in degrees (anatomical conventions of GAIT.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

/// Which form of the velocity update (eq. 6) the swarms use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PsoVariant {
    /// `v ← w·v + c1·r1·(p − x) + c2·r2·(g − x)` (Shi and Eberhart).
    Inertia,
    /// `v ← χ·(v + c1·r1·(p − x) + c2·r2·(g − x))` (Clerc and Kennedy).
    Constriction,
}

/// Which particles a particle's neighbourhood best (`p_lbest` of eq. 6) is taken over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Topology {
    /// Every particle sees the whole swarm.
    Global,
    /// Each particle sees itself and its two ring neighbours.
    Ring,
}

/// The joint swarms' PSO parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
    /// the joints derived by closure within the speed limit too.
    pub search_speed_deg_s: Option<f64>,
}

impl Default for SwarmConfig {
    fn default() -> Self {
        Self {
            particles: 20,
            iterations: 20,
            rounds: 4,
            variant: PsoVariant::Constriction,
            inertia: 0.7298,
            chi: 0.7298,
            c1: 1.49618,
            c2: 1.49618,
            topology: Topology::Global,
            search_speed_deg_s: None,
        }
    }
}

/// Which leg swings first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FirstSwing {
    /// The left foot steps first.
    Left,
    /// The right foot steps first.
    Right,
}

/// The walking cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {
    /// Number of steps (swing phases), `n2` of Fig. 4a.
    pub steps: usize,
    /// Step length in metres: the forward distance between the two ankles at each footfall.
    /// Defaults to 0.1 · height.
    pub step_length_m: Option<f64>,
    /// Swing foot clearance above the ground in metres. Defaults to 0.04 · height.
    pub clearance_m: Option<f64>,
    /// Time between frames, seconds.
    pub dt_s: f64,
    /// Minimum stability margin in metres. Defaults to 0.1 · foot breadth.
    pub min_margin_m: Option<f64>,
    /// Largest joint speed between frames, degrees per second.
    pub max_joint_speed_deg_s: f64,
    /// Knee flexion of the standing posture, degrees; sets the pelvis height the walk keeps.
    pub stance_knee_deg: f64,
    /// Which foot steps first.
    pub first_swing: FirstSwing,
    /// A phase that has not finished after this many committed frames stops the run (stall).
    pub max_phase_frames: usize,
    /// How many times a vetoed frame is searched again before the walker holds its posture.
    pub max_retries: usize,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            steps: 10,
            step_length_m: None,
            clearance_m: None,
            dt_s: 0.02,
            min_margin_m: None,
            max_joint_speed_deg_s: 300.0,
            stance_knee_deg: 40.0,
            first_swing: FirstSwing::Left,
            max_phase_frames: 400,
            max_retries: 3,
        }
    }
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
    pub pso: crate::pso::PsoParams,
    /// Search box half-width per frame, radians.
    pub search_step_rad: f64,
}

impl SwarmParams {
    /// Iterations each swarm runs per exchange round.
    pub fn iterations_per_round(&self) -> usize {
        self.iterations / self.rounds
    }
}

/// Resolved gait parameters (SI units, radians).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GaitParams {
    /// Number of steps.
    pub steps: usize,
    /// Step length, m.
    pub step_length: f64,
    /// Swing clearance, m.
    pub clearance: f64,
    /// Frame period, s.
    pub dt: f64,
    /// Minimum margin, m.
    pub min_margin: f64,
    /// Joint speed limit, rad/s.
    pub max_joint_speed: f64,
    /// Knee flexion of the stance, rad.
    pub stance_knee: f64,
    /// First swing leg.
    pub first_swing: FirstSwing,
    /// Stall limit per phase.
    pub max_phase_frames: usize,
    /// Retries after a veto.
    pub max_retries: usize,
}

impl GaitParams {
    /// Largest change of any joint angle between two frames, rad.
    pub fn max_joint_step(&self) -> f64 {
        self.max_joint_speed * self.dt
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
    /// The file as written (for the summary).
    pub file: ConfigFile,
}

impl RunConfig {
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

fn claims_of(field: &str, claims: &str) -> Result<crate::protocol::JointMask, ConfigError> {
    use crate::kinematics::{JointId, Side};
    use crate::protocol::JointMask;
    let leg = |side: Side| JointId::ALL.into_iter().filter(|j| j.side == side).fold(JointMask::NONE, JointMask::with);
    match claims {
        "walker" => Ok(JointMask::ALL),
        "left_leg" => Ok(leg(Side::Left)),
        "right_leg" => Ok(leg(Side::Right)),
        j => JointId::ALL.into_iter().find(|id| id.name() == j).map(JointMask::of).ok_or_else(|| {
            invalid(
                field,
                format!("{j:?}"),
                "must be walker, left_leg, right_leg or a joint: l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle",
            )
        }),
    }
}

fn controllers(file: &ConfigFile, deadline_ms: u64) -> Result<(Vec<ControllerSpec>, Arbitration), ConfigError> {
    let a = &file.arbitration;
    if !(a.tolerance_deg.is_finite() && (0.0..=45.0).contains(&a.tolerance_deg)) {
        return Err(invalid("arbitration.tolerance_deg", a.tolerance_deg, "must be from 0 to 45 degrees"));
    }
    if a.swarm_rank == 0 {
        return Err(invalid("arbitration.swarm_rank", a.swarm_rank, "must be 1 or more (1 is the highest rank)"));
    }
    if file.controllers.len() > MAX_CONTROLLERS {
        return Err(invalid(
            "controller",
            format!("{} entries", file.controllers.len()),
            format!("at most {MAX_CONTROLLERS} controllers"),
        ));
    }
    let mut out: Vec<ControllerSpec> = Vec::new();
    for (i, c) in file.controllers.iter().enumerate() {
        let f = |k: &str| format!("controller[{i}].{k}");
        let ok_name = !c.name.is_empty()
            && c.name.len() <= 32
            && c.name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
        if !ok_name {
            return Err(invalid(&f("name"), format!("{:?}", c.name), "must be 1 to 32 letters, digits, - or _"));
        }
        if c.name == "swarm" || out.iter().any(|o| o.name == c.name) {
            return Err(invalid(&f("name"), format!("{:?}", c.name), "must be unique and not \"swarm\""));
        }
        let claims = claims_of(&f("claims"), &c.claims)?;
        if c.command.is_empty() || c.command[0].is_empty() {
            return Err(invalid(&f("command"), format!("{:?}", c.command), "must name a program, then its arguments"));
        }
        if c.rank == 0 {
            return Err(invalid(&f("rank"), c.rank, "must be 1 or more (1 is the highest rank)"));
        }
        if c.rank == a.swarm_rank {
            return Err(invalid(
                &f("rank"),
                c.rank,
                format!("must differ from arbitration.swarm_rank ({}): ranks settle disagreements", a.swarm_rank),
            ));
        }
        if let Some(o) = out.iter().find(|o| o.rank == c.rank) {
            return Err(invalid(&f("rank"), c.rank, format!("must differ from controller {:?}'s rank", o.name)));
        }
        let deadline = c.deadline_ms.unwrap_or(deadline_ms);
        if !(10..=600_000).contains(&deadline) {
            return Err(invalid(&f("deadline_ms"), deadline, "must be from 10 to 600000 ms"));
        }
        out.push(ControllerSpec {
            name: c.name.clone(),
            claims,
            command: c.command.clone(),
            rank: c.rank,
            deadline_ms: deadline,
        });
    }
    Ok((out, Arbitration { tolerance: a.tolerance_deg.to_radians(), swarm_rank: a.swarm_rank }))
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<RunConfig, ConfigError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: shown.clone(), source })?;
    parse(&text, &shown)
}

/// Parses and validates configuration text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<RunConfig, ConfigError> {
    let file: ConfigFile = toml::from_str(text)
        .map_err(|e| ConfigError::Parse { path: origin.to_string(), message: e.to_string().trim_end().to_string() })?;
    resolve(file)
}

fn positive(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(invalid(field, v, "must be a finite number > 0")) }
}

fn fraction(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() && v > 0.0 && v < 1.0 { Ok(v) } else { Err(invalid(field, v, "must be a fraction in (0, 1)")) }
}

fn limit_pair(field: &str, v: [f64; 2]) -> Result<[f64; 2], ConfigError> {
    let ok = v.iter().all(|x| x.is_finite() && x.abs() <= 180.0) && v[0] < v[1];
    if ok {
        Ok([v[0].to_radians(), v[1].to_radians()])
    } else {
        Err(invalid(
            field,
            format!("[{}, {}]", v[0], v[1]),
            "must be [min, max] in degrees with -180 <= min < max <= 180",
        ))
    }
}

fn count(field: &str, v: usize, min: usize, max: usize) -> Result<usize, ConfigError> {
    if (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(invalid(field, v, format!("must be an integer from {min} to {max}")))
    }
}

/// Validates a parsed file into a [`RunConfig`].
pub fn resolve(file: ConfigFile) -> Result<RunConfig, ConfigError> {
    let w = &file.walker;
    let height = positive("walker.height_m", w.height_m)?;
    if height > 5.0 {
        return Err(invalid("walker.height_m", height, "must be at most 5 m"));
    }
    let mass = positive("walker.mass_kg", w.mass_kg)?;
    let l = &w.lengths;
    for (name, v) in [
        ("foot_length", l.foot_length),
        ("foot_breadth", l.foot_breadth),
        ("shank", l.shank),
        ("thigh", l.thigh),
        ("ankle_height", l.ankle_height),
        ("inter_hip", l.inter_hip),
        ("hat", l.hat),
        ("ankle_from_heel", l.ankle_from_heel),
    ] {
        fraction(&format!("walker.lengths.{name}"), v)?;
    }
    if l.inter_hip <= l.foot_breadth {
        return Err(invalid(
            "walker.lengths.inter_hip",
            l.inter_hip,
            format!("must exceed walker.lengths.foot_breadth ({}) so the feet stand apart", l.foot_breadth),
        ));
    }
    let m = &w.masses;
    for (name, v) in [("hat", m.hat), ("thigh", m.thigh), ("shank", m.shank), ("foot", m.foot)] {
        fraction(&format!("walker.masses.{name}"), v)?;
    }
    let total = m.hat + 2.0 * (m.thigh + m.shank + m.foot);
    if (total - 1.0).abs() > 0.01 {
        return Err(invalid(
            "walker.masses",
            format!("sum {total:.4}"),
            "hat + 2·(thigh + shank + foot) must be 1 (within 0.01)",
        ));
    }
    let c = &w.com;
    for (name, v) in [("hat", c.hat), ("thigh", c.thigh), ("shank", c.shank)] {
        fraction(&format!("walker.com.{name}"), v)?;
    }
    let lim = &w.limits;
    let limits = crate::walker::JointLimits {
        hip_pitch: limit_pair("walker.limits.hip_pitch", lim.hip_pitch)?,
        hip_roll: limit_pair("walker.limits.hip_roll", lim.hip_roll)?,
        knee_pitch: limit_pair("walker.limits.knee_pitch", lim.knee_pitch)?,
        ankle_pitch: limit_pair("walker.limits.ankle_pitch", lim.ankle_pitch)?,
        ankle_roll: limit_pair("walker.limits.ankle_roll", lim.ankle_roll)?,
    };
    let walker = Walker::new(height, mass, *l, *m, *c, limits);

    let g = &file.gait;
    let steps = count("gait.steps", g.steps, 1, 10_000)?;
    let dt = positive("gait.dt_s", g.dt_s)?;
    if dt > 1.0 {
        return Err(invalid("gait.dt_s", dt, "must be at most 1 s"));
    }
    let max_joint_speed_deg = positive("gait.max_joint_speed_deg_s", g.max_joint_speed_deg_s)?;
    let stance_knee_deg = g.stance_knee_deg;
    // Straighter, and the swing leg cannot reach forward from the stance height; more crouched,
    // and the ankles run into their dorsiflexion limit while the COM shifts (measured: 50° stalls).
    if !(stance_knee_deg.is_finite() && (30.0..=45.0).contains(&stance_knee_deg)) {
        return Err(invalid("gait.stance_knee_deg", stance_knee_deg, "must be from 30 to 45 degrees"));
    }
    let [klo, khi] = lim.knee_pitch;
    if stance_knee_deg <= klo || stance_knee_deg >= khi {
        return Err(invalid(
            "gait.stance_knee_deg",
            stance_knee_deg,
            format!("must lie strictly inside walker.limits.knee_pitch [{klo}, {khi}]"),
        ));
    }
    // The standing posture (feet under the hips, knees at the stance flexion) must itself be
    // within the joint limits, or not even frame 0 is valid.
    {
        let k = stance_knee_deg.to_radians();
        let hip = (walker.shank * k.sin()).atan2(walker.thigh + walker.shank * k.cos());
        for (field, value, range) in [
            ("walker.limits.hip_pitch", hip, walker.limits.hip_pitch),
            ("walker.limits.ankle_pitch", k - hip, walker.limits.ankle_pitch),
            ("walker.limits.hip_roll", 0.0, walker.limits.hip_roll),
            ("walker.limits.ankle_roll", 0.0, walker.limits.ankle_roll),
        ] {
            if value < range[0] || value > range[1] {
                return Err(invalid(
                    field,
                    format!("[{:.1}, {:.1}]", range[0].to_degrees(), range[1].to_degrees()),
                    format!(
                        "must contain the standing posture's {:.1}° (gait.stance_knee_deg {stance_knee_deg})",
                        value.to_degrees()
                    ),
                ));
            }
        }
    }
    let step_length = match g.step_length_m {
        Some(v) => positive("gait.step_length_m", v)?,
        None => 0.1 * height,
    };
    let stance_knee = stance_knee_deg.to_radians();
    let reach = walker.max_step_length(stance_knee);
    if step_length > reach {
        return Err(invalid(
            "gait.step_length_m",
            step_length,
            format!(
                "must be at most {reach:.4} m: the swing leg cannot reach further from a pelvis held over the support foot at the stance height of walker.height_m {height}"
            ),
        ));
    }
    let clearance = match g.clearance_m {
        Some(v) => positive("gait.clearance_m", v)?,
        None => 0.04 * height,
    };
    if clearance > 0.5 * walker.shank {
        return Err(invalid(
            "gait.clearance_m",
            clearance,
            format!("must be at most half the shank ({:.4} m)", 0.5 * walker.shank),
        ));
    }
    let min_margin = match g.min_margin_m {
        Some(v) if v.is_finite() && v >= 0.0 => v,
        Some(v) => {
            return Err(invalid("gait.min_margin_m", v, "must be a finite number >= 0"));
        }
        None => 0.1 * walker.foot_breadth,
    };
    if min_margin >= 0.4 * walker.foot_breadth {
        return Err(invalid(
            "gait.min_margin_m",
            min_margin,
            format!(
                "must be below 0.4 · foot breadth ({:.4} m), or no single-support posture is stable",
                0.4 * walker.foot_breadth
            ),
        ));
    }
    let max_phase_frames = count("gait.max_phase_frames", g.max_phase_frames, 10, 1_000_000)?;
    let max_retries = count("gait.max_retries", g.max_retries, 0, 1000)?;

    let s = &file.swarm;
    let particles = count("swarm.particles", s.particles, 1, 100_000)?;
    let iterations = count("swarm.iterations", s.iterations, 1, 100_000)?;
    let rounds = count("swarm.rounds", s.rounds, 1, iterations)?;
    if iterations % rounds != 0 {
        return Err(invalid("swarm.rounds", rounds, format!("must divide swarm.iterations ({iterations}) evenly")));
    }
    let coef = |name: &str, v: f64| -> Result<f64, ConfigError> {
        if v.is_finite() && (0.0..=4.0).contains(&v) {
            Ok(v)
        } else {
            Err(invalid(name, v, "must be a number in [0, 4]"))
        }
    };
    let c1 = coef("swarm.c1", s.c1)?;
    let c2 = coef("swarm.c2", s.c2)?;
    let inertia = coef("swarm.inertia", s.inertia)?;
    let chi = coef("swarm.chi", s.chi)?;
    if inertia >= 1.0 && s.variant == PsoVariant::Inertia {
        return Err(invalid("swarm.inertia", inertia, "must be below 1, or the swarm diverges"));
    }
    if chi >= 1.0 && s.variant == PsoVariant::Constriction {
        return Err(invalid("swarm.chi", chi, "must be below 1, or the swarm diverges"));
    }
    let search_speed = match s.search_speed_deg_s {
        Some(v) => positive("swarm.search_speed_deg_s", v)?,
        None => 0.4 * max_joint_speed_deg,
    };
    if search_speed > 0.5 * max_joint_speed_deg {
        return Err(invalid(
            "swarm.search_speed_deg_s",
            search_speed,
            format!(
                "must be at most half gait.max_joint_speed_deg_s ({}): joints derived by closure move up to twice as fast",
                0.5 * max_joint_speed_deg
            ),
        ));
    }

    let l = &file.launch;
    if !(10..=600_000).contains(&l.deadline_ms) {
        return Err(invalid("launch.deadline_ms", l.deadline_ms, "must be from 10 to 600000 ms"));
    }
    if !(l.restart_window_s.is_finite() && l.restart_window_s > 0.0) {
        return Err(invalid("launch.restart_window_s", l.restart_window_s, "must be a finite number > 0"));
    }
    if l.grace_ms > 60_000 {
        return Err(invalid("launch.grace_ms", l.grace_ms, "must be at most 60000 ms"));
    }
    if !(100..=600_000).contains(&l.ready_timeout_ms) {
        return Err(invalid("launch.ready_timeout_ms", l.ready_timeout_ms, "must be from 100 to 600000 ms"));
    }
    for (name, cmd) in [("launch.swarm", &l.swarm), ("launch.coordinator", &l.coordinator)] {
        if cmd.is_empty() || cmd[0].is_empty() {
            return Err(invalid(name, format!("{cmd:?}"), "must name a program, then its arguments"));
        }
    }
    for (joint, cmd) in &l.joints {
        if !crate::kinematics::JointId::ALL.iter().any(|j| j.name() == joint) {
            return Err(invalid(
                "launch.joints",
                joint,
                "must be a joint name: l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle",
            ));
        }
        if cmd.is_empty() || cmd[0].is_empty() {
            return Err(invalid(
                &format!("launch.joints.{joint}"),
                format!("{cmd:?}"),
                "must name a program, then its arguments",
            ));
        }
    }

    if !l.stability.is_empty() && l.stability[0].is_empty() {
        return Err(invalid(
            "launch.stability",
            format!("{:?}", l.stability),
            "must name a program, then its arguments",
        ));
    }
    let st = file.stability;
    if !(st.gravity_m_s2.is_finite() && (0.1..=100.0).contains(&st.gravity_m_s2)) {
        return Err(invalid("stability.gravity_m_s2", st.gravity_m_s2, "must be from 0.1 to 100 m/s²"));
    }
    let (controllers, arbitration) = controllers(&file, l.deadline_ms)?;

    Ok(RunConfig {
        stability: st,
        arbitration,
        controllers,
        launch: file.launch.clone(),
        seed: file.seed,
        walker,
        swarm: SwarmParams {
            particles,
            iterations,
            rounds,
            pso: crate::pso::PsoParams { variant: s.variant, inertia, chi, c1, c2, topology: s.topology },
            search_step_rad: (search_speed * dt).to_radians(),
        },
        gait: GaitParams {
            steps,
            step_length,
            clearance,
            dt,
            min_margin,
            max_joint_speed: max_joint_speed_deg.to_radians(),
            stance_knee,
            first_swing: g.first_swing,
            max_phase_frames,
            max_retries,
        },
        file,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        let c = parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n", "t").unwrap();
        assert!((c.walker.foot_breadth - 0.022).abs() < 1e-12);
        assert!((c.gait.min_margin - 0.0022).abs() < 1e-12);
        assert_eq!(c.swarm.iterations_per_round(), 5);
    }

    #[test]
    fn errors_name_field_and_value() {
        let e = parse("[walker]\nheight_m = -1.0\nmass_kg = 1.7\n", "t").unwrap_err().to_string();
        assert!(e.contains("walker.height_m") && e.contains("-1"), "{e}");
        let e =
            parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[swarm]\nparticles = 0\n", "t").unwrap_err().to_string();
        assert!(e.contains("swarm.particles") && e.contains('0'), "{e}");
        let e = parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\nwings = 2\n", "t").unwrap_err().to_string();
        assert!(e.contains("wings"), "{e}");
        let e = parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[gait]\nstep_length_m = 0.5\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("gait.step_length_m") && e.contains("0.5"), "{e}");
    }
}
