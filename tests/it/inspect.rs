//! `iziman inspect`: the report, `--frame`, `--json` and the Chrome export, on real runs.

use std::path::Path;
use std::time::Duration;

use crate::runtime::{bin, config, finish, launch, serial, slot_pid, wait_for_agents, wait_until_walking};
use crate::{iziman, summary};

fn inspect_json(dir: &Path) -> serde_json::Value {
    let o = iziman(&["inspect", dir.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("inspect --json is JSON")
}

#[test]
fn inspect_reports_every_step_and_the_chrome_export_has_eight_tracks() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&["run", "config/paper.toml", "--out", out.to_str().unwrap()]);
    assert!(o.status.success());
    let r = inspect_json(&out);
    let steps = r["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 10, "{steps:?}");
    assert!(steps.iter().all(|s| s["single_frames"].as_u64().unwrap() > 0 && s["search_rounds"].as_u64().unwrap() > 0));
    assert_eq!(r["vetoes"], summary(&out)["vetoes"]);
    assert_eq!(r["agents"].as_object().unwrap().keys().filter(|k| k.starts_with("swarm-")).count(), 6);
    let text = iziman(&["inspect", out.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&text.stdout);
    for needle in ["steps", "vetoes: 0", "time per agent", "restarts: 0", "rejected messages: 0"] {
        assert!(text.contains(needle), "{needle:?} missing from\n{text}");
    }
    let chrome = dir.path().join("walk.trace.json");
    let o = iziman(&["inspect", out.to_str().unwrap(), "--chrome", chrome.to_str().unwrap()]);
    assert!(o.status.success());
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&chrome).unwrap()).unwrap();
    let events = doc["traceEvents"].as_array().unwrap();
    let tracks: std::collections::BTreeSet<u64> = events
        .iter()
        .filter(|e| e["ph"] == "M" && e["name"] == "process_name")
        .map(|e| e["pid"].as_u64().unwrap())
        .collect();
    assert_eq!(tracks.len(), 8, "one track per agent process");
    assert!(events.iter().all(|e| e["ts"].as_f64().unwrap_or(0.0) >= 0.0));
    assert!(events.iter().any(|e| e["ph"] == "X" && e["name"] == "frame"));
    let f = iziman(&["inspect", out.to_str().unwrap(), "--frame", "40", "--json"]);
    let lines: serde_json::Value = serde_json::from_slice(&f.stdout).unwrap();
    let lines = lines.as_array().unwrap();
    assert!(!lines.is_empty());
    assert!(lines.iter().any(|l| l["message"] == "close" && l["span"]["name"] == "frame" && l["span"]["frame"] == 40));
}

#[test]
fn inspect_reports_injected_vetoes_and_a_restart() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let veto = format!("[launch]\nstability = [{:?}, \"--every\", \"9\"]\n", bin("iziman-fault-veto"));
    let cfg = config(dir.path(), "veto.toml", 300, &veto);
    let out = dir.path().join("run");
    let child = launch(&cfg, &out, &[]);
    let agents = wait_for_agents(child.id());
    // A fifth of a second into the walk (about a second long here, longer on a busy machine).
    wait_until_walking(&out);
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: kill(2) on a pid we just read.
    unsafe { libc::kill(slot_pid(&agents, 2) as i32, libc::SIGKILL) };
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    let s = summary(&out);
    let r = inspect_json(&out);
    assert!(s["vetoes"].as_u64().unwrap() > 0);
    assert_eq!(r["vetoes"], s["vetoes"], "inspect and summary disagree on vetoes");
    assert_eq!(r["veto_reasons"][0]["reason"], "outside_polygon");
    let restarts = r["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1);
    assert_eq!(restarts[0]["agent"], "swarm-l_ankle");
    assert_eq!(s["restarts"], 1);
    let per_step: u64 =
        r["steps"].as_array().unwrap().iter().filter_map(|st| st["vetoes"]["outside_polygon"].as_u64()).sum::<u64>()
            + r["stance"]["vetoes"]["outside_polygon"].as_u64().unwrap_or(0);
    assert_eq!(per_step, s["vetoes"].as_u64().unwrap(), "every veto belongs to a step");
    let ankle = &r["agents"]["swarm-l_ankle"]["pids"];
    assert_eq!(ankle.as_array().map(Vec::len), Some(1), "the killed process wrote no exit record; its successor did");
}

/// Runs `iziman args` with its standard output a pipe whose reader is already gone (as with
/// `| head -1` once `head` has its line).
fn into_a_closed_pipe(args: &[&str]) -> std::process::Output {
    use std::os::fd::FromRawFd;
    let mut fds = [0i32; 2];
    // SAFETY: pipe(2) writes two new descriptors into the array.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: both were just made and are owned by nothing else; the read end closes at once.
    let (read, write) =
        unsafe { (std::os::fd::OwnedFd::from_raw_fd(fds[0]), std::os::fd::OwnedFd::from_raw_fd(fds[1])) };
    drop(read);
    std::process::Command::new(env!("CARGO_BIN_EXE_iziman"))
        .args(args)
        .current_dir(crate::root())
        .stdout(std::process::Stdio::from(write))
        .output()
        .unwrap()
}

#[test]
fn a_reader_that_goes_away_ends_the_report_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&[
        "run",
        "config/paper.toml",
        "--out",
        out.to_str().unwrap(),
        "--in-process",
        "--quiet",
        "--no-plots",
        "--log",
        "iziman=info",
    ]);
    assert!(o.status.success());
    // Log lines into a pipe carry no colour codes.
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("INFO") && !err.contains('\u{1b}'), "{err}");
    let d = out.to_str().unwrap();
    // A frame the run does not have is an error naming the run's frames.
    let frames = summary(&out)["frames"].as_u64().unwrap();
    let o = iziman(&["inspect", d, "--frame", "9999"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--frame 9999") && err.contains(&format!("0 to {}", frames - 1)), "{err}");
    for args in [
        &["inspect", d, "--json"][..],
        &["inspect", d],
        &["inspect", d, "--frame", "5"],
        &["check", d],
        &["check", d, "--json"],
        &["compare", d, d],
    ] {
        let o = into_a_closed_pipe(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
    }
}

#[test]
fn a_stalled_walk_names_what_held_it() {
    // Ankle roll limited to ±5°: the COM cannot shift over the support foot, the first shift
    // never finishes. The failure and `inspect` name the joints at their limits.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("stall.toml");
    let text = std::fs::read_to_string(crate::root().join("config/paper.toml")).unwrap();
    std::fs::write(&cfg, text + "\n[walker.limits]\nankle_roll = [-5, 5]\n").unwrap();
    let out = dir.path().join("run");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--in-process", "-q", "--no-plots"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("stalled: step 1 (shift)") && err.contains("ankle_roll at its lower limit -5.0°"), "{err}");
    let o = iziman(&["inspect", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["stalled"]["phase"], "shift", "{}", r["stalled"]);
    assert!(r["stalled"]["diagnosis"].as_str().unwrap().contains("ankle_roll at its"), "{}", r["stalled"]);
    let text = iziman(&["inspect", out.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("stalled: step 1 (shift)"));
    // The frames it committed pass every per-frame invariant; a plain check says how to get there.
    let o = iziman(&["check", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(2) && err.contains("--partial"), "{err}");
    let o = iziman(&["check", out.to_str().unwrap(), "--partial", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let p: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(p["frames"].as_u64().unwrap() > 10 && p["findings"].as_array().unwrap().is_empty(), "{p}");
    assert!(p["reason"].as_str().unwrap().contains("stalled"), "{p}");
    // Plot and view draw the committed frames, marked as partial.
    let o = iziman(&["plot", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(out.join("plots/com_path.svg")).unwrap();
    assert!(svg.contains("partial walk: the"), "the plot is not marked partial");
    let o = iziman(&["view", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // In many processes the launcher's error carries the coordinator's diagnosis too.
    let out = dir.path().join("run-processes");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "-q", "--no-plots"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.starts_with("error: the walk stalled: step 1 (shift)") && last.contains("at its lower limit -5.0°"),
        "{err}"
    );
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert!(inc["reason"].as_str().unwrap().contains("ankle_roll at its"), "{inc}");
}

fn story(dir: &Path, frame: u64, joint: &str) -> serde_json::Value {
    let o = iziman(&["inspect", dir.to_str().unwrap(), "--frame", &frame.to_string(), "--joint", joint, "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// `--frame N --joint J` tells where a joint's committed value came from: its swarm's best per
/// round, the controllers' commands and the arbitration, the projection onto the plan, and the
/// value in `trajectory.csv`, which equals the committed one exactly. Vetoes name their joint or
/// sole point.
#[test]
fn the_story_of_one_joint_in_one_frame() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&[
        "run",
        "config/plugin-demo.toml",
        "--set",
        "gait.steps=2",
        "--out",
        out.to_str().unwrap(),
        "--trace",
        "debug",
        "--quiet",
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let frames = summary(&out)["frames"].as_u64().unwrap();
    let mut arbitrated = None;
    for frame in 0..frames {
        let s = story(&out, frame, "l_knee");
        let committed: Vec<&serde_json::Value> =
            s["events"].as_array().unwrap().iter().filter(|e| e["what"] == "joint committed").collect();
        assert_eq!(committed.len(), 1, "frame {frame}: {s}");
        // The committed value is the CSV's, to the bit.
        assert_eq!(s["csv_deg"][0].as_f64(), committed[0]["pitch_deg"].as_f64(), "frame {frame}");
        assert!(s["text"].as_array().unwrap().iter().any(|t| t.as_str().unwrap().starts_with("committed: pitch")));
        if arbitrated.is_none() && s["events"].as_array().unwrap().iter().any(|e| e["what"] == "arbitration") {
            arbitrated = Some((frame, s));
        }
    }
    let (frame, s) = arbitrated.expect("the classical controller's commands are arbitrated on l_knee");
    let events = s["events"].as_array().unwrap();
    assert!(events.iter().any(|e| e["what"] == "search" && e["coords_deg"].is_string()), "frame {frame}: {s}");
    let a = events.iter().find(|e| e["what"] == "arbitration").unwrap();
    assert!(a["winner"].as_str().unwrap().contains("classical-left") || a["winner"] == "swarm", "{a}");
    let text = iziman(&["inspect", out.to_str().unwrap(), "--frame", &frame.to_string(), "--joint", "l_knee"]);
    let text = String::from_utf8_lossy(&text.stdout);
    for needle in
        ["l_knee at frame", "search (attempt 0): round 0", "arbitration", "source: searched", "trajectory.csv: pitch"]
    {
        assert!(text.contains(needle), "{needle:?} missing from\n{text}");
    }
    // Every veto names where it is, never a number.
    let r = inspect_json(&out);
    for v in r["veto_events"].as_array().unwrap() {
        let j = v["joint"].as_str().unwrap_or_else(|| panic!("{v}"));
        assert!(j == "none" || j.starts_with("l_") || j.starts_with("r_"), "{v}");
    }
    // A name that is not a joint is an error naming the flag.
    let o = iziman(&["inspect", out.to_str().unwrap(), "--frame", "3", "--joint", "l_elbow"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--joint \"l_elbow\""));
    // Times in the frame listing count from the run's start, not the epoch.
    let f = iziman(&["inspect", out.to_str().unwrap(), "--frame", "3"]);
    let f = String::from_utf8_lossy(&f.stdout);
    assert!(f.starts_with("   time (ms)"), "{f}");
    let first: f64 = f.lines().nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
    assert!((0.0..600_000.0).contains(&first), "{f}");
}

/// A trace whose writer was killed mid-line — the line cut inside a character, bytes that are
/// not text after it — is read around the damage: the report is the undamaged run's. (It used to
/// refuse the whole directory, exit 2, "stream did not contain valid UTF-8".)
#[test]
fn a_trace_cut_mid_character_is_read_around_the_damage() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    crate::run_walk("config/walk.toml", &out, &["--in-process", "--quiet", "--no-plots", "--set", "gait.steps=2"]);
    let before = inspect_json(&out);
    let trace = std::fs::read_dir(out.join("trace")).unwrap().flatten().next().unwrap().path();
    let mut bytes = std::fs::read(&trace).unwrap();
    bytes.extend_from_slice(b"{\"timestamp\":\"2026-12-24T00:00:00Z\",\"fields\":{\"message\":\"\xc2");
    bytes.extend((0..=255u8).rev());
    std::fs::write(&trace, bytes).unwrap();
    assert_eq!(inspect_json(&out)["steps"], before["steps"]);
}
