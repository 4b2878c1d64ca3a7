//! Controller agents: the plug-in demo, the `classical` controller, the `zmp` stability agent and
//! controllers that misbehave. Like `runtime`, these start real processes, one run at a time.

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::runtime::{assert_clean, bin, children, config, finish_within, launch, lengthened, serial};
use crate::{iziman, root, summary};

fn inspect_json(dir: &Path) -> Value {
    let o = iziman(&["inspect", dir.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn check_ok(dir: &Path) {
    let o = iziman(&["check", dir.to_str().unwrap()]);
    assert!(o.status.success(), "check failed: {}", String::from_utf8_lossy(&o.stdout));
}

/// Runs `cfg` multi-process, waits at most `limit` (a run that hangs fails the test), and returns
/// the exit code, stderr and every agent process seen.
fn run_bounded(cfg: &Path, out: &Path, limit: Duration) -> (i32, String, Vec<(u32, String)>) {
    let mut seen: Vec<(u32, String)> = Vec::new();
    let (code, err) = finish_within(launch(cfg, out, &[]), limit, |pid| {
        // Between fork and exec a child still shows the launcher's command line: keep the last.
        for c in children(pid) {
            match seen.iter_mut().find(|(p, _)| *p == c.0) {
                Some(e) => e.1 = c.1,
                None => seen.push(c),
            }
        }
    });
    (code, err, seen)
}

fn count(v: &Value) -> u64 {
    v.as_u64().unwrap_or(0)
}

#[test]
fn the_plugin_demo_passes_check_and_inspect_shows_winners_and_losers() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let cfg = root().join("config/plugin-demo.toml");
    assert!(
        Path::new(&bin("custom-controller")).exists(),
        "examples/custom-controller is not built: run the tests with `cargo test` at the workspace root"
    );
    let (code, err, seen) = run_bounded(&cfg, &out, Duration::from_secs(120));
    assert_eq!(code, 0, "{err}");
    check_ok(&out);
    let s = summary(&out);
    assert_eq!(s["processes"].as_array().unwrap().len(), 7 + 1 + 3, "seven agents, the coordinator, three controllers");
    assert_eq!(s["controllers"].as_array().unwrap().len(), 3);
    assert_clean(&seen, s["prefix"].as_str().unwrap());

    let r = inspect_json(&out);
    let joints = r["arbitration"]["joints"].as_object().expect("arbitration per joint");
    assert_eq!(joints.len(), 6, "every joint is claimed by a controller: {joints:?}");
    let won = |name: &str| joints.values().map(|j| count(&j["wins"][name])).sum::<u64>();
    let lost = |name: &str| joints.values().map(|j| count(&j["losses"][name])).sum::<u64>();
    for name in ["swarm", "classical-left", "classical-right", "knee-damper"] {
        assert!(won(name) > 0, "{name} never won");
        assert!(lost(name) > 0, "{name} never lost");
    }
    // Above the swarms on the left leg, below them on the right.
    let l = &joints["l_knee"];
    let rr = &joints["r_ankle"];
    assert!(count(&l["wins"]["classical-left"]) > count(&l["wins"]["swarm"]), "{l}");
    assert!(count(&rr["wins"]["swarm"]) > count(&rr["losses"]["swarm"]), "{rr}");
    // The damper, ranked above the swarms, wins the right knee unless vetoed.
    assert!(count(&joints["r_knee"]["wins"]["knee-damper"]) > count(&joints["r_knee"]["losses"]["knee-damper"]));
    let decisions = r["arbitration"]["decisions"].as_array().unwrap();
    let d = decisions.iter().find(|d| d["reason"] == "antagonist").expect("an antagonist decision");
    for k in ["frame", "joint", "winner", "losers", "candidates"] {
        assert!(!d[k].is_null() && d[k] != "", "decision without {k}: {d}");
    }
    // Vetoed winners give way to the next candidate; vetoes are never committed.
    assert!(decisions.iter().any(|d| d["reason"] == "next_after_veto"));
    assert_eq!(count(&r["vetoes"]), count(&s["vetoes"]));
}

#[test]
fn the_classical_controller_runs_the_same_in_one_process_and_in_its_own() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = root().join("config/classical.toml");
    let (one, many) = (dir.path().join("one"), dir.path().join("many"));
    crate::run_walk(cfg.to_str().unwrap(), &one, &["--in-process", "-q", "--no-plots"]);
    crate::run_walk(cfg.to_str().unwrap(), &many, &["-q", "--no-plots"]);
    let bytes = |d: &Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert!(bytes(&one) == bytes(&many), "the classical walk differs between one process and nine");
    check_ok(&many);
    let r = inspect_json(&many);
    let decisions = r["arbitration"]["decisions"].as_array().unwrap();
    let by =
        |w: &str| decisions.iter().filter(|d| d["winner"].as_str().unwrap_or("").split('+').any(|x| x == w)).count();
    let swarm_alone = decisions.iter().filter(|d| d["winner"] == "swarm").count();
    assert!(
        by("classical") > 3 * swarm_alone,
        "classical at rank 1 wins most decisions: {} vs {swarm_alone}",
        by("classical")
    );
    // The swarms win only where classical's posture was vetoed.
    assert!(decisions.iter().filter(|d| d["winner"] == "swarm").all(|d| d["reason"] == "next_after_veto"));
}

/// The classical controller commands nothing for a frame whose planned move a leg cannot reach,
/// and the joint swarms take it: a 0.24 m walker's 0.04 m steps (0.17 of its height) used to
/// stall in the first swing, the controller commanding the same unreachable move in every frame
/// and none of them vetoed (exit 1). It walks now, every invariant holding, the same bytes in one
/// process and in nine; the default classical walk, which always reaches, is unchanged.
#[test]
fn the_classical_controller_leaves_a_move_it_cannot_reach_to_the_swarms() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let args = ["-q", "--no-plots", "--set", "walker.height_m=0.24"];
    let (_, many) = crate::walk_both_ways("config/classical.toml", dir.path(), &args);
    check_ok(&many);
    assert_eq!(summary(&many)["steps"].as_u64(), Some(10));
}

#[test]
fn swapping_in_the_zmp_stability_agent_is_one_line() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "zmp.toml", 20, "[stability]\nmodel = \"zmp\"\n");
    let (one, many) = (dir.path().join("one"), dir.path().join("many"));
    crate::run_walk(cfg.to_str().unwrap(), &one, &["--in-process", "-q", "--no-plots"]);
    let (code, err, _) = run_bounded(&cfg, &many, Duration::from_secs(120));
    assert_eq!(code, 0, "{err}");
    // The stability slot ran the zmp agent (the summary keeps every process's command line; a
    // look at the process list may miss a short run on a busy machine).
    let processes = summary(&many)["processes"].as_array().unwrap().clone();
    let stability: Vec<_> = processes.iter().filter(|p| p["role"] == "stability").collect();
    assert!(!stability.is_empty(), "{processes:?}");
    assert!(
        stability.iter().all(|p| {
            let c = p["command"].as_str().unwrap_or("");
            c.contains("iziman-zmp") || (c.contains(" agent ") && c.contains("--slot 6"))
        }),
        "{stability:?}"
    );
    let bytes = |d: &Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert!(bytes(&one) == bytes(&many));
    assert_eq!(summary(&many)["stability"]["model"], "zmp");
    // `check` verifies the ZMP of every frame of a zmp run.
    check_ok(&many);
    let zmp = |d: &Path| -> Value {
        let o = iziman(&["zmp", d.to_str().unwrap(), "--speeds", "0.05,1", "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let dynamic = zmp(&many);
    assert_eq!(dynamic[1]["accepted"], true, "the zmp walk at its own speed: {dynamic}");
    // The static walk of the same walker: accepted slowed down twentyfold, not at its own speed.
    let stat = dir.path().join("static");
    crate::run_walk("config/paper.toml", &stat, &["--in-process", "-q", "--no-plots"]);
    let table = zmp(&stat);
    assert_eq!(table[0]["accepted"], true, "{table}");
    assert_eq!(table[1]["accepted"], false, "{table}");
    // Tampering with a zmp run's COM path is caught by the ZMP check.
    let csv = std::fs::read_to_string(many.join("trajectory.csv")).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let com_x = lines[0].split(',').position(|c| c == "com_x").unwrap();
    let mut f: Vec<String> = lines[40].split(',').map(String::from).collect();
    let x: f64 = f[com_x].parse().unwrap();
    f[com_x] = format!("{}", x + 0.004);
    lines[40] = f.join(",");
    std::fs::write(many.join("trajectory.csv"), lines.join("\n") + "\n").unwrap();
    let o = iziman(&["check", many.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("ZMP margin"), "{}", String::from_utf8_lossy(&o.stdout));
}

/// What `inspect` must show for each fault of `iziman-fault-controller`, run with
/// `launch.max_restarts = restarts`.
fn expect_fault(fault: &str, restarts: usize, r: &Value) {
    let bad = &r["controllers"]["bad"];
    let rejected = |reason: &str| count(&bad["rejected"][reason]);
    let dropped = r["rejected_messages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["agent"] == "controller-bad" && m["what"] == "message outside the protocol dropped")
        .count();
    let restarted = r["restarts"].as_array().unwrap().iter().any(|x| x["agent"] == "controller-bad");
    let disabled = bad["disabled"] == true;
    let ok = match fault {
        "nan" | "inf" => rejected("non_finite") > 0,
        "foreign" => rejected("foreign_joint") > 0,
        "malformed" => rejected("malformed") > 0 && dropped > 0,
        "wrong-type" => dropped > 0,
        // With no restart allowed the first failure disables the controller; with some, the
        // first failure restarts it (whether the walk lasts long enough to exhaust them depends
        // on timing, so it is not asserted).
        "flood" | "flood-after" if restarts == 0 => rejected("flooding") > 0 && disabled && !restarted,
        "silent" if restarts == 0 => rejected("timeout") > 0 && disabled && !restarted,
        "crash" if restarts == 0 => disabled && !restarted,
        "crash" => restarted,
        "unstable" => {
            count(&r["vetoes"]) > 0 && count(&r["arbitration"]["joints"]["l_knee"]["reasons"]["next_after_veto"]) > 0
        }
        _ => unreachable!(),
    };
    assert!(ok, "{fault}: inspect shows {} / {bad} / {dropped} dropped", r["restarts"]);
}

#[test]
fn bad_controllers_never_commit_an_unstable_frame_nor_hang_the_run() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let faults = [
        ("nan", 2),
        ("inf", 2),
        ("foreign", 2),
        ("malformed", 2),
        ("wrong-type", 2),
        ("flood", 0),
        ("flood-after", 0),
        ("silent", 0),
        ("crash", 0),
        ("crash", 2),
        ("unstable", 2),
    ];
    for (fault, restarts) in faults {
        let extra = format!(
            "[launch]\nmax_restarts = {restarts}\n\n[[controller]]\nname = \"bad\"\nclaims = \"l_knee\"\ncommand = [{:?}, \"--fault\", {fault:?}]\nrank = 1\ndeadline_ms = 200\n",
            bin("iziman-fault-controller")
        );
        let cfg = config(dir.path(), &format!("{fault}{restarts}.toml"), 20, &extra);
        let t = std::fs::read_to_string(&cfg).unwrap().replace("steps = 10", "steps = 3");
        std::fs::write(&cfg, t).unwrap();
        let out = dir.path().join(format!("{fault}{restarts}"));
        let (code, err, seen) = run_bounded(&cfg, &out, Duration::from_secs(90));
        assert_eq!(code, 0, "{fault}: {err}");
        if fault == "foreign" {
            // It commands every joint in every frame: those not searched are ignored, and the run
            // says so once.
            assert_eq!(err.matches("command ignored").count(), 1, "{err}");
            assert!(err.contains("not searched in this frame"), "{err}");
        }
        check_ok(&out);
        let s = summary(&out);
        assert_clean(&seen, s["prefix"].as_str().unwrap());
        let report = inspect_json(&out);
        expect_fault(fault, restarts, &report);
        // The summary says which controllers the walk went on without.
        let disabled = report["controllers"]["bad"]["disabled"] == true;
        assert_eq!(s["controllers"][0]["disabled"], disabled, "{fault}: {}", s["controllers"]);
        // The text report has a line for the controller.
        let o = iziman(&["inspect", out.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&o.stdout);
        if !matches!(fault, "wrong-type" | "unstable") {
            assert!(text.contains("controller bad: commands rejected") || text.contains("disabled"), "{fault}: {text}");
        }
    }
}

#[test]
fn ctrl_c_stops_the_controllers_too() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let extra =
        "[[controller]]\nname = \"classical\"\nclaims = \"walker\"\ncommand = [\"iziman-classical\"]\nrank = 1\n";
    let cfg = lengthened(&config(dir.path(), "slow.toml", 400, extra), 40);
    let out = dir.path().join("interrupted");
    let child = launch(&cfg, &out, &[]);
    let until = Instant::now() + Duration::from_secs(20);
    let agents = loop {
        let c = children(child.id());
        if c.len() == 9 && c.iter().all(|(_, cmd)| cmd.contains("--slot")) {
            break c;
        }
        assert!(Instant::now() < until, "nine agents did not start: {c:?}");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(agents.iter().any(|(_, c)| c.contains("--slot 9")), "the controller runs in slot 9");
    std::thread::sleep(Duration::from_millis(500));
    let t0 = Instant::now();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out_ = child.wait_with_output().unwrap();
    assert!(t0.elapsed() < Duration::from_secs(2), "took {:?}", t0.elapsed());
    assert_eq!(out_.status.code(), Some(130), "{}", String::from_utf8_lossy(&out_.stderr));
    let inc: Value = serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert_clean(&agents, inc["prefix"].as_str().unwrap());
}

#[test]
fn an_agent_that_accepts_everything_commits_nothing_unsafe() {
    // A controller commands moves far beyond the joint speed limit, and the stability agent
    // accepts every posture: the coordinator's own evaluation refuses what breaks a constraint.
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let extra = format!(
        "[launch]\nstability = [{:?}, \"--accept-all\"]\n\n[[controller]]\nname = \"bad\"\nclaims = \"l_knee\"\ncommand = [{:?}, \"--fault\", \"unstable\"]\nrank = 1\n",
        bin("iziman-fault-veto"),
        bin("iziman-fault-controller")
    );
    let cfg = config(dir.path(), "accept.toml", 20, &extra);
    let t = std::fs::read_to_string(&cfg).unwrap().replace("steps = 10", "steps = 3");
    std::fs::write(&cfg, t).unwrap();
    let out = dir.path().join("out");
    let (code, err, _) = run_bounded(&cfg, &out, Duration::from_secs(90));
    assert_eq!(code, 0, "{err}");
    check_ok(&out);
    let trace = std::fs::read_to_string(out.join("trace/coordinator.jsonl")).unwrap();
    assert!(trace.contains("accepted a posture that breaks a constraint"), "no refusal traced");
}

#[test]
fn a_verdict_answers_its_own_proposal_only() {
    // Every verdict is bound to its proposal (nonce) and to the task and posture judged (digest):
    // a stability agent that repeats its verdicts changes nothing; one that answers late or under
    // another candidate's number never has a verdict acted on, and the run fails cleanly.
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let short = |p: &Path| {
        let t = std::fs::read_to_string(p).unwrap().replace("steps = 10", "steps = 2");
        std::fs::write(p, t).unwrap();
    };
    let clean = config(dir.path(), "clean.toml", 20, "");
    short(&clean);
    let clean_out = dir.path().join("clean");
    let (code, err, _) = run_bounded(&clean, &clean_out, Duration::from_secs(90));
    assert_eq!(code, 0, "{err}");
    let bytes = std::fs::read(clean_out.join("trajectory.csv")).unwrap();

    let twice = config(
        dir.path(),
        "twice.toml",
        20,
        &format!("[launch]\nstability = [{:?}, \"--twice\"]\n", bin("iziman-fault-veto")),
    );
    short(&twice);
    let out = dir.path().join("twice");
    let (code, err, seen) = run_bounded(&twice, &out, Duration::from_secs(90));
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read(out.join("trajectory.csv")).unwrap(), bytes, "a repeated verdict changed the walk");
    let trace = std::fs::read_to_string(out.join("trace/coordinator.jsonl")).unwrap();
    assert!(trace.contains("message outside the protocol dropped"), "the repeated verdicts were not traced");
    assert_clean(&seen, summary(&out)["prefix"].as_str().unwrap());

    for mode in ["--late", "--wrong-candidate"] {
        let extra = format!(
            "[launch]\nstability = [{:?}, {mode:?}]\ndeadline_ms = 300\nmax_restarts = 2\n",
            bin("iziman-fault-veto")
        );
        let cfg = config(dir.path(), "bad.toml", 20, &extra);
        short(&cfg);
        let out = dir.path().join(mode.trim_start_matches('-'));
        let (code, err, seen) = run_bounded(&cfg, &out, Duration::from_secs(90));
        assert_eq!(code, 1, "{mode}: {err}");
        assert!(!out.join("trajectory.csv").exists(), "{mode}: a walk was written");
        let inc: Value = serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
        assert_eq!(inc["frames_committed"], 0, "{mode}: a frame was committed without its own verdict: {inc}");
        assert_clean(&seen, inc["prefix"].as_str().unwrap());
    }
}

#[test]
fn a_controller_that_never_says_hello_delays_the_start_by_its_ready_timeout_only() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("mute.sh");
    std::fs::write(&script, "#!/bin/sh\nexec sleep 600\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    let extra = format!(
        "[launch]\nready_timeout_ms = 3000\nmax_restarts = 20\n\n[[controller]]\nname = \"mute\"\nclaims = \"l_knee\"\ncommand = [{:?}]\nrank = 1\n",
        script.display().to_string()
    );
    let cfg = config(dir.path(), "mute.toml", 20, &extra);
    let out = dir.path().join("mute");
    let started = Instant::now();
    // The timeout is every agent's: 3 s leaves a busy machine time to start the swarms.
    let (code, err, seen) = run_bounded(&cfg, &out, Duration::from_secs(120));
    assert_eq!(code, 0, "{err}");
    // One ready timeout, not one per restart: restarted 20 times it would wait 63 s.
    assert!(started.elapsed() < Duration::from_secs(40), "{:?}", started.elapsed());
    let s = summary(&out);
    assert_eq!(s["controllers"][0]["name"], "mute");
    assert_eq!(s["controllers"][0]["disabled"], true, "{}", s["controllers"]);
    assert_eq!(s["restarts"], 0);
    assert_clean(&seen, s["prefix"].as_str().unwrap());
    // It never took part: the walk is the walk without it.
    let plain = dir.path().join("plain");
    let base = config(dir.path(), "plain.toml", 20, "");
    let o = iziman(&["run", base.to_str().unwrap(), "--out", plain.to_str().unwrap(), "--in-process", "--quiet"]);
    assert!(o.status.success());
    let bytes = |d: &Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert!(bytes(&out) == bytes(&plain), "a controller that never started changed the walk");
    let report = inspect_json(&out);
    assert_eq!(report["controllers"]["mute"]["disabled"], true, "{report}");
}
