//! `iziman sim`: the physics replay in MuJoCo. It installs MuJoCo from PyPI on first use (into
//! `target/iziman-cache`), so these tests need the registry once and never skip.

use std::path::Path;
use std::process::Command;

use crate::{root, run_walk};

/// `iziman sim DIR ARGS --json`: the exit code and the report.
fn sim(dir: &Path, args: &[&str]) -> (i32, serde_json::Value) {
    let o = Command::new(env!("CARGO_BIN_EXE_iziman"))
        .arg("sim")
        .arg(dir)
        .args(args)
        .arg("--json")
        .env("IZIMAN_CACHE_DIR", root().join("target/iziman-cache"))
        .output()
        .expect("iziman runs");
    let code = o.status.code().unwrap_or(-1);
    assert!(code == 0 || code == 1, "iziman sim failed ({code}): {}", String::from_utf8_lossy(&o.stderr));
    (code, serde_json::from_slice(&o.stdout).expect("a JSON report"))
}

#[test]
fn the_model_reproduces_the_plan_and_todays_static_gaits_fall_at_their_own_timing() {
    let base = tempfile::tempdir().unwrap();
    for config in ["config/walk.toml", "config/human.toml"] {
        let dir = base.path().join(Path::new(config).file_stem().unwrap());
        run_walk(config, &dir, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
        let (code, r) = sim(&dir, &[]);
        // The generated model's forward kinematics put every sole where the plan put it.
        assert!(r["model_error_m"].as_f64().unwrap() < 1e-9, "{config}: {r}");
        // The paper's statically stable gait is not dynamically feasible at its own timing.
        assert_eq!(code, 1, "{config}: {r}");
        assert_eq!(r["upright"], false);
        let fell = r["fall_time_s"].as_f64().unwrap();
        assert!(fell < r["planned_s"].as_f64().unwrap(), "{config}: {r}");
    }
}

#[test]
fn the_replay_keeps_a_slow_enough_walk_upright() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    run_walk("config/walk.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    // Played ten times more slowly the same walk is quasi-static: the servos and the feed-forward
    // carry it, so a fall at 1× is the gait's, not the replay's.
    let (code, r) = sim(&dir, &["--speed", "0.1"]);
    assert_eq!(code, 0, "{r}");
    assert_eq!(r["upright"], true);
    let h = 0.40;
    assert!(r["com_rms_error_m"].as_f64().unwrap() < 0.05 * h, "{r}");
    assert!(r["final_pelvis_error_h"].as_f64().unwrap() < 0.1, "{r}");
    assert!(r["max_slip_foot_lengths"].as_f64().unwrap() < 0.25, "{r}");
}

#[test]
fn bad_replay_options_are_refused() {
    let base = tempfile::tempdir().unwrap();
    for (flag, value) in [("--speed", "0"), ("--friction", "-1"), ("--mass-scale", "nan"), ("--stiffness", "1e9")] {
        let o = Command::new(env!("CARGO_BIN_EXE_iziman"))
            .args(["sim", base.path().to_str().unwrap(), flag, value])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(flag) && err.contains("must be"), "{flag} {value}: {err}");
    }
    // A directory that is not a run.
    let o = Command::new(env!("CARGO_BIN_EXE_iziman")).args(["sim", base.path().to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn the_planned_walk_stays_up_far_longer_than_the_static_one_at_its_own_timing() {
    let base = tempfile::tempdir().unwrap();
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off"];
    let (stat, plan) = (base.path().join("static"), base.path().join("planned"));
    run_walk("config/walk.toml", &stat, &quiet);
    run_walk("config/planned.toml", &plan, &quiet);
    let (_, s) = sim(&stat, &[]);
    let (_, p) = sim(&plan, &[]);
    assert!(p["model_error_m"].as_f64().unwrap() < 1e-9, "{p}");
    // Not upright yet (docs/PHYSICS.md): the planned walk falls in its second or third step, the
    // static one in its first tenth of a second. The ratio is what the planner has bought.
    let fell = |r: &serde_json::Value| r["fall_time_s"].as_f64().unwrap_or(f64::INFINITY);
    assert!(fell(&p) > 8.0 * fell(&s), "planned {p}\nstatic {s}");
}
