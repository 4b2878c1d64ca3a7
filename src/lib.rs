//! iziman: biped gaits from cooperating particle swarms, after the IZIMAN architecture (Rokbani,
//! Ammar Cherif and Alimi, 2009).
//!
//! # Layout
//! One folder per concern, each importing only from the folders above it in this list (a test,
//! `tests/it/layers.rs`, keeps it so):
//! - [`model`]: joints and poses, the walker sized from its height (Winter), kinematics, support
//!   polygons, the zero-moment point, the objective of one frame, the records of a walk. Pure.
//! - [`search`]: the PSO core (eqs. 6 and 7) and the arbitration of controllers' commands. Pure.
//! - [`protocol`]: the fixed-size messages the agents exchange, by direction.
//! - [`config`]: the TOML schema and its validation into a [`config::RunConfig`].
//! - [`agents`]: the joint swarms, the stability agent, the coordinator, the controllers, and the
//!   registry of built-in agents, as state machines over messages (no processes, no transport).
//! - [`rundir`]: the run directory, written and read in one place.
//! - [`export`]: the walker as a MuJoCo model (MJCF) and the plan in its joint coordinates.
//! - [`runtime`]: the agents in one process, or each in its own over iceoryx2 (the only module
//!   that names it: `runtime::transport`), the launcher and supervisor, traces, progress.
//! - [`tools`]: `check`, `inspect`, `plot`, `compare`, the ZMP speed report.
//! - [`sdk`]: what a user needs to write, run and test a controller agent of their own.
//! - [`cli`]: the `iziman` command line.

#![deny(missing_docs)]
#![recursion_limit = "256"]

pub mod agents;
pub mod cli;
pub mod config;
pub mod export;
pub mod model;
pub mod protocol;
pub mod rundir;
pub mod runtime;
pub mod sdk;
pub mod search;
pub mod tools;
