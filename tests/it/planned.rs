//! The planned walk (`[stability] model = "planned"`): footsteps, timing and the COM path planned
//! ahead, every frame's contract ZMP on the support polygon, the same bytes in every process
//! layout, and the timing scaled from the body.

use std::path::Path;

use crate::{iziman, run_walk, summary};

/// `trajectory.csv` rows as maps from column to value.
fn rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
}

fn f(r: &std::collections::HashMap<String, String>, k: &str) -> f64 {
    r[k].parse().unwrap()
}

#[test]
fn the_planned_walk_keeps_its_zmp_inside_the_feet_and_is_the_same_in_every_layout() {
    for (config, height) in [("config/walk.toml", 0.40), ("config/human-plain.toml", 1.75)] {
        planned_walk(config, height);
    }
}

fn planned_walk(config: &str, height: f64) {
    let base = tempfile::tempdir().unwrap();
    let (one, many) = (base.path().join("one"), base.path().join("many"));
    run_walk(config, &one, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    run_walk(config, &many, &["--quiet", "--no-plots", "--trace", "off"]);
    let a = std::fs::read(one.join("trajectory.csv")).unwrap();
    assert_eq!(a, std::fs::read(many.join("trajectory.csv")).unwrap(), "one process and many differ");

    let s = summary(&one);
    assert_eq!(s["stability"]["model"], "planned");
    let g = &s["gait"];
    let (dt, min_margin) = (g["dt_s"].as_f64().unwrap(), g["min_margin_m"].as_f64().unwrap());
    // Timing from the body: 20 ms · √(h / 1.75 m); steps of 0.15 h.
    assert!((dt - 0.02 * (height / 1.75f64).sqrt()).abs() < 1e-12, "{g}");
    assert!((g["step_length_m"].as_f64().unwrap() - 0.15 * height).abs() < 1e-12, "{g}");
    let r = rows(&one);
    assert_eq!(s["frames"].as_u64().unwrap() as usize, r.len());
    // Invariant 9, recomputed here from the written COM: the central difference, at rest at both
    // ends, inside the frame's support polygon (the written margin is the checker's concern).
    for k in 0..r.len() {
        let zm = f(&r[k], "zmp_margin");
        assert!(zm >= min_margin - 1e-9, "frame {k}: ZMP margin {zm}");
        if k > 0 && k + 1 < r.len() {
            for ax in ["x", "y"] {
                let c = |i: usize| f(&r[i], &format!("com_{ax}"));
                let z = f(&r[k], "com_z");
                let p = c(k) - z / 9.81 * (c(k + 1) - 2.0 * c(k) + c(k - 1)) / (dt * dt);
                assert!((p - f(&r[k], &format!("zmp_{ax}"))).abs() < 1e-9, "frame {k}");
            }
        }
    }
    // Every joint's acceleration within the limit written in the summary.
    let amax = g["max_joint_accel_deg_s2"].as_f64().unwrap();
    for j in ["l_hip_pitch", "l_knee_pitch", "l_ankle_pitch", "r_hip_pitch", "r_knee_pitch", "r_ankle_pitch"] {
        for k in 1..r.len() - 1 {
            let a = (f(&r[k + 1], j) - 2.0 * f(&r[k], j) + f(&r[k - 1], j)) / (dt * dt);
            assert!(a.abs() <= amax * (1.0 + 1e-9), "{j} frame {k}: {a} °/s²");
        }
    }
    // Ten steps, the double support a natural share of the step.
    assert_eq!(s["steps"], 10);
    let ds = r.iter().filter(|x| x["phase"] == "double").count() as f64;
    let share = g["double_support_s"].as_f64().unwrap()
        / (g["double_support_s"].as_f64().unwrap() + g["single_support_s"].as_f64().unwrap());
    assert!((0.1..=0.35).contains(&share), "{share}");
    // Invariant 8: the phase durations written are those the walk used, whole frames: every
    // single support, and every double support between two of them, lasts exactly as long.
    let mut runs: Vec<(String, usize)> = Vec::new();
    for x in &r {
        match runs.last_mut() {
            Some((p, n)) if *p == x["phase"] => *n += 1,
            _ => runs.push((x["phase"].clone(), 1)),
        }
    }
    let written = |k: &str| g[k].as_f64().unwrap();
    for (i, (phase, n)) in runs.iter().enumerate() {
        let between = i > 0 && i + 1 < runs.len();
        let k = if phase == "single" { "single_support_s" } else { "double_support_s" };
        if phase == "single" || between {
            assert!(
                (*n as f64 * dt - written(k)).abs() < 1e-12,
                "phase {i} ({phase}): {n} frames against {k} {}",
                written(k)
            );
        }
    }
    // Invariant 11 without a tolerance: each swing's sole (the lower of its heel and toe) rises
    // to the clearance at least, not a rounding error below it.
    let clearance = written("clearance_m");
    let mut k = 0;
    while k < r.len() {
        if r[k]["phase"] != "single" {
            k += 1;
            continue;
        }
        let leg = if r[k]["support"] == "left" { "r" } else { "l" };
        let mut top = f64::MIN;
        while k < r.len() && r[k]["phase"] == "single" {
            top = top.max(f(&r[k], &format!("{leg}_heel_z")).min(f(&r[k], &format!("{leg}_toe_z"))));
            k += 1;
        }
        assert!(top >= clearance, "a swing ending at frame {k} rises {top} m, under the clearance {clearance}");
    }
    let period = written("single_support_s") + written("double_support_s");
    assert!((written("speed_m_s") - g["step_length_m"].as_f64().unwrap() / period).abs() < 1e-12, "{g}");
    assert!(ds < r.len() as f64, "some frames are single support");
    // No lateral sway wider than the stance needs: the COM stays between the two ankles' lines,
    // and sways at most to the middle of each (its ZMP target is inside the sole's centre line).
    for (k, x) in r.iter().enumerate() {
        let (ly, ry, cy) = (f(x, "l_ankle_y"), f(x, "r_ankle_y"), f(x, "com_y"));
        let inside = (cy - ly.min(ry)).min(ly.max(ry) - cy) / (ly - ry).abs();
        assert!(inside >= 0.2, "frame {k}: the COM is {inside} of the stance width inside an ankle");
    }
    let check = iziman(&["check", one.to_str().unwrap()]);
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stdout));
}

#[test]
fn a_step_the_legs_cannot_reach_is_refused_before_the_walk() {
    let base = tempfile::tempdir().unwrap();
    let cfg = base.path().join("far.toml");
    let text = std::fs::read_to_string(crate::root().join("config/walk.toml")).unwrap();
    std::fs::write(&cfg, text.replace("steps = 10", "steps = 10\nstep_length_m = 0.2")).unwrap();
    let out = base.path().join("out");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--in-process"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("gait.step_length_m") && err.contains("reach"), "{err}");
    assert!(!out.join("trajectory.csv").exists());
}

/// A walk faster than the walker's feet can hold its ZMP on is refused before it starts, naming
/// the speed and the frame, instead of failing in that frame (0.22 m/s for the default walker
/// failed after 109 frames before the check; since the swing's forward travel ends before its
/// touchdown, `plan::SWING_ARRIVES`, it is refused in frame 108, and 0.205 m/s walks).
#[test]
fn a_walk_too_fast_for_the_feet_is_refused_before_it_starts() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("fast");
    let o = iziman(&["run", "config/walk.toml", "--out", out.to_str().unwrap(), "--set", "gait.speed_m_s=0.22"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for m in ["gait.speed_m_s", "0.220", "zero-moment point", "frame 108", "gait.min_margin_m"] {
        assert!(err.contains(m), "{err:?} does not mention {m:?}");
    }
    assert!(!out.exists(), "an output directory was made for a refused walk");
    // A speed set by the Froude number is refused under that field.
    let o = iziman(&["run", "config/walk.toml", "--out", out.to_str().unwrap(), "--set", "gait.froude=0.03"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(2) && err.contains("invalid gait.froude 0.03: too fast"), "{err}");
    let ok = base.path().join("ok");
    run_walk(
        "config/walk.toml",
        &ok,
        &["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.speed_m_s=0.205"],
    );
    let c = iziman(&["check", ok.to_str().unwrap()]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stdout));
}

/// A planned walk with a posture the walker cannot take is refused before it starts, naming the
/// speed, the frame and why: the human walker's 0.515 m steps at 0.246 m/s put a trailing foot
/// 5 mm beyond its leg's reach in frame 178, where the walk used to stop (the stability agent
/// vetoing the committed posture, `kinematic_inconsistency`, exit 1). Shorter steps at that speed
/// walk and keep every invariant.
#[test]
fn a_planned_posture_the_walker_cannot_take_is_refused_before_it_starts() {
    let base = tempfile::tempdir().unwrap();
    let quiet = ["--quiet", "--no-plots", "--trace", "off", "--in-process"];
    let out = base.path().join("refused");
    let o = iziman(
        &[&["run", "config/human.toml", "--out", out.to_str().unwrap(), "--set", "gait.speed_m_s=0.246"], &quiet[..]]
            .concat(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for m in ["invalid gait.speed_m_s 0.246", "frame 178", "does not reach its planned foot", "shorter steps"] {
        assert!(err.contains(m), "{err:?} does not mention {m:?}");
    }
    assert!(!out.exists(), "an output directory was made for a refused walk");
    let ok = base.path().join("ok");
    run_walk(
        "config/human.toml",
        &ok,
        &[&quiet[..], &["--set", "gait.speed_m_s=0.246", "--set", "gait.step_length_m=0.45"]].concat(),
    );
    let c = iziman(&["check", ok.to_str().unwrap()]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stdout));
}

/// A frame vetoed because the search missed the plan's posture is searched again with every
/// iteration run (under the planned rule a swarm's search ends after one iteration without a
/// better best). With a fast robot's joint speed limit, `gait.max_joint_speed_deg_s = 2000`, and
/// a box as wide as it allows, `swarm.search_speed_deg_s = 800` (its default before the box was
/// bounded by the plan's motions), the human walk used to fail in frame 121, and with
/// `gait.dt_s = 0.06` the plain human walk in frame 87 (`off_plan`, the committed posture vetoed
/// too, exit 1); now both walk every invariant, the same bytes in one process and in many (the
/// plain walk at `gait.dt_s = 0.065`, where its search misses the plan twice on today's plan).
#[test]
fn a_frame_retried_after_a_veto_is_searched_to_the_end_and_a_fast_joint_limit_walks() {
    let base = tempfile::tempdir().unwrap();
    for (config, set) in [
        (
            "config/human.toml",
            &["--set", "gait.max_joint_speed_deg_s=2000", "--set", "swarm.search_speed_deg_s=800"][..],
        ),
        ("config/human-plain.toml", &["--set", "gait.dt_s=0.065"]),
    ] {
        let args = [&["--quiet", "--no-plots"], set].concat();
        let (one, many) = crate::walk_both_ways(config, base.path(), &args);
        let inspect = iziman(&["inspect", one.to_str().unwrap()]);
        let report = String::from_utf8_lossy(&inspect.stdout);
        assert!(report.contains("off_plan"), "{set:?}: no frame was retried, the test shows nothing: {report}");
        let c = iziman(&["check", one.to_str().unwrap()]);
        assert!(c.status.success(), "{set:?}: {}", String::from_utf8_lossy(&c.stdout));
        std::fs::remove_dir_all(&one).unwrap();
        std::fs::remove_dir_all(&many).unwrap();
    }
}

/// Under the planned rule the swarms' default box is at most half the plan's fastest joint speed
/// (`swarm.search_speed_deg_s`; otherwise 0.4 of the joint speed limit): with a fast servo's limit
/// the box of 0.4 of it spread the swarm so far from the plan that every retry of a frame was
/// off it (human.toml at 1 m/s with `gait.max_joint_speed_deg_s` 1500 stopped in frame 109, 3000
/// at 1.2 m/s in frame 101, exit 1). Now they walk every invariant, the same bytes in one process
/// and in many, and `iziman config` prints the bounded box, which walks the same bytes when
/// given.
#[test]
fn a_fast_servo_walks_at_a_persons_speed_its_search_box_bounded_by_the_plan() {
    let base = tempfile::tempdir().unwrap();
    for (limit, speed) in [("1500", "1.0"), ("3000", "1.2")] {
        let set = [
            format!("gait.max_joint_speed_deg_s={limit}"),
            format!("gait.speed_m_s={speed}"),
            "gait.max_joint_accel_deg_s2=60000".into(),
        ];
        let args: Vec<&str> = set.iter().flat_map(|s| ["--set", s.as_str()]).collect();
        let (one, many) =
            crate::walk_both_ways("config/human.toml", base.path(), &[&["--quiet", "--no-plots"], &args[..]].concat());
        let c = iziman(&["check", one.to_str().unwrap()]);
        assert!(c.status.success(), "{set:?}: {}", String::from_utf8_lossy(&c.stdout));
        // The printed default: bounded (under 0.4 of the limit), and the same walk when given.
        let o = iziman(&[&["config", "config/human.toml"], &args[..]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let printed = String::from_utf8(o.stdout).unwrap();
        let search = crate::number_after(&printed, "\nsearch_speed_deg_s = ", " ")
            .expect("iziman config prints the search speed");
        assert!(search < 0.4 * limit.parse::<f64>().unwrap(), "{set:?}: the box is {search}°/s");
        let file = base.path().join("printed.toml");
        std::fs::write(&file, &printed).unwrap();
        let again = base.path().join("again");
        run_walk(file.to_str().unwrap(), &again, &["--quiet", "--no-plots", "--in-process"]);
        let bytes = |d: &Path| std::fs::read(d.join("trajectory.csv")).unwrap();
        assert!(bytes(&again) == bytes(&one), "{set:?}: the printed configuration walks other bytes");
        for d in [one, many, again] {
            std::fs::remove_dir_all(d).unwrap();
        }
    }
}

/// Joint speed and acceleration limits the planned walk exceeds are refused before it starts,
/// naming the field, the frame and the joint (with `gait.max_joint_speed_deg_s = 188` the walk
/// used to stop in frame 86, the stability agent vetoing the committed posture, exit 1), and so
/// is a COM acceleration limit its changes of phase exceed (with `gait.max_com_accel_m_s2 = 1`
/// the walk used to end, exit 0, breaking invariant 10 in 18 frames). The refusal is tight:
/// limits just above the fastest turn, acceleration and COM jump of the written walk walk, in one
/// process and in many, and keep every invariant; limits just under them are refused, and a
/// joint's refusal names the fastest turn or acceleration as the least limit that walks. (The
/// speed limit also sets the swarms' search speed, so those walks are not the same bytes.)
#[test]
fn speed_and_acceleration_limits_the_plan_exceeds_are_refused_before_it_starts() {
    let base = tempfile::tempdir().unwrap();
    let quiet = ["--quiet", "--no-plots", "--trace", "off"];
    let first = base.path().join("first");
    run_walk("config/walk.toml", &first, &[&quiet[..], &["--in-process"]].concat());
    let text = std::fs::read_to_string(first.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let names = ["hip_pitch", "hip_roll", "knee_pitch", "ankle_pitch", "ankle_roll"];
    let joints: Vec<usize> = ["l_", "r_"]
        .iter()
        .flat_map(|side| names.iter().map(move |n| format!("{side}{n}")))
        .map(|n| header.iter().position(|h| *h == n).unwrap())
        .collect();
    let q: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            joints.iter().map(|&c| cells[c].parse().unwrap()).collect()
        })
        .collect();
    let dt = summary(&first)["dt_s"].as_f64().unwrap();
    // The fastest turn and acceleration of any joint in the written walk (the first frame is
    // judged against the stance it starts from, itself).
    let fastest = |f: &dyn Fn(usize, usize) -> f64| {
        (1..q.len())
            .flat_map(|k| (0..joints.len()).map(move |j| (k, j)))
            .map(|(k, j)| f(k, j).abs())
            .fold(0.0, f64::max)
    };
    let speed = fastest(&|k, j| (q[k][j] - q[k - 1][j]) / dt);
    let accel = fastest(&|k, j| (q[k][j] - 2.0 * q[k - 1][j] + q[k.max(2) - 2][j]) / (dt * dt));
    // And the largest jump of the COM's horizontal velocity at a change of phase (invariant 10),
    // as a COM acceleration over one frame.
    let column = |name: &str| -> Vec<String> {
        let c = header.iter().position(|h| *h == name).unwrap();
        text.lines().skip(1).map(|l| l.split(',').nth(c).unwrap().to_string()).collect()
    };
    let (phase, x, y) = (column("phase"), column("com_x"), column("com_y"));
    let com: Vec<[f64; 2]> = x.iter().zip(&y).map(|(x, y)| [x.parse().unwrap(), y.parse().unwrap()]).collect();
    let jump = (1..com.len() - 1)
        .filter(|&i| phase[i] != phase[i - 1])
        .map(|i| {
            let d = |a: usize| (com[i + 1][a] - 2.0 * com[i][a] + com[i - 1][a]) / dt;
            d(0).hypot(d(1)) / dt
        })
        .fold(0.0, f64::max);
    for (field, most) in [
        ("gait.max_joint_speed_deg_s", speed),
        ("gait.max_joint_accel_deg_s2", accel),
        ("gait.max_com_accel_m_s2", jump),
    ] {
        let out = base.path().join("refused");
        let under = format!("{field}={}", most * 0.99);
        let o = iziman(
            &[&["run", "config/walk.toml", "--out", out.to_str().unwrap(), "--set", &under], &quiet[..]].concat(),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{under}: {err}");
        for m in [format!("invalid {field}"), "of the planned walk".into(), "frame ".into()] {
            assert!(err.contains(&m), "{err:?} does not mention {m:?}");
        }
        // A joint's limit is refused with the least limit the whole walk needs: its fastest turn
        // or acceleration, which the written walk's is.
        if field != "gait.max_com_accel_m_s2" {
            let needed = crate::number_after(&err, "the whole walk needs at least ", "°")
                .unwrap_or_else(|| panic!("{under} does not say what the walk needs: {err}"));
            assert!((needed / most - 1.0).abs() < 1e-3, "{under}: needs {needed}, the walk's fastest is {most}");
        }
        assert!(!out.exists(), "an output directory was made for a refused walk");
        let over = format!("{field}={}", most * 1.001);
        for mode in [&["--in-process"][..], &[]] {
            let ok = base.path().join("ok");
            run_walk("config/walk.toml", &ok, &[&quiet[..], mode, &["--set", &over]].concat());
            let c = iziman(&["check", ok.to_str().unwrap()]);
            assert!(c.status.success(), "{over}: {}", String::from_utf8_lossy(&c.stdout));
            std::fs::remove_dir_all(&ok).unwrap();
        }
    }
}

/// Under the planned rule a frame's search ends once it has stalled or settled: the committed
/// walk is the one every iteration and round gives, to 1e-9 (the stability agent moves the
/// searched posture onto the plan), for well under two thirds of the evaluations; and both walks
/// keep every invariant. Under the static rule every iteration runs, as the paper has it.
#[test]
fn the_search_ends_once_the_committed_posture_has_settled() {
    let base = tempfile::tempdir().unwrap();
    let (ended, full) = (base.path().join("ended"), base.path().join("full"));
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.steps=4"];
    run_walk("config/walk.toml", &ended, &quiet);
    let every = ["--set", "swarm.stall_iterations=0", "--set", "swarm.settle_deg=0"];
    run_walk("config/walk.toml", &full, &[&quiet[..], &every[..]].concat());
    for dir in [&ended, &full] {
        let o = iziman(&["check", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    }
    let (a, b) = (rows(&ended), rows(&full));
    assert_eq!(a.len(), b.len());
    let mut largest = 0.0f64;
    for (ra, rb) in a.iter().zip(&b) {
        for (k, v) in ra {
            if let (Ok(x), Ok(y)) = (v.parse::<f64>(), rb[k].parse::<f64>()) {
                largest = largest.max((x - y).abs());
            } else {
                assert_eq!(v, &rb[k], "{k}");
            }
        }
    }
    assert!(largest < 1e-9, "the walks differ by {largest}");
    let (se, sf) = (summary(&ended), summary(&full));
    assert_eq!((se["swarm"]["stall_iterations"].as_u64(), se["swarm"]["settle_deg"].as_f64()), (Some(1), Some(1e-6)));
    let evaluations = |s: &serde_json::Value| s["evaluations"].as_f64().unwrap();
    assert!(evaluations(&se) < 0.6 * evaluations(&sf), "{} of {}", evaluations(&se), evaluations(&sf));
    assert!(se["rounds"].as_u64() < sf["rounds"].as_u64());

    // The static rule runs every iteration and round unless told otherwise.
    let (plain, told) = (base.path().join("plain"), base.path().join("told"));
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.steps=2"];
    run_walk("config/paper.toml", &plain, &quiet);
    run_walk("config/paper.toml", &told, &[&quiet[..], &every[..]].concat());
    assert_eq!(
        std::fs::read(plain.join("trajectory.csv")).unwrap(),
        std::fs::read(told.join("trajectory.csv")).unwrap()
    );
    assert_eq!(summary(&plain)["swarm"]["stall_iterations"], 0);
}

/// Across processes the next frame's first stage is asked while the stability agent judges
/// (`launch.ask_ahead`): the walk is the same bytes as asked in turn, in one process and in many,
/// also when vetoes throw what was asked ahead away (the vetoed walk the same bytes as the one
/// asked in turn, and valid).
#[test]
fn asking_ahead_changes_nothing_also_when_the_stability_agent_vetoes() {
    let _g = crate::runtime::serial();
    let base = tempfile::tempdir().unwrap();
    let dir = |n: &str| base.path().join(n);
    let quiet = ["--quiet", "--no-plots", "--set", "gait.steps=3"];
    run_walk("config/walk.toml", &dir("one"), &[&quiet[..], &["--in-process"]].concat());
    run_walk("config/walk.toml", &dir("ahead"), &[&quiet[..], &["--trace", "debug"]].concat());
    run_walk("config/walk.toml", &dir("in-turn"), &[&quiet[..], &["--set", "launch.ask_ahead=false"]].concat());
    let csv = |n: &str| std::fs::read(dir(n).join("trajectory.csv")).unwrap();
    assert_eq!(csv("ahead"), csv("one"));
    assert_eq!(csv("in-turn"), csv("one"));
    let trace = |n: &str| std::fs::read_to_string(dir(n).join("trace/coordinator.jsonl")).unwrap();
    let frames = summary(&dir("one"))["frames"].as_u64().unwrap() as usize;
    // Every frame but the first and the last was asked ahead, and nothing was thrown away.
    assert_eq!(trace("ahead").matches("the next frame's first stage asked ahead").count(), frames - 2);
    assert_eq!(trace("ahead").matches("thrown away").count(), 0);

    // A stability agent that vetoes every fifth posture it would accept.
    let veto = format!("launch.stability=[{:?},\"--every\",\"5\"]", crate::runtime::bin("iziman-fault-veto"));
    let vetoed = [&quiet[..], &["--set", &veto]].concat();
    run_walk("config/walk.toml", &dir("v-ahead"), &[&vetoed[..], &["--trace", "debug"]].concat());
    run_walk("config/walk.toml", &dir("v-in-turn"), &[&vetoed[..], &["--set", "launch.ask_ahead=false"]].concat());
    assert_eq!(csv("v-ahead"), csv("v-in-turn"));
    let vetoes = summary(&dir("v-ahead"))["vetoes"].as_u64().unwrap();
    assert!(vetoes > 10, "{vetoes} vetoes");
    assert_eq!(summary(&dir("v-in-turn"))["vetoes"].as_u64(), Some(vetoes));
    let thrown = trace("v-ahead").matches("thrown away").count() as u64;
    assert!(thrown > 0 && thrown <= vetoes, "{thrown} thrown away for {vetoes} vetoes");
    for n in ["ahead", "v-ahead"] {
        let o = iziman(&["check", dir(n).to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    }
}

/// A swarm killed in the middle of a planned walk — while the next frame's first stage may be
/// asked ahead of it — is restarted, and the walk is the same bytes as in one process.
#[test]
fn a_swarm_killed_while_asked_ahead_is_restarted_and_the_walk_is_the_same() {
    use crate::runtime::{finish, launch, serial, slot_pid, wait_for_agents};
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(crate::root().join("config/walk.toml")).unwrap();
    let cfg = dir.path().join("long.toml");
    std::fs::write(&cfg, text.replace("particles = 20", "particles = 100").replace("steps = 10", "steps = 40"))
        .unwrap();
    let (one, many) = (dir.path().join("one"), dir.path().join("many"));
    run_walk(cfg.to_str().unwrap(), &one, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    let child = launch(&cfg, &many, &[]);
    let agents = wait_for_agents(child.id());
    // Once a hundred frames are committed (of about 1,800), whatever the machine's speed.
    let trace = many.join("trace/coordinator.jsonl");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while std::fs::read_to_string(&trace).map_or(0, |t| t.matches("\"message\":\"commit\"").count()) < 100 {
        assert!(std::time::Instant::now() < until, "no hundred frames committed");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on a pid just read: the left ankle's swarm, asked ahead whenever the left
    // leg roots the chain.
    unsafe { libc::kill(slot_pid(&agents, 2) as i32, libc::SIGKILL) };
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    assert_eq!(summary(&many)["restarts"], 1, "the kill came after the walk");
    assert_eq!(std::fs::read(many.join("trajectory.csv")).unwrap(), std::fs::read(one.join("trajectory.csv")).unwrap());
}
