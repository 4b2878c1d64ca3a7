//! The agent SDK: everything a user needs to write a controller agent in their own crate, run it
//! as a process of an `iziman run`, and test it without starting the runtime.
//!
//! A controller implements [`Controller`]: for each frame it is sent a [`Request`] (the frame's
//! task, the swarms' candidate, the joints it claims and the joints searched in this phase) and
//! answers with [`Commands`] for some of its joints, in the joints' search coordinates
//! ([`crate::gait::Coords`]). The coordinator arbitrates those commands against the swarms and the
//! other controllers (`crate::arbitration`), and the stability agent judges the result.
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

use std::process::ExitCode;

pub use crate::agents::{Agent, AgentError};
pub use crate::config::{ControllerSpec, RunConfig};
pub use crate::gait::{Coords, Evaluation, Model, Task, coords, coords_of, evaluate};
pub use crate::host::{AgentArgs, AgentPorts, HostError, run_with, serve, serve_slot};
pub use crate::kinematics::{Joint, JointId, Pose, Side, Vec3};
pub use crate::protocol::{Command, CommandRequest, Goal, JointMask, Msg, Phase};

/// What a controller is asked for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The frame's task; its memory particles are the committed pose.
    pub task: Task,
    /// The attempt at this frame (0, then more after vetoes).
    pub attempt: u32,
    /// The joints this controller claims.
    pub claims: JointMask,
    /// The joints searched in this frame; commands for the others are ignored (they follow by
    /// closure).
    pub active: JointMask,
    /// The swarms' candidate for this frame.
    pub swarm: Coords,
}

/// A controller's answer: a value for some joints, in search coordinates (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Commands {
    mask: JointMask,
    coords: Coords,
}

impl Commands {
    /// Commands nothing.
    pub fn none() -> Self {
        Self::default()
    }

    /// Commands `value` for joint `j`.
    pub fn set(&mut self, j: JointId, value: [f64; 2]) -> &mut Self {
        self.mask = self.mask.with(j);
        self.coords[j.index()] = value;
        self
    }

    /// Commands every joint of `mask` to its value in `c`.
    pub fn from_coords(mask: JointMask, c: &Coords) -> Self {
        let mut out = Self::none();
        for j in mask.joints() {
            out.set(j, c[j.index()]);
        }
        out
    }

    /// The joints commanded.
    pub fn mask(&self) -> JointMask {
        self.mask
    }

    /// The value commanded for `j`, if any.
    pub fn get(&self, j: JointId) -> Option<[f64; 2]> {
        self.mask.contains(j).then_some(self.coords[j.index()])
    }
}

/// A controller agent's behaviour.
pub trait Controller {
    /// The commands for one frame.
    fn command(&mut self, req: &Request) -> Result<Commands, AgentError>;
}

/// A [`Controller`] as an [`Agent`]: it answers each [`CommandRequest`] with a [`Command`].
#[derive(Debug, Clone)]
pub struct ControllerAgent<C> {
    name: String,
    inner: C,
}

impl<C: Controller> ControllerAgent<C> {
    /// Wraps `inner`; `name` names it in errors.
    pub fn new(name: impl Into<String>, inner: C) -> Self {
        Self { name: name.into(), inner }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

impl<C: Controller> Agent for ControllerAgent<C> {
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        match msg {
            Msg::Request(r) => {
                let req = Request {
                    task: Task::try_from(&r.task)?,
                    attempt: r.task.attempt,
                    claims: JointMask(r.claims),
                    active: JointMask(r.active),
                    swarm: r.context,
                };
                let c = self.inner.command(&req)?;
                Ok(Some(Msg::Command(Command {
                    frame: r.task.frame,
                    attempt: r.task.attempt,
                    controller: r.controller,
                    mask: c.mask.0,
                    reserved: [0; 6],
                    coords: c.coords,
                })))
            }
            Msg::Task(_) | Msg::Commit(_) => Ok(None),
            other => Err(AgentError::Unexpected { agent: self.name.clone(), what: format!("{other:?}") }),
        }
    }
}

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
    pub fn from_args(args: &AgentArgs) -> Result<Self, crate::host::HostError> {
        let config = args.run_config()?;
        let index =
            crate::host::controller_index(args.slot).filter(|i| *i < config.controllers.len()).ok_or_else(|| {
                crate::host::HostError::Usage(format!("invalid --slot {}: not a controller's slot", args.slot))
            })?;
        Ok(Self { model: Model::new(&config), spec: config.controllers[index].clone(), index, config })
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
    crate::host::run_with(args, |args| {
        let setup = Setup::from_args(args)?;
        let mut agent = ControllerAgent::new(setup.spec.name.clone(), make(&setup));
        crate::host::serve_slot(args, &mut agent)
    })
}

pub mod harness {
    //! Drives one agent from recorded input messages and records its outputs, without the
    //! runtime: record the requests a controller receives in a walk once ([`record_requests`],
    //! saved with [`save`]), then replay them into any agent ([`replay`]).

    use std::path::Path;
    use std::sync::{Arc, Mutex};

    use super::{Agent, AgentError, Msg, RunConfig};

    /// An agent's answer to one recorded input.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Output {
        /// Index of the input.
        pub input: usize,
        /// The answer, or why the agent refused the input.
        pub result: Result<Option<Msg>, AgentError>,
    }

    /// Feeds every input to `agent`, in order, and records what it answers.
    pub fn replay(agent: &mut dyn Agent, inputs: &[Msg]) -> Vec<Output> {
        inputs.iter().enumerate().map(|(input, m)| Output { input, result: agent.handle(m) }).collect()
    }

    /// A controller stand-in that records its requests and commands nothing.
    #[derive(Debug, Clone, Default)]
    pub struct Recorder {
        seen: Arc<Mutex<Vec<Msg>>>,
    }

    impl Recorder {
        /// The requests recorded so far.
        pub fn messages(&self) -> Vec<Msg> {
            self.seen.lock().map(|v| v.clone()).unwrap_or_default()
        }
    }

    impl Agent for Recorder {
        fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
            if let Ok(mut v) = self.seen.lock() {
                v.push(*msg);
            }
            match msg {
                Msg::Request(r) => Ok(Some(Msg::Command(super::Command {
                    frame: r.task.frame,
                    attempt: r.task.attempt,
                    controller: r.controller,
                    mask: 0,
                    reserved: [0; 6],
                    coords: [[0.0; 2]; 6],
                }))),
                _ => Ok(None),
            }
        }
    }

    /// Why recording failed.
    #[derive(Debug, thiserror::Error)]
    pub enum HarnessError {
        /// No `[[controller]]` of that name.
        #[error("no controller named {0:?} in the configuration")]
        NoSuchController(String),
        /// The walk failed.
        #[error(transparent)]
        Walk(#[from] crate::agents::coordinator::WalkError),
        /// A file could not be read or written.
        #[error("{path}: {message}")]
        File {
            /// The file.
            path: String,
            /// What went wrong.
            message: String,
        },
    }

    /// Runs the walk of `cfg` in this process and returns every request controller `name`
    /// received. That controller, and every controller that is not built in, is stood in for by
    /// a [`Recorder`] (it commands nothing, so the walk is the one the other agents make).
    pub fn record_requests(cfg: &RunConfig, name: &str) -> Result<Vec<Msg>, HarnessError> {
        let index = cfg
            .controllers
            .iter()
            .position(|c| c.name == name)
            .ok_or_else(|| HarnessError::NoSuchController(name.into()))?;
        let target = Recorder::default();
        let agents = (0..cfg.controllers.len())
            .map(|i| -> Box<dyn Agent> {
                if i == index {
                    return Box::new(target.clone());
                }
                crate::runtime::builtin_controller(cfg, i).unwrap_or_else(|| Box::new(Recorder::default()))
            })
            .collect();
        crate::runtime::run_with_controllers(cfg, agents, None)?;
        Ok(target.messages())
    }

    /// Writes messages as JSON lines, atomically.
    pub fn save(path: &Path, msgs: &[Msg]) -> Result<(), HarnessError> {
        let err =
            |e: &dyn std::fmt::Display| HarnessError::File { path: path.display().to_string(), message: e.to_string() };
        let mut text = String::new();
        for m in msgs {
            text.push_str(&serde_json::to_string(m).map_err(|e| err(&e))?);
            text.push('\n');
        }
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let name = path.file_name().map(|n| n.to_string_lossy().to_string()).ok_or_else(|| err(&"not a file name"))?;
        crate::output::write_atomic(dir, &name, text.as_bytes()).map_err(|e| err(&e))
    }

    /// Reads messages written by [`save`].
    pub fn load(path: &Path) -> Result<Vec<Msg>, HarnessError> {
        let err =
            |e: &dyn std::fmt::Display| HarnessError::File { path: path.display().to_string(), message: e.to_string() };
        let text = std::fs::read_to_string(path).map_err(|e| err(&e))?;
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .enumerate()
            .map(|(n, l)| serde_json::from_str(l).map_err(|e| err(&format!("line {}: {e}", n + 1))))
            .collect()
    }
}
