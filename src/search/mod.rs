//! Search and settlement: the PSO core the joint swarms run, and the arbitration that settles
//! the commands of several controllers on one joint. Pure: no I/O, no clocks, no transport.

pub mod arbitration;
pub mod pso;
pub mod team;
