//! Drives one agent from recorded input messages and records its outputs, without the
//! runtime: record the requests a controller receives in a walk once ([`record_requests`],
//! saved with [`save`]), then replay them into any agent ([`replay`]).

use std::path::Path;
use std::sync::{Arc, Mutex};

use crate::agents::registry::builtin;
use crate::agents::{Addr, Agent, AgentError};
use crate::config::RunConfig;
use crate::protocol::{Command, Msg};
use crate::rundir::write_atomic;
use crate::runtime::local::run_with_controllers;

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
            Msg::Request(r) => Ok(Some(Msg::Command(Command {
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
            builtin(cfg, Addr::Controller(i as u8)).unwrap_or_else(|| Box::new(Recorder::default()))
        })
        .collect();
    run_with_controllers(cfg, agents, None)?;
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
    write_atomic(dir, &name, text.as_bytes()).map_err(|e| err(&e))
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
