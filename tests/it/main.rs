//! Integration tests: one binary, a module per surface.

mod bad_input;
mod check;
mod config;
mod controllers;
mod export;
mod gait;
mod human;
mod inspect;
mod layers;
mod planned;
mod plots;
mod runtime;
mod sim;
mod view;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root (configs live under it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the `iziman` binary.
pub fn iziman(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_iziman")).args(args).current_dir(root()).output().expect("iziman runs")
}

/// `iziman run CONFIG --out DIR` plus extra arguments; panics with stderr on failure.
pub fn run_walk(config: &str, out: &Path, extra: &[&str]) {
    let mut args = vec!["run", config, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = iziman(&args);
    assert!(o.status.success(), "iziman {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
}

/// [`run_walk`] twice into `base`: in one process (`one/`) and one process per agent (`many/`);
/// panics unless both write the same `trajectory.csv`. Returns the two directories.
pub fn walk_both_ways(config: &str, base: &Path, extra: &[&str]) -> (PathBuf, PathBuf) {
    let (one, many) = (base.join("one"), base.join("many"));
    run_walk(config, &one, &[extra, &["--in-process"]].concat());
    run_walk(config, &many, extra);
    let bytes = |d: &Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert!(bytes(&one) == bytes(&many), "{config} {extra:?}: one process and many walked different bytes");
    (one, many)
}

/// The number written in `text` right after the first `before` and up to the next `until` (a
/// figure in a message or a printed configuration).
pub fn number_after(text: &str, before: &str, until: &str) -> Option<f64> {
    text.split(before).nth(1)?.split(until).next()?.trim().parse().ok()
}

/// Reads a run's summary.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}
