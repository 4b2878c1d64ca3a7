//! The tools that read a run directory after the fact: `check` (every invariant, recomputed from
//! the written points), `inspect` (what happened, from the traces), `plot`, `compare`, the ZMP
//! speed report and `sim` (the walk replayed in MuJoCo). They read only what a run wrote (`crate::rundir`), never the generator's
//! state, so they judge any run directory, whoever wrote it.

pub mod check;
pub mod compare;
pub mod export;
pub mod human;
pub mod inspect;
pub mod plot;
pub mod sim;
pub mod view;
pub mod zmp_report;
