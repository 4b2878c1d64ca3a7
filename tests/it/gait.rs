//! The walks themselves: both shipped configurations, determinism, completeness, symmetry.

use std::path::Path;

use iziman::config;
use iziman::rundir::{RunInfo, write_run};
use iziman::tools::check::check_dir;

use crate::{iziman, root, run_walk, summary};

fn assert_clean(dir: &Path) {
    let o = iziman(&["check", dir.to_str().unwrap()]);
    assert!(o.status.success(), "check failed:\n{}", String::from_utf8_lossy(&o.stdout));
}

fn step_records(s: &serde_json::Value) -> Vec<(String, f64, f64, bool)> {
    s["step_records"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["swing"].as_str().unwrap().to_string(),
                r["length_m"].as_f64().unwrap(),
                r["swing_frames"].as_f64().unwrap(),
                r["full"].as_bool().unwrap(),
            )
        })
        .collect()
}

/// Every invariant, 10 steps, margin above min_margin, full steps within 10 %, and left and
/// right steps alike within 5 % in length and swing duration.
fn shipped_config_walks(name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    run_walk(&format!("config/{name}.toml"), &out, &["--in-process"]);
    assert_clean(&out);
    let s = summary(&out);
    assert_eq!(s["steps"], 10);
    let min_margin = s["gait"]["min_margin_m"].as_f64().unwrap();
    if s["stability"]["model"] == "static" {
        // The COM projection inside the polygon; under the planned rule the ZMP is (`check`).
        assert!(s["min_margin_m"].as_f64().unwrap() > min_margin);
    }
    let step_length = s["gait"]["step_length_m"].as_f64().unwrap();
    let steps = step_records(&s);
    assert_eq!(steps.len(), 10);
    for (side, len, _, full) in &steps {
        if *full {
            assert!((len - step_length).abs() <= 0.1 * step_length, "{side} step of {len} m");
        }
    }
    let mean = |side: &str, k: usize| {
        let v: Vec<f64> = steps.iter().filter(|s| s.3 && s.0 == side).map(|s| if k == 1 { s.1 } else { s.2 }).collect();
        assert!(!v.is_empty());
        v.iter().sum::<f64>() / v.len() as f64
    };
    for k in [1, 2] {
        let (l, r) = (mean("left", k), mean("right", k));
        assert!(
            (l - r).abs() / l.max(r) < 0.05,
            "left {l} vs right {r} ({})",
            if k == 1 { "length" } else { "swing frames" }
        );
    }
}

#[test]
fn the_default_walk_meets_every_invariant() {
    shipped_config_walks("walk");
}

#[test]
fn the_human_walks_meet_every_invariant() {
    shipped_config_walks("human");
    shipped_config_walks("human-plain");
}

#[test]
fn the_papers_walks_meet_every_invariant() {
    shipped_config_walks("paper");
    shipped_config_walks("paper-human");
}

/// The paper's walk at a short frame time or a slow joint limit lands its feet: a swing foot
/// comes down within `landing_z` and is set on the ground only where that keeps its leg within
/// one frame's joint step. With `gait.dt_s = 0.005` (a 200 Hz control rate) or
/// `gait.max_joint_speed_deg_s = 90` the foot used to hover there until the phase stalled
/// (every candidate that set it down vetoed for its knee's speed, exit 1).
#[test]
fn a_short_frame_or_a_slow_joint_still_sets_the_swing_foot_down() {
    let base = tempfile::tempdir().unwrap();
    for set in ["gait.dt_s=0.005", "gait.max_joint_speed_deg_s=90"] {
        let args = ["--quiet", "--no-plots", "--trace", "off", "--set", set];
        let (one, many) = crate::walk_both_ways("config/paper.toml", base.path(), &args);
        assert_clean(&one);
        assert_eq!(summary(&one)["steps"].as_u64(), Some(10), "{set}");
        std::fs::remove_dir_all(&one).unwrap();
        std::fs::remove_dir_all(&many).unwrap();
    }
}

#[test]
fn one_seed_gives_one_gait_and_another_seed_another() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    run_walk("config/paper.toml", &a, &["--seed", "7"]);
    run_walk("config/paper.toml", &b, &["--seed", "7"]);
    run_walk("config/paper.toml", &c, &["--seed", "8"]);
    let read = |p: &Path| std::fs::read(p.join("trajectory.csv")).unwrap();
    assert_eq!(read(&a), read(&b), "same seed, different bytes");
    assert_ne!(read(&a), read(&c), "another seed, the same gait");
    assert_eq!(summary(&a)["seed"], 7);
}

/// The paper's PSO does not always complete a walking cycle; ours must: 20 consecutive seeds
/// each complete the requested steps with every invariant holding.
#[test]
fn twenty_consecutive_seeds_each_complete_the_walk() {
    let base = config::load(&root().join("config/paper.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for seed in 100..120 {
        let mut cfg = base.clone();
        cfg.seed = seed;
        let walk = iziman::runtime::local::run_in_process(&cfg).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let out = dir.path().join(format!("s{seed}"));
        write_run(&out, &cfg, &walk, &RunInfo::in_process(0.0)).unwrap();
        let findings = check_dir(&out).unwrap();
        assert!(findings.is_empty(), "seed {seed}: {findings:?}");
        assert_eq!(walk.steps.len(), 10);
    }
}

#[test]
fn every_committed_frame_was_accepted_and_none_is_a_hold() {
    let cfg = config::load(&root().join("config/paper.toml")).unwrap();
    let walk = iziman::runtime::local::run_in_process(&cfg).unwrap();
    assert!(walk.frames.iter().all(|f| f.eval.violation.is_none()));
    assert_eq!(walk.stats.holds, 0);
    assert!(walk.stats.iterations > 0);
}

#[test]
fn the_harness_replays_recorded_requests_into_the_classical_controller() {
    use iziman::sdk::harness::{record_requests, replay};
    use iziman::sdk::{JointMask, Msg};
    let mut cfg = iziman::config::load(&crate::root().join("config/classical.toml")).unwrap();
    cfg.gait.steps = 2;
    let inputs = record_requests(&cfg, "classical").unwrap();
    assert!(inputs.iter().all(|m| matches!(m, Msg::Request(_))));
    let mut agent = iziman::agents::registry::builtin(&cfg, iziman::agents::Addr::Controller(0)).unwrap();
    let outputs = replay(agent.as_mut(), &inputs);
    for (i, o) in inputs.iter().zip(&outputs) {
        let (Msg::Request(req), Ok(Some(Msg::Command(cmd)))) = (i, &o.result) else { panic!("{:?}", o.result) };
        // Classical claims the walker and commands every joint searched in the frame.
        assert_eq!(cmd.mask, JointMask::ALL.0 & req.active, "classical commands the searched joints");
        assert_eq!((cmd.frame, cmd.attempt), (req.task.frame, req.task.attempt));
        assert!(cmd.coords.iter().flatten().all(|v| v.is_finite()));
    }
    // Replaying the same inputs again gives the same outputs: the controller keeps no state.
    assert_eq!(replay(agent.as_mut(), &inputs), outputs);
    assert!(record_requests(&cfg, "nobody").is_err());
}
