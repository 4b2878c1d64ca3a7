//! The run directory, written and read in one place. A run directory holds:
//! - `trajectory.csv`: a header ([`HEADER`]), then one row per committed frame;
//! - `summary.json`: the seed, the counts, the figures of the walk, and every parameter used;
//! - `incomplete.json` instead of both when the run did not finish (with
//!   `trajectory.partial.csv`, the frames committed before it stopped, when there were any);
//! - `trace/` (one JSON-lines trace per process) and `plots/`.
//!
//! `docs/RUNDIR.md`'s column and field reference is this module's contract.

mod layout;
mod read;
mod write;

pub use layout::{
    ANKLE, HEADER, HEEL, HIP, INCOMPLETE, KNEE, L, PARTIAL, PLOTS, R, SUMMARY, TOE, TRAJECTORY, TRUNK_COLUMN,
    ZMP_COLUMNS, process_gone, remove_pending, write_atomic,
};
pub use read::{
    ReadError, Row, foot_breadth_of, gravity_of, parse_trajectory, parse_trajectory_as_written, read_summary,
    read_text, read_trajectory, read_trajectory_as_written, summary_f64, summary_in_range, support_of, walker_of,
};
pub use write::{
    AgentProcess, Num, RUNNING, RunInfo, min_zmp_margin, row, summary, trajectory_csv, write_incomplete, write_run,
    write_started,
};
