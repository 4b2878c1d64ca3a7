//! iziman: statically stable biped gaits from cooperating particle swarms, after the IZIMAN
//! architecture (Rokbani, Ammar Cherif and Alimi, 2009).
//!
//! # Layout
//! - [`config`]: the TOML schema and its validation into SI parameters.
//! - [`walker`]: the body sized from height and mass (Winter's anthropometry, eqs. 1 to 5).
//! - [`kinematics`]: forward and inverse kinematics, segment centres, COM (eqs. 8, 9, 11 to 13).
//! - [`polygon`]: sole rectangles, support polygon, signed margin, centroid.
//! - [`pso`]: the PSO core (eqs. 6 and 7), seeded streams.
//! - [`gait`]: one frame's task and the evaluation of a candidate posture (eqs. 10 and 14).
//! - [`protocol`]: the fixed-size messages agents exchange.
//! - [`agents`]: the joint swarms, the stability agents (static and ZMP), the `classical`
//!   controller and the hierarchy coordinator as state machines over those messages.
//! - [`arbitration`]: settling the commands of several controllers on one joint.
//! - [`sdk`]: what a user needs to write, run and test a controller agent of their own.
//! - [`zmp`]: the cart-table zero-moment point.
//! - [`runtime`]: driving the agents in one process.
//! - [`output`]: `trajectory.csv` and `summary.json`, written atomically.
//! - [`check`]: an independent check of a run directory against GAIT.md's invariants.
//! - [`compare`]: side-by-side figures of written walks (COM path, joints, margins, time).
//!
//! Everything below [`runtime`] is pure: no I/O, no clocks, no global state.

#![deny(missing_docs)]
#![recursion_limit = "256"]

pub mod agents;
pub mod arbitration;
pub mod check;
pub mod compare;
pub mod config;
pub mod gait;
pub mod host;
pub mod inspect;
pub mod kinematics;
pub mod launcher;
pub mod output;
pub mod plot;
pub mod polygon;
pub mod progress;
pub mod protocol;
pub mod pso;
pub mod runtime;
pub mod sdk;
pub mod trace;
pub mod transport;
pub mod walker;
pub mod zmp;
