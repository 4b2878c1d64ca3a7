//! Bad input: a clear error naming the field and the value, exit code 2, no output directory.

use crate::iziman;

fn refused(toml: &str, must_contain: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, toml).unwrap();
    let out = dir.path().join("out");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "exit code for {toml:?}: {err}");
    for m in must_contain {
        assert!(err.contains(m), "error {err:?} does not mention {m:?}");
    }
    assert!(!out.exists(), "an output directory was created for a bad configuration");
}

/// `iziman ARGS` is refused: exit code 2, every one of `must` in its message, and `out` (the
/// run's `--out`, if it has one) never made.
fn refused_args(args: &[&str], must: &[&str], out: &std::path::Path) {
    let o = iziman(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for m in must {
        assert!(err.contains(m), "{args:?}: {err:?} does not mention {m:?}");
    }
    assert!(!out.exists(), "{args:?} made the output directory");
}

const WALKER: &str = "[walker]\nheight_m = 0.4\nmass_kg = 1.7\n";

#[test]
fn negative_height() {
    refused("[walker]\nheight_m = -0.4\nmass_kg = 1.7\n", &["walker.height_m", "-0.4", "from 0.05 to 5 m"]);
}

#[test]
fn zero_particles() {
    refused(&format!("{WALKER}[swarm]\nparticles = 0\n"), &["swarm.particles", "0"]);
}

#[test]
fn unknown_field() {
    refused(&format!("{WALKER}[gait]\nstep_lenght_m = 0.04\n"), &["step_lenght_m"]);
}

#[test]
fn a_step_longer_than_the_leg_can_reach() {
    // The planned rule (the default) checks its plan; the static rule a pelvis held over the foot.
    refused(&format!("{WALKER}[gait]\nstep_length_m = 0.3\n"), &["gait.step_length_m", "0.3", "reach"]);
    refused(
        &format!("{WALKER}[gait]\nstep_length_m = 0.3\n[stability]\nmodel = \"static\"\n"),
        &["gait.step_length_m", "0.3", "at most"],
    );
}

#[test]
fn wrong_type() {
    refused(&format!("{WALKER}[gait]\nsteps = \"ten\"\n"), &["steps"]);
}

#[test]
fn a_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = iziman(&["run", "/nonexistent/walk.toml", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/walk.toml"));
    assert!(!out.exists());
}

#[test]
fn an_unknown_option() {
    let o = iziman(&["run", "--bogus"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_launch_program_that_does_not_exist() {
    refused(
        &format!("{WALKER}[launch.joints]\nl_knee = [\"/nonexistent/agent\"]\n"),
        &["launch.joints.l_knee", "/nonexistent/agent"],
    );
}

#[test]
fn an_unknown_joint_in_launch() {
    refused(&format!("{WALKER}[launch.joints]\nl_elbow = [\"x\"]\n"), &["launch.joints", "l_elbow"]);
}

#[test]
fn a_stance_too_crouched() {
    refused(&format!("{WALKER}[gait]\nstance_knee_deg = 60\n"), &["gait.stance_knee_deg", "60", "10 to 45"]);
    refused(
        &format!("{WALKER}[gait]\nstance_knee_deg = 60\n[stability]\nmodel = \"static\"\n"),
        &["gait.stance_knee_deg", "60", "30 to 45"],
    );
}

#[test]
fn a_speed_given_twice() {
    let toml = format!("{WALKER}[gait]\nspeed_m_s = 0.2\nfroude = 0.03\n");
    refused(&toml, &["invalid gait.froude 0.03: must be left out when gait.speed_m_s is given"]);
}

fn controller(fields: &str) -> String {
    format!("{WALKER}[[controller]]\n{fields}\n")
}

#[test]
fn a_controller_claiming_no_joint() {
    refused(
        &controller("name = \"c\"\nclaims = \"l_elbow\"\ncommand = [\"iziman-classical\"]\nrank = 1"),
        &["controller[0].claims", "l_elbow", "walker, left_leg, right_leg"],
    );
}

#[test]
fn two_controllers_of_one_rank() {
    let one = "name = \"a\"\nclaims = \"walker\"\ncommand = [\"iziman-classical\"]\nrank = 1\n";
    let two = "[[controller]]\nname = \"b\"\nclaims = \"l_knee\"\ncommand = [\"iziman-classical\"]\nrank = 1";
    refused(&controller(&format!("{one}\n{two}")), &["controller[1].rank", "1", "\"a\""]);
}

#[test]
fn a_controller_ranked_with_the_swarms() {
    refused(
        &controller("name = \"c\"\nclaims = \"walker\"\ncommand = [\"iziman-classical\"]\nrank = 10"),
        &["controller[0].rank", "10", "arbitration.swarm_rank"],
    );
}

#[test]
fn a_controller_without_its_program() {
    refused(
        &controller("name = \"c\"\nclaims = \"r_knee\"\ncommand = [\"no-such-controller\"]\nrank = 1"),
        &["controller[0].command", "no-such-controller", "no executable program"],
    );
}

#[test]
fn an_external_controller_in_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("ext.toml");
    std::fs::write(&cfg, controller("name = \"c\"\nclaims = \"r_knee\"\ncommand = [\"/bin/true\"]\nrank = 1")).unwrap();
    let out = dir.path().join("out");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--in-process"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("controller[0].command") && err.contains("/bin/true") && err.contains("built-in"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_bad_stability_model_and_tolerance() {
    refused(&format!("{WALKER}[stability]\nmodel = \"dynamic\"\n"), &["model", "dynamic"]);
    refused(&format!("{WALKER}[arbitration]\ntolerance_deg = -1\n"), &["arbitration.tolerance_deg", "-1"]);
}

#[test]
fn values_outside_their_physical_range_are_refused_before_anything_runs() {
    // Each of these once passed validation and then panicked, or stalled after 400 frames, or was
    // refused naming a field that was not set.
    refused(&format!("{WALKER}[launch]\nrestart_window_s = 1e20\n"), &["launch.restart_window_s", "at most 86400"]);
    refused("[walker]\nheight_m = 0.4\nmass_kg = 5e-324\n", &["walker.mass_kg", "from 0.01 to 1000 kg"]);
    refused("[walker]\nheight_m = 5e-324\nmass_kg = 1.7\n", &["walker.height_m", "from 0.05 to 5 m"]);
    refused(&format!("{WALKER}[gait]\ndt_s = 1e-9\n"), &["gait.dt_s", "1e-9", "from 0.001 to 1 s"]);
    refused(&format!("{WALKER}[gait]\nstep_length_m = 1e-300\n"), &["gait.step_length_m", "1e-300", "at least"]);
    refused(&format!("{WALKER}[gait]\nclearance_m = 1e-300\n"), &["gait.clearance_m", "1e-300", "at least"]);
    refused(&format!("{WALKER}[swarm]\nsettle_deg = 2\n"), &["swarm.settle_deg", "2", "from 0 to 1 degrees"]);
    refused(&format!("{WALKER}[swarm]\nsettle_deg = nan\n"), &["swarm.settle_deg", "NaN"]);
    refused(&format!("{WALKER}[swarm]\nstall_iterations = -1\n"), &["stall_iterations = -1", "expected usize"]);
}

#[test]
fn an_out_that_cannot_hold_a_run_is_refused_before_the_walk() {
    let dir = tempfile::tempdir().unwrap();
    let run =
        |out: &std::path::Path| iziman(&["run", "config/paper.toml", "--out", out.to_str().unwrap(), "--in-process"]);
    // A file.
    let file = dir.path().join("a-file");
    std::fs::write(&file, "mine").unwrap();
    let o = run(&file);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--out"));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    // Under a file.
    let o = run(&file.join("sub"));
    assert_eq!(o.status.code(), Some(2));
    // A directory of someone's files: nothing in it is touched.
    let theirs = dir.path().join("theirs");
    std::fs::create_dir_all(theirs.join("trace")).unwrap();
    std::fs::write(theirs.join("notes.txt"), "keep").unwrap();
    std::fs::write(theirs.join("trace/keep.txt"), "keep").unwrap();
    let o = run(&theirs);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(theirs.join("trace/keep.txt").exists() && theirs.join("notes.txt").exists());
    // A read-only directory (root writes anywhere, so only where permissions bind).
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        let mut p = std::fs::metadata(&ro).unwrap().permissions();
        p.set_readonly(true);
        std::fs::set_permissions(&ro, p).unwrap();
        assert_eq!(run(&ro.join("out")).status.code(), Some(2));
    }
    // A previous run is replaced.
    let prev = dir.path().join("prev");
    assert!(run(&prev).status.success());
    assert!(run(&prev).status.success());
}

#[test]
fn bad_overrides_are_refused_naming_the_override() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for (set, needles) in [
        ("gait.steps", &["--set \"gait.steps\"", "KEY=VALUE"][..]),
        ("gait.stepz=4", &["stepz"]),
        ("gait.steps=0", &["gait.steps", "0"]),
        ("gait.steps=four", &["gait.steps", "four"]),
        ("walker.height_m.x=1", &["walker.height_m is not a table"]),
        ("gait..steps=4", &["not a dotted key"]),
    ] {
        refused_args(&["run", "config/paper.toml", "--out", out.to_str().unwrap(), "--set", set], needles, &out);
    }
}

#[test]
fn a_missing_file_is_named_once_with_its_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.toml");
    for args in [
        vec!["run", missing.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()],
        vec!["check", dir.path().join("nowhere").to_str().unwrap()],
    ] {
        let o = iziman(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.matches("No such file or directory").count(), 1, "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
}

#[test]
fn the_default_walk_needs_no_repository_at_hand() {
    // From a directory with no `config/`: the shipped default walk, in every process layout.
    let dir = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_iziman"))
        .args(["run", "--out", "walk", "--quiet", "--no-plots", "--trace", "off"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let walked = std::fs::read(dir.path().join("walk/trajectory.csv")).unwrap();
    let here = dir.path().join("here");
    crate::run_walk("config/walk.toml", &here, &["--quiet", "--no-plots", "--trace", "off", "--in-process"]);
    assert_eq!(walked, std::fs::read(here.join("trajectory.csv")).unwrap());
}

#[test]
fn a_mistyped_subcommand_gets_a_suggestion() {
    for (typed, meant) in [("rn", "iziman run"), ("chek", "check")] {
        let o = iziman(&[typed]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(meant), "{typed}: {err}");
    }
}

#[test]
fn limits_the_planned_walk_cannot_keep_are_refused_before_it_starts() {
    // The planned walk commits the plan's postures: one beyond a joint limit is known in advance.
    let walk = std::fs::read_to_string(crate::root().join("config/walk.toml")).unwrap();
    refused(
        &(walk + "\n[walker.limits]\nankle_roll = [-5, 5]\n"),
        &["walker.limits.ankle_roll", "[-5.0, 5.0]", "planned walk", "frame 73", "ankle roll"],
    );
}

#[test]
fn a_gait_too_fast_for_the_joint_limits_names_the_limit_and_the_gait_that_needs_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let fast = ["run", "config/human.toml", "--out", out.to_str().unwrap(), "--set", "gait.speed_m_s=1.5"];
    // The first frame the walk could not commit names what it breaks: at the human walker's joint
    // speed limit a knee turning too fast (frame 74), before any posture leaves a joint's range.
    let o = iziman(&fast);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for m in ["gait.max_joint_speed_deg_s 500.0", "frame 74", "planned walk", "m steps at 1.500 m/s", "slower"] {
        assert!(err.contains(m), "error {err:?} does not mention {m:?}");
    }
    // With the speeds free, the ankle's pitch limit (frame 81).
    let free = ["--set", "gait.max_joint_speed_deg_s=100000", "--set", "gait.max_joint_accel_deg_s2=1e9"];
    let o = iziman(&[&fast[..], &free].concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for m in ["walker.limits.ankle_pitch", "frame 81", "planned walk", "m steps at 1.500 m/s", "slower steps"] {
        assert!(err.contains(m), "error {err:?} does not mention {m:?}");
    }
    // Far too fast for the default walker, its ZMP leaves the feet (frame 68).
    let o = iziman(&["run", "--out", out.to_str().unwrap(), "--set", "gait.speed_m_s=100"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    // The refusal names the speed at which these steps plan (0.209 m/s, planned in the search).
    for m in
        ["invalid gait.speed_m_s 100.000", "frame 68", "zero-moment point", "these steps plan at gait.speed_m_s = 0.2"]
    {
        assert!(err.contains(m), "error {err:?} does not mention {m:?}");
    }
    assert!(!out.exists(), "an output directory was created for a bad override");
}

#[test]
fn a_tool_output_in_a_directory_that_does_not_exist_is_refused() {
    let base = tempfile::tempdir().unwrap();
    let run = base.path().join("run");
    crate::run_walk("config/walk.toml", &run, &["--in-process", "--quiet", "--no-plots", "--set", "gait.steps=2"]);
    let missing = base.path().join("missing");
    let d = run.to_str().unwrap();
    for (args, flag, file) in [
        (vec!["view", d, "--out"], "--out", "v.html"),
        (vec!["export", d, "--to", "urdf", "--out"], "--out", "w.urdf"),
        (vec!["inspect", d, "--chrome"], "--chrome", "t.json"),
    ] {
        let target = missing.join(file);
        let mut args = args.clone();
        args.push(target.to_str().unwrap());
        let o = iziman(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && err.contains(target.to_str().unwrap()) && err.contains("existing directory"),
            "{err}"
        );
        assert!(!missing.exists(), "{args:?} created {}", missing.display());
    }
}

#[test]
fn more_rounds_than_iterations_names_both_fields() {
    refused(&format!("{WALKER}[swarm]\niterations = 2\nrounds = 4\n"), &["swarm.rounds", "4", "swarm.iterations (2)"]);
    refused(
        &format!("{WALKER}[swarm]\niterations = 6\nrounds = 4\n"),
        &["swarm.rounds", "divide swarm.iterations (6)"],
    );
}

/// A `trajectory.csv` with its header and no rows, or with a value no chart can span, is refused
/// by every tool that replays, draws or exports it (exit 2, naming the file and what it lacks),
/// and nothing is written: `plot` used to wait forever inside plotters on the empty one, its
/// axes spanning nothing, and `view` wrote a page of no frames.
#[test]
fn a_trajectory_without_frames_or_too_large_to_draw_is_refused_by_the_tools() {
    let base = tempfile::tempdir().unwrap();
    let run = base.path().join("run");
    crate::run_walk("config/walk.toml", &run, &["--in-process", "--quiet", "--no-plots", "--set", "gait.steps=2"]);
    let d = run.to_str().unwrap();
    let written = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let header = written.lines().next().unwrap();
    std::fs::write(run.join("trajectory.csv"), format!("{header}\n")).unwrap();
    let mcap = base.path().join("w.mcap");
    for args in [
        vec!["view", d],
        vec!["zmp", d],
        vec!["compare", d, d],
        vec!["export", d, "--to", "csv"],
        vec!["export", d, "--to", "mcap", "--out", mcap.to_str().unwrap()],
        vec!["plot", d],
    ] {
        let o = iziman(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("trajectory.csv") && err.contains("no frames"), "{args:?}: {err}");
    }
    assert!(!run.join("plots").exists() && !run.join("view.html").exists() && !mcap.exists());
    // `check` reads the file as written: no frames is a broken invariant there, not bad input.
    let o = iziman(&["check", d]);
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(String::from_utf8_lossy(&o.stdout).contains("no frames"));

    let col = header.split(',').position(|c| c == "l_knee_pitch").unwrap();
    let mut lines: Vec<String> = written.lines().map(String::from).collect();
    for (line, v) in [(4, "1.7e308"), (9, "-1.7e308")] {
        let mut cells: Vec<&str> = lines[line].split(',').collect();
        cells[col] = v;
        lines[line] = cells.join(",");
    }
    std::fs::write(run.join("trajectory.csv"), lines.join("\n") + "\n").unwrap();
    let o = iziman(&["plot", d]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("line 5: l_knee_pitch is 1.7e308, too large to draw"), "{err}");
    assert!(!run.join("plots").exists(), "plot left files behind");
}

/// A configuration file larger than any configuration (a device such as `/dev/zero` would be
/// read without end, until the machine's memory is gone), or one that is not UTF-8 text, is
/// refused naming the file and what was expected; so is a `--trace` or `--log` filter with a
/// directive that does not parse, which tracing would skip with a warning.
#[test]
fn a_configuration_too_large_or_not_text_and_a_bad_filter_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let big = dir.path().join("big.toml");
    // Valid TOML (comments), 2 MiB of it.
    std::fs::write(&big, "# a comment line of a configuration file, repeated\n".repeat(41_000)).unwrap();
    let binary = dir.path().join("binary.toml");
    std::fs::write(&binary, b"seed = 1\n\xff\xfe\n").unwrap();
    let o = out.to_str().unwrap();
    for (args, must) in [
        (vec!["run", big.to_str().unwrap(), "--out", o], vec!["big.toml", "more than 1 MiB", "TOML file"]),
        (vec!["config", big.to_str().unwrap()], vec!["big.toml", "more than 1 MiB"]),
        (vec!["run", binary.to_str().unwrap(), "--out", o], vec!["binary.toml", "not UTF-8"]),
        (vec!["run", "--out", o, "--trace", "iziman=bogus"], vec!["--trace", "iziman=bogus", "RUST_LOG syntax"]),
        (vec!["run", "--out", o, "--log", "[[["], vec!["--log", "[[[", "RUST_LOG syntax"]),
    ] {
        refused_args(&args, &must, &out);
    }
}

#[test]
fn a_field_in_range_whose_walk_cannot_be_planned_is_named_before_what_it_breaks() {
    // Every value in range, but the walk they plan breaks something the user did not set: the
    // refusal leads with the field the user set whose default lets the walk plan, then names
    // what breaks.
    let walk = std::fs::read_to_string(crate::root().join("config/walk.toml")).unwrap();
    // A higher swing (in the file, with a slower walk that alone plans) bends the landing ankle
    // past its default limit.
    let high = walk.replace("[gait]\n", "[gait]\nclearance_m = 0.015\nspeed_m_s = 0.18\n");
    assert_ne!(high, walk);
    refused(
        &high.clone(),
        &["invalid gait.clearance_m 0.015", "at its default the walk plans", "walker.limits.ankle_pitch", "frame 409"],
    );
    // A longer double support (by override) makes the derived speed's ZMP margin too small.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let longer = ["--set", "gait.double_support_share=0.375"];
    let must = ["invalid gait.double_support_share 0.375", "gait.speed_m_s 0.199", "zero-moment point"];
    refused_args(&[&["run", "--out", out.to_str().unwrap()][..], &longer].concat(), &must, &out);
    // `iziman config` refuses it the same way.
    refused_args(&[&["config"][..], &longer].concat(), &must, &out);
    // A refusal that names a field the user set is left as it was.
    refused(
        &(high + "\n[walker.limits]\nankle_pitch = [-50, 30]\n"),
        &["invalid walker.limits.ankle_pitch [-50.0, 30.0]", "frame 409"],
    );
}

/// A run whose last writes fail (here `trajectory.csv` is a directory in the way; a full disk
/// does the same) exits 1 naming the write, and its directory stays marked incomplete, so the
/// next run may replace it: before 2026-12-25 (third session) the marker was removed before the
/// writes, and on a full disk the directory was left with nothing but its trace, which the next
/// run refused as "a directory that holds no run".
#[test]
fn a_run_whose_last_writes_fail_stays_marked_incomplete_and_replaceable() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("walk");
    let quick = ["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.steps=1"];
    crate::run_walk("config/walk.toml", &out, &quick);
    std::fs::remove_file(out.join("trajectory.csv")).unwrap();
    std::fs::create_dir_all(out.join("trajectory.csv").join("in-the-way")).unwrap();
    let o = iziman(&[&["run", "config/walk.toml", "--out", out.to_str().unwrap()][..], &quick].concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write"), "{err}");
    let marker = std::fs::read_to_string(out.join("incomplete.json")).expect("incomplete.json stays");
    assert!(marker.contains("cannot write"), "{marker}");
    assert!(!out.join("summary.json").exists(), "a summary beside a failed write");
    std::fs::remove_dir_all(out.join("trajectory.csv")).unwrap();
    crate::run_walk("config/walk.toml", &out, &quick);
    assert!(!out.join("incomplete.json").exists() && out.join("summary.json").exists());
}
