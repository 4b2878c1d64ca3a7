//! The agent SDK: everything a user needs to write a controller agent in their own crate, run it
//! as a process of an `iziman run`, and test it without starting the runtime.
//!
//! A controller implements [`Controller`]: for each frame it is sent a [`Request`] (the frame's
//! task, the swarms' candidate, the joints it claims and the joints searched in this phase) and
//! answers with [`Commands`] for some of its joints, in the joints' search coordinates
//! ([`Coords`]). The coordinator arbitrates those commands against the swarms and the other
//! controllers (`crate::search::arbitration`), and the stability agent judges the result.
//!
//! This module is a facade: it re-exports, under one path, what a controller author needs from
//! `agents`, `config`, `model`, `protocol` and `runtime`.
//!
//! - [`controller_main`] is the `main` of a controller program: it parses the arguments the
//!   launcher passes ([`AgentArgs`]), opens the agent's ports and serves requests until `Stop`.
//! - [`ControllerAgent`] turns a [`Controller`] into an [`Agent`] (one message in, one out).
//! - [`harness`] records the requests a controller receives in a walk and replays them into an
//!   agent, recording its answers: a controller's behaviour is testable message by message.
//!
//! Agents other than controllers — a stability agent or a joint swarm of your own, named in
//! `[launch]` — implement [`Agent`] directly and serve it with [`run_with`] and [`serve_slot`].
//!
//! `examples/custom-controller/` is a complete controller crate built on this module alone.
//!
//! # Search coordinates
//!
//! Commands are in the swarms' search coordinates ([`Coords`], radians), two numbers per joint:
//!
//! | joint | `[0]` | `[1]` |
//! | --- | --- | --- |
//! | hip | leg-axis pitch: the hip → ankle line's pitch in the leg's plane, forward positive | hip roll (abduction positive) |
//! | knee | knee flexion (0 straight) | unused, 0 |
//! | ankle | leg-axis pitch seen from the ankle | ankle roll |
//!
//! From anatomical angles: [`coords_of`] (one joint) and [`coords`] (all six). Back: the leg
//! whose foot is flat on the ground (a supporting leg, or the swing leg as the search builds it)
//! is [`leg_from_coords`]; its angles are in degrees in `trajectory.csv`.
//!
//! # A controller, tested without the runtime
//!
//! ```
//! use iziman::sdk::harness::{record_requests, replay};
//! use iziman::sdk::{Agent, AgentError, Commands, Controller, ControllerAgent, Joint, Msg, Request, load_config};
//!
//! /// Holds every knee it claims at 25° of flexion, in the frames where the knee is searched.
//! struct KneeAt25;
//!
//! impl Controller for KneeAt25 {
//!     fn command(&mut self, req: &Request) -> Result<Commands, AgentError> {
//!         let mut out = Commands::none();
//!         for j in req.claims.joints() {
//!             // A command for a joint not searched in this frame would be ignored.
//!             if j.joint == Joint::Knee && req.active.contains(j) {
//!                 out.set(j, [25f64.to_radians(), 0.0]);
//!             }
//!         }
//!         Ok(out)
//!     }
//! }
//!
//! // The plug-in demo's configuration names a controller "knee-damper"; record what it would be
//! // asked in a two-step walk, then feed those requests to ours.
//! let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/plugin-demo.toml");
//! let mut cfg = load_config(std::path::Path::new(path)).unwrap();
//! cfg.gait.steps = 2;
//! let requests = record_requests(&cfg, "knee-damper").unwrap();
//! let mut agent = ControllerAgent::new("knee-damper", KneeAt25);
//! let answers = replay(&mut agent as &mut dyn Agent, &requests);
//! assert!(answers.iter().any(|a| matches!(a.result, Ok(Some(Msg::Command(c))) if c.mask != 0)));
//! ```
//!
//! Its program is `fn main() -> std::process::ExitCode { iziman::sdk::controller_main(|_setup|
//! KneeAt25) }`; name the binary in a `[[controller]]` entry of the configuration.

use std::process::ExitCode;

pub mod harness;

pub use crate::agents::controller::{Commands, Controller, ControllerAgent, Request};
pub use crate::agents::{Agent, AgentError};
pub use crate::config::{ConfigError, ControllerSpec, RunConfig, load as load_config};
pub use crate::model::coords::{Coords, coords, coords_of, leg_from_coords};
pub use crate::model::gait::{Goal, Phase};
pub use crate::model::joint::{Joint, JointId, JointMask, Pose, Side, Vec3};
pub use crate::model::objective::{Evaluation, Model, Task, evaluate};
pub use crate::protocol::{Command, CommandRequest, Msg};
pub use crate::runtime::host::{AgentArgs, AgentPorts, HostError, controller_index, run_with, serve, serve_slot};

/// What a controller program knows when it starts.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The run's configuration.
    pub config: RunConfig,
    /// The model (walker, gait, tolerances).
    pub model: Model,
    /// This controller's `[[controller]]` entry.
    pub spec: ControllerSpec,
    /// Its index among the controllers.
    pub index: usize,
}

impl Setup {
    /// The setup of the agent these arguments start (its slot names its `[[controller]]` entry).
    pub fn from_args(args: &AgentArgs) -> Result<Self, HostError> {
        let config = args.run_config()?;
        let index = controller_index(args.slot)
            .filter(|i| *i < config.controllers.len())
            .ok_or_else(|| HostError::Usage(format!("invalid --slot {}: not a controller's slot", args.slot)))?;
        Ok(Self { model: config.model(), spec: config.controllers[index].clone(), index, config })
    }
}

/// The `main` of a controller program: parses the launcher's arguments, builds the controller
/// with `make`, serves its requests until `Stop`. Exit code 2 on bad arguments, 1 on failure.
pub fn controller_main<C: Controller>(make: impl FnOnce(&Setup) -> C) -> ExitCode {
    use clap::Parser;
    run_controller(&AgentArgs::parse(), make)
}

/// [`controller_main`] with arguments parsed by the caller (for programs with options of their
/// own that flatten [`AgentArgs`] into their parser).
pub fn run_controller<C: Controller>(args: &AgentArgs, make: impl FnOnce(&Setup) -> C) -> ExitCode {
    run_with(args, |args| {
        let setup = Setup::from_args(args)?;
        let mut agent = ControllerAgent::new(setup.spec.name.clone(), make(&setup));
        serve_slot(args, &mut agent)
    })
}
