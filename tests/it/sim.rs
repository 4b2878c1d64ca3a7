//! `iziman sim`: the physics replay in MuJoCo. It installs MuJoCo from PyPI on first use (into
//! `target/iziman-cache`), so these tests need the registry once and never skip.

use std::path::Path;
use std::process::Command;

use serde_json::json;

use crate::{root, run_walk, summary};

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
    for config in ["config/paper.toml", "config/paper-human.toml"] {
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
        // And the replay says why: the planned motion itself needs a centre of pressure outside
        // the soles (its inverse dynamics, before any simulation), which no open-loop playback
        // can give it.
        assert!(r["needed_cop_outside_frames"].as_u64().unwrap() > 0, "{config}: {r}");
        assert!(r["needed_cop_max_outside_m"].as_f64().unwrap() > 0.0, "{config}: {r}");
        let first = r["needed_cop_first_outside_s"].as_f64().unwrap();
        assert!(first <= fell, "{config}: the motion is infeasible before the fall: {r}");
    }
}

#[test]
fn the_replay_keeps_a_slow_enough_walk_upright() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    run_walk("config/paper.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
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
    // (A speed of 0.001 would replay the default walk's 4.5 s as 75 minutes of walking.)
    let flags = [
        ("--speed", "0"),
        ("--speed", "0.001"),
        ("--friction", "-1"),
        ("--mass-scale", "nan"),
        ("--stiffness", "1e9"),
        ("--loaded", "0"),
        ("--loaded", "0.6"),
    ];
    for (flag, value) in flags {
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
    // A summary no run could have written is refused before a model is built from it, naming the
    // field: a frame period of a week (the replay would step through 90 years), a walker of a
    // picometre (MuJoCo refuses its bodies), a gravity of 1e308 (a timestep of almost nothing).
    let dir = base.path().join("walk");
    run_walk("config/walk.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    let good = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    for (path, value, named) in [
        (&["dt_s"][..], json!(604800.0), "dt_s is 604800 s"),
        (&["walker", "height_m"][..], json!(1e-12), "walker.height_m"),
        (&["stability", "gravity_m_s2"][..], json!(1e308), "stability.gravity_m_s2"),
    ] {
        let mut s: serde_json::Value = serde_json::from_str(&good).unwrap();
        let (last, parents) = path.split_last().unwrap();
        parents.iter().fold(&mut s, |v, k| &mut v[*k])[*last] = value;
        std::fs::write(dir.join("summary.json"), s.to_string()).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_iziman")).arg("sim").arg(&dir).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{path:?}: {err}");
        assert!(err.contains("summary.json") && err.contains(named), "{path:?}: {err}");
    }
}

#[test]
fn both_planned_walkers_stay_upright_at_their_own_timing() {
    let base = tempfile::tempdir().unwrap();
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off"];
    for (config, h) in [("config/walk.toml", 0.40), ("config/human-plain.toml", 1.75)] {
        let dir = base.path().join(Path::new(config).file_stem().unwrap());
        run_walk(config, &dir, &quiet);
        let (code, r) = sim(&dir, &[]);
        assert!(r["model_error_m"].as_f64().unwrap() < 1e-9, "{config}: {r}");
        assert_eq!(code, 0, "{config}: {r}");
        assert_eq!(r["upright"], true, "{config}: {r}");
        // GAIT.md invariant 12: loaded feet slip less than 1 % of the foot length (measured at the
        // sole's corners: 0.89 % and 0.77 % at every seed from 1 to 20, the pelvis 0.55 % and
        // 0.70 % of h off; docs/PHYSICS.md, "Who carries the moments").
        assert!(r["max_slip_foot_lengths"].as_f64().unwrap() < 0.01, "{config}: {r}");
        assert_eq!(r["holds_invariant_12"], true, "{config}: {r}");
        assert!(r["max_touchdown_error_foot_lengths"].as_f64().unwrap() < 0.25, "{config}: {r}");
        assert!(r["final_pelvis_error_h"].as_f64().unwrap() < 0.02, "{config}: {r}");
        assert!(r["com_rms_error_m"].as_f64().unwrap() < 0.05 * h, "{config}: {r}");
        // The planned motion's own inverse dynamics needs its centre of pressure inside the
        // planned support at every timestep (measured 4.4 mm inside at 0.40 m, 19 mm at 1.75 m).
        assert_eq!(r["needed_cop_outside_frames"].as_u64(), Some(0), "{config}: {r}");
        assert!(r["needed_cop_max_outside_m"].as_f64().unwrap() < 0.0, "{config}: {r}");
        assert_eq!(r["needed_cop_first_outside_s"], serde_json::Value::Null, "{config}: {r}");
        // The moment about the vertical the motion needs from the soles' friction, which their
        // flat soles hold (measured 3.8 % and 3.9 % of weight × height at seed 1).
        let turn = r["needed_free_moment_max_bw_h"].as_f64().unwrap();
        assert!(turn > 0.0 && turn < 0.05, "{config}: {r}");
        assert!((0.0..=r["planned_s"].as_f64().unwrap()).contains(&r["needed_free_moment_worst_s"].as_f64().unwrap()));
    }
    // The slip measure can fail: on a slippery floor (friction 0.3) the same walk stays upright
    // but its loaded feet slide (measured 6.8 % of a foot length).
    let (_, r) = sim(&base.path().join("walk"), &["--friction", "0.3"]);
    assert!(r["max_slip_foot_lengths"].as_f64().unwrap() > 0.01, "{r}");
    assert_eq!((r["upright"].clone(), r["holds_invariant_12"].clone()), (json!(true), json!(false)), "{r}");
    // The report says where: a sole corner of a loaded foot, on the floor.
    let at = &r["max_slip_at"];
    assert!(["left", "right"].contains(&at["leg"].as_str().unwrap()), "{r}");
    assert!(["toe outer", "toe inner", "heel outer", "heel inner"].contains(&at["corner"].as_str().unwrap()), "{r}");
    assert!(at["load_share"].as_f64().unwrap() >= 0.05, "{r}");
    assert!((0.0..=r["simulated_s"].as_f64().unwrap()).contains(&at["t_s"].as_f64().unwrap()), "{r}");
}

#[test]
fn the_human_like_walk_stays_upright_at_its_own_timing_and_holds_its_feet() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("human");
    run_walk("config/human.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    let (code, r) = sim(&dir, &[]);
    assert!(r["model_error_m"].as_f64().unwrap() < 1e-9, "{r}");
    // Upright at 1× (the trunk within 30°, the pelvis above 60 %) since the pelvis sinks over a
    // double support on either side of it and the trailing heel rises at a fifth of it
    // (docs/HUMAN.md); it fell at 4.65 s before.
    assert_eq!(code, 0, "{r}");
    assert_eq!(r["upright"], true, "{r}");
    // Its COM within 4.2 cm rms of the plan (3.8 cm before the ankles shared the double
    // support's moments by load, docs/PHYSICS.md; 5.6 cm with the trunk not turning, 16 cm with
    // the shorter steps and the minimum-jerk pitch curve it had before 2026-12-23,
    // docs/HUMAN.md).
    assert!(r["com_rms_error_m"].as_f64().unwrap() < 0.03 * 1.75, "{r}");
    // GAIT.md invariant 12: its loaded feet slip less than 1 % of a foot length (measured 0.87 %
    // at the sole's corners, a heel; 0.93 % at the trailing toe in toe-off before the ankles
    // shared the double support's moments by load, docs/PHYSICS.md; 1.6 % before a swinging
    // foot kept the end it lifts off and lands on, 2.0 % with the trunk still, docs/HUMAN.md).
    // Its planned motion still needs the centre of pressure outside the support in some frames
    // (46 of 473, in the double supports where the trailing heel rises; 133 of 397 before,
    // docs/HUMAN.md): no more than measured.
    assert_eq!(r["holds_invariant_12"], true, "{r}");
    assert!(r["max_slip_foot_lengths"].as_f64().unwrap() < 0.01, "{r}");
    assert!(r["needed_cop_outside_frames"].as_u64().unwrap() <= 50, "{r}");
    // The trunk turns against the legs' moment about the vertical (`gait.trunk_counter_rotation`,
    // docs/ALGORITHM.md item 20): the motion needs less of it from the soles' friction (measured
    // 2.6 % of weight × height, against 5.8 % for the same walk with its trunk still, at 2.139 s
    // in a heel rise, which the flat-footed walks' 3.8–3.9 % do not reach), it tracks its plan
    // closer and it slips less.
    let still = base.path().join("still");
    run_walk(
        "config/human.toml",
        &still,
        &["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.trunk_counter_rotation=false"],
    );
    let (_, s) = sim(&still, &[]);
    let turn = |r: &serde_json::Value| r["needed_free_moment_max_bw_h"].as_f64().unwrap();
    assert!(turn(&s) > 0.05 && turn(&r) < 0.04, "still: {s}\nturning: {r}");
    assert!(r["com_rms_error_m"].as_f64().unwrap() < s["com_rms_error_m"].as_f64().unwrap(), "{s}\n{r}");
    assert!(r["max_slip_foot_lengths"].as_f64().unwrap() < s["max_slip_foot_lengths"].as_f64().unwrap(), "{s}\n{r}");
    // The turn moves no written point: the two walks differ in the trunk's yaw alone, which stays
    // within a person's few degrees (measured −4.6° to 3.8°).
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    let (a, b) = (read(&dir), read(&still));
    let mut turned = 0.0f64;
    for (x, y) in a.lines().zip(b.lines()).skip(1) {
        let (x, y): (Vec<&str>, Vec<&str>) = (x.split(',').collect(), y.split(',').collect());
        assert_eq!(x[..x.len() - 1], y[..y.len() - 1]);
        assert_eq!(y[y.len() - 1], "0");
        turned = turned.max(x[x.len() - 1].parse::<f64>().unwrap().abs());
    }
    assert!((1.0..10.0).contains(&turned), "the trunk turned at most {turned}°");
}

#[test]
fn a_walk_planned_under_another_gravity_is_written_checked_exported_and_replayed_under_it() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("mars");
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off"];
    run_walk("config/walk.toml", &dir, &[&quiet[..], &["--set", "stability.gravity_m_s2=3.71"]].concat());
    let s = summary(&dir);
    assert_eq!(s["stability"]["gravity_m_s2"], json!(3.71));
    // The ZMP columns are the contract's cart-table ZMP (central difference, the first and last
    // frames at rest) under the walk's own gravity, recomputed here from the COM columns; under
    // 9.81 they would be centimetres away.
    let dt = s["dt_s"].as_f64().unwrap();
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let cols = ["com_x", "com_y", "com_z", "zmp_x", "zmp_y"].map(col);
    let rows: Vec<[f64; 5]> =
        lines.map(|l| l.split(',').collect::<Vec<_>>()).map(|f| cols.map(|c| f[c].parse().unwrap())).collect();
    let off = |g: f64| {
        let mut worst = 0.0f64;
        for k in 0..rows.len() {
            let (ax, ay) = if k == 0 || k + 1 == rows.len() {
                (0.0, 0.0)
            } else {
                let a = |i: usize| (rows[k + 1][i] - 2.0 * rows[k][i] + rows[k - 1][i]) / (dt * dt);
                (a(0), a(1))
            };
            let z = [rows[k][0] - rows[k][2] / g * ax, rows[k][1] - rows[k][2] / g * ay];
            worst = worst.max((z[0] - rows[k][3]).hypot(z[1] - rows[k][4]));
        }
        worst
    };
    assert!(off(3.71) < 1e-9, "the ZMP columns are {} m from the ZMP under 3.71 m/s²", off(3.71));
    assert!(off(9.81) > 1e-2, "{}", off(9.81));
    let o = crate::iziman(&["check", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    // `iziman zmp` judges the walk under its own gravity unless told another.
    let zmp = |extra: &[&str]| {
        let o = crate::iziman(&[&["zmp", dir.to_str().unwrap(), "--speeds", "1", "--json"], extra].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    assert_eq!(zmp(&[]), zmp(&["--gravity", "3.71"]));
    assert_ne!(zmp(&[]), zmp(&["--gravity", "9.81"]));
    // The exported model falls under the same gravity, and the walk stays upright in it.
    let xml = base.path().join("mars.xml");
    let o = crate::iziman(&["export", dir.to_str().unwrap(), "--to", "mjcf", "--out", xml.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&xml).unwrap().contains("gravity=\"0 0 -3.71\""));
    let (code, r) = sim(&dir, &[]);
    assert_eq!((code, r["holds_invariant_12"].clone()), (0, json!(true)), "{r}");
    assert_eq!(r["needed_cop_outside_frames"].as_u64(), Some(0), "{r}");
}

#[test]
fn a_foot_that_bounces_as_it_lands_is_told_apart_from_one_sliding() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    run_walk("config/walk.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    let share = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap();
    // The shipped gains, a fifth softer and a quarter stiffer: no foot leaves the floor once it
    // has carried weight, and most of the slip is sliding (measured 0.80 of 0.89 % of a foot
    // length at 1×, 0.62 % at 0.8×, 0.77 % at 1.25×). Before the swing's forward travel ended
    // ahead of its touchdown (`plan::SWING_ARRIVES`), a foot bounced at 1.25× (4.8 %).
    for k in [None, Some("0.8"), Some("1.25")] {
        let (_, r) = sim(&dir, &k.map(|k| vec!["--stiffness", k]).unwrap_or_default());
        assert_eq!(r["touchdown_bounces"], json!(0), "{k:?}: {r}");
        let (slip, slide) = (share(&r, "max_slip_foot_lengths"), share(&r, "max_slide_foot_lengths"));
        assert!(slide <= slip && slip < 0.01, "{k:?}: {r}");
    }
    // Servos 30 % softer: landing a little early, a foot bounces off the floor and lands again
    // a millimetre away. Invariant 12's slip counts from where each corner first touched, so it
    // fails (measured 1.16 %); the sliding on the floor stays under 1 % (0.54 %), and the report
    // says how often a foot bounced.
    let (_, r) = sim(&dir, &["--stiffness", "0.7"]);
    assert_eq!((r["upright"].clone(), r["holds_invariant_12"].clone()), (json!(true), json!(false)), "{r}");
    assert!(r["touchdown_bounces"].as_u64().unwrap() > 0, "{r}");
    assert!(share(&r, "max_slip_foot_lengths") > 0.01 && share(&r, "max_slide_foot_lengths") < 0.01, "{r}");
    assert!(["left", "right"].contains(&r["max_slide_at"]["leg"].as_str().unwrap()), "{r}");
    // Much stiffer servos make a loaded foot chatter on the floor: then it slides (3.6 %).
    let (_, r) = sim(&dir, &["--stiffness", "8"]);
    assert!(share(&r, "max_slide_foot_lengths") > 0.02, "{r}");
}

#[test]
fn the_walks_hold_their_feet_from_whatever_load_a_foot_counts_as_loaded() {
    // Invariant 12 measures a foot's slip while it is loaded; how much weight makes a foot
    // loaded is the replay's choice (`--loaded`, 5 % of the body's weight by default). When the
    // ankles shared the double support's moments equally, a landing foot carrying a few per cent
    // of the weight took half of them, rocked, and its corners moved about a millimetre: the
    // default walk slipped 1.45 % counted from 1 % of the weight and 0.70 % from 5 %, and the
    // same walk of 4 steps 1.69 % from 5 % (docs/PHYSICS.md, "Who carries the moments"). Now
    // each walk slips the same from any load, none of its feet bounces, and the slip is the
    // foot's, not the threshold's.
    let base = tempfile::tempdir().unwrap();
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off"];
    for steps in ["4", "10"] {
        let dir = base.path().join(format!("walk-{steps}"));
        run_walk("config/walk.toml", &dir, &[&quiet[..], &["--set", &format!("gait.steps={steps}")]].concat());
        let mut slips = Vec::new();
        for loaded in ["0.01", "0.05", "0.2"] {
            let (code, r) = sim(&dir, &["--loaded", loaded]);
            assert_eq!((code, r["holds_invariant_12"].clone()), (0, json!(true)), "{steps} steps from {loaded}: {r}");
            assert_eq!(r["touchdown_bounces"], json!(0), "{steps} steps from {loaded}: {r}");
            assert_eq!(r["loaded"].as_f64(), loaded.parse().ok(), "{r}");
            slips.push(r["max_slip_foot_lengths"].as_f64().unwrap());
        }
        // Measured 0.71–0.72 % (4 steps) and 0.88–0.89 % (10 steps).
        let (lo, hi) = slips.iter().fold((f64::MAX, 0.0f64), |(lo, hi), s| (lo.min(*s), hi.max(*s)));
        assert!(hi - lo < 0.001, "{steps} steps: the slip depends on the threshold: {slips:?}");
    }
}

/// `iziman sim DIR` with its scratch directories under `tmp`, not waited for.
fn spawn_sim(dir: &Path, tmp: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_iziman"))
        .arg("sim")
        .arg(dir)
        .env("IZIMAN_CACHE_DIR", root().join("target/iziman-cache"))
        .env("TMPDIR", tmp)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("iziman runs")
}

/// The scratch directories of replays under `tmp`.
fn scratch(tmp: &Path) -> Vec<String> {
    let names = std::fs::read_dir(tmp).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned());
    names.filter(|n| n.starts_with("iziman-sim-")).collect()
}

/// A replay ended by a signal: on SIGTERM (or Ctrl-C) `iziman sim` kills its MuJoCo process,
/// removes its scratch directory and exits 130; killed outright, its MuJoCo process dies with it
/// (the parent-death signal) and the next replay removes the scratch directory it left. Before
/// 2026-12-25 either signal left the MuJoCo process running its replay to the end, and its
/// scratch directory behind.
#[test]
fn a_replay_ended_by_a_signal_leaves_nothing_running_or_behind() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    let long = ["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.steps=40"];
    run_walk("config/walk.toml", &dir, &long);
    let tmp = base.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    // MuJoCo installed beforehand (a first use installs it), so that the signals meet a replay.
    sim(&dir, &["--speed", "20"]);
    let needle = tmp.display().to_string();
    for sig in [libc::SIGTERM, libc::SIGKILL] {
        let child = spawn_sim(&dir, &tmp);
        let until = Instant::now() + Duration::from_secs(60);
        let replay = loop {
            if let Some(&(pid, _)) = crate::runtime::processes_naming(&needle).first() {
                break pid;
            }
            assert!(Instant::now() < until, "no replay started");
            std::thread::sleep(Duration::from_millis(5));
        };
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, sig) };
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        if sig == libc::SIGTERM {
            assert_eq!(o.status.code(), Some(130), "{err}");
            assert!(err.contains("interrupted"), "{err}");
            assert!(scratch(&tmp).is_empty(), "{:?}", scratch(&tmp));
        } else {
            assert_eq!(o.status.signal(), Some(libc::SIGKILL), "{err}");
        }
        let until = Instant::now() + Duration::from_secs(5);
        while crate::runtime::alive(replay) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(!crate::runtime::alive(replay), "the MuJoCo replay outlived iziman sim (signal {sig})");
    }
    // What the killed replay left, the next one removes.
    assert_eq!(scratch(&tmp).len(), 1, "{:?}", scratch(&tmp));
    let o = spawn_sim(&dir, &tmp).wait_with_output().unwrap();
    assert!(o.status.code() == Some(0) || o.status.code() == Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(scratch(&tmp).is_empty(), "{:?}", scratch(&tmp));
}

/// `IZIMAN_SIM_KEEP=1` keeps a replay's model, plan and script where it says, and the next
/// replay leaves them there: before 2026-12-25 (later) the next replay's sweep took the kept
/// directory, named after its finished process, for a killed replay's and removed it.
#[test]
fn a_kept_replay_survives_the_next_replay() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    run_walk("config/walk.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--set", "gait.steps=1"]);
    let tmp = base.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let replay = |keep: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_iziman"));
        c.arg("sim").arg(&dir).env("IZIMAN_CACHE_DIR", root().join("target/iziman-cache")).env("TMPDIR", &tmp);
        if keep {
            c.env("IZIMAN_SIM_KEEP", "1");
        }
        let o = c.output().expect("iziman runs");
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = replay(true);
    let kept = err.lines().find_map(|l| l.strip_prefix("kept ")).unwrap_or_else(|| panic!("{err}")).to_owned();
    let kept = Path::new(&kept);
    for f in ["model.xml", "plan.json"] {
        assert!(kept.join(f).is_file(), "{f} not in {}: {err}", kept.display());
    }
    replay(false);
    assert!(kept.join("model.xml").is_file(), "the next replay removed {}", kept.display());
    assert_eq!(scratch(&tmp), [kept.file_name().unwrap().to_string_lossy().into_owned()]);
}
