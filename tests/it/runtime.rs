//! The multi-process runtime: the same bytes as one process, supervision, faults, clean-up.
//! These tests start real agent processes; they run one at a time (`SERIAL`) so that their
//! deadlines are not fighting each other for the two cores.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::{iziman, root, run_walk, summary};

static SERIAL: Mutex<()> = Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn bin(name: &str) -> String {
    let iziman = PathBuf::from(env!("CARGO_BIN_EXE_iziman"));
    iziman.with_file_name(name).display().to_string()
}

/// A configuration file: the default walk with `extra` TOML appended (tables must come last).
pub fn config(dir: &Path, name: &str, particles: usize, extra: &str) -> PathBuf {
    let mut base = std::fs::read_to_string(root().join("config/paper.toml")).unwrap();
    if extra.contains("[stability]") {
        // The extra table replaces the paper's own.
        base = base.replace("[stability]\nmodel = \"static\"\n", "");
    }
    let text = base.replace("particles = 20", &format!("particles = {particles}")) + "\n" + extra;
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// `cfg` (written by [`config`]) with `steps` steps instead of the paper's 10: for a test that
/// interrupts a walk, one long enough (about 0.1 s a step at 300 particles here) that a faster
/// machine does not finish it first.
pub fn lengthened(cfg: &Path, steps: usize) -> PathBuf {
    let text = std::fs::read_to_string(cfg).unwrap();
    assert!(text.contains("steps = 10"), "the paper's walk has 10 steps");
    std::fs::write(cfg, text.replace("steps = 10", &format!("steps = {steps}"))).unwrap();
    cfg.to_path_buf()
}

/// `iziman run cfg --out out extra…`, started with SIGHUP at its default action whatever the
/// tests inherited (a CI job started under `nohup` ignores it, and `iziman` keeps an ignored
/// SIGHUP ignored).
pub fn launch(cfg: &Path, out: &Path, extra: &[&str]) -> Child {
    use std::os::unix::process::CommandExt;
    let mut args = vec!["run".to_string(), cfg.display().to_string(), "--out".into(), out.display().to_string()];
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_iziman"));
    cmd.args(&args).current_dir(root()).stdout(Stdio::null()).stderr(Stdio::piped());
    // SAFETY: between fork and exec only signal(2), async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGHUP, libc::SIG_DFL);
            Ok(())
        });
    }
    cmd.spawn().unwrap()
}

/// Live (not zombie) children of `pid`, with their command lines.
/// The live agent processes of launcher `pid`: its children but its janitor.
pub fn children(pid: u32) -> Vec<(u32, String)> {
    all_children(pid).into_iter().filter(|(_, cmd)| !is_janitor(cmd)).collect()
}

/// Whether a command line is a run's janitor's (`iziman janitor --prefix P`).
fn is_janitor(cmd: &str) -> bool {
    cmd.contains(" janitor --prefix ")
}

/// The live children of `pid`, with their command lines.
fn all_children(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else { continue };
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        let f: Vec<&str> = after.split(' ').collect();
        if f[1].parse::<u32>().ok() == Some(pid) && f[0] != "Z" {
            let cmd = std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default();
            out.push((p, String::from_utf8_lossy(&cmd).replace('\0', " ")));
        }
    }
    out
}

pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| !s[s.rfind(')').unwrap() + 2..].starts_with('Z'))
        .unwrap_or(false)
}

pub fn wait_for_agents(launcher: u32) -> Vec<(u32, String)> {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        // Between fork and exec a child still shows the launcher's command line.
        let c = children(launcher);
        if c.len() == 8 && c.iter().all(|(_, cmd)| cmd.contains("--slot")) {
            return c;
        }
        assert!(Instant::now() < until, "the launcher did not start eight agents: {c:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn slot_pid(agents: &[(u32, String)], slot: usize) -> u32 {
    agents
        .iter()
        .find(|(_, c)| c.contains(&format!("--slot {slot} ")) || c.ends_with(&format!("--slot {slot}")))
        .unwrap()
        .0
}

pub fn finish(child: Child) -> (i32, String) {
    let out = child.wait_with_output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).to_string())
}

/// [`finish`], for a run that might hang: past `limit` it is killed and the test fails. Its
/// stderr is read as it comes (a chatty run would block on a full pipe), and `each_poll` is
/// called with its pid every 20 ms while it runs.
pub fn finish_within(mut child: Child, limit: Duration, mut each_poll: impl FnMut(u32)) -> (i32, String) {
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
        s
    });
    let until = Instant::now() + limit;
    let status = loop {
        each_poll(child.id());
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the run did not finish within {limit:?}: {}", reader.join().unwrap());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code().unwrap_or(-1), reader.join().unwrap())
}

/// No process of the run alive, no file of its prefix left (waiting up to ten seconds for the
/// kernel to finish ending them: a busy machine, not a limit the runtime promises).
pub fn assert_clean(agents: &[(u32, String)], prefix: &str) {
    let until = Instant::now() + Duration::from_secs(10);
    while agents.iter().any(|(p, _)| alive(*p)) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    let live: Vec<_> = agents.iter().filter(|(p, _)| alive(*p)).collect();
    assert!(live.is_empty(), "agents left running: {live:?}");
    assert!(!prefix.is_empty());
    let left = iziman::runtime::transport::leftovers(prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
}

fn in_process_reference(cfg: &Path, dir: &Path) -> Vec<u8> {
    let out = dir.join("reference");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--in-process"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out.join("trajectory.csv")).unwrap()
}

fn trajectory(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("trajectory.csv")).unwrap()
}

#[test]
fn eight_processes_write_the_bytes_of_one() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    for (name, seeds) in [("walk", &["1", "2"][..]), ("human", &["3"][..])] {
        for seed in seeds {
            let cfg = root().join(format!("config/{name}.toml"));
            let (one, many) =
                (dir.path().join(format!("{name}{seed}-one")), dir.path().join(format!("{name}{seed}-many")));
            for (out, flag) in [(&one, "--in-process"), (&many, "--seed")] {
                let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--seed", seed];
                if flag == "--in-process" {
                    args.push(flag);
                }
                let o = iziman(&args);
                assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            }
            assert!(trajectory(&one) == trajectory(&many), "{name} seed {seed}: multi-process bytes differ");
            let s = summary(&many);
            assert_eq!(s["mode"], "multi-process");
            assert_eq!(s["restarts"], 0);
            let pids: std::collections::BTreeSet<u64> =
                s["processes"].as_array().unwrap().iter().map(|p| p["pid"].as_u64().unwrap()).collect();
            assert_eq!(pids.len(), 8, "eight agent processes");
            // Every agent took the launcher's plan instead of planning the walk again.
            for p in s["processes"].as_array().unwrap() {
                let role = p["role"].as_str().unwrap();
                let trace = std::fs::read_to_string(many.join(format!("trace/{role}.jsonl"))).unwrap();
                assert!(trace.contains("the walk's plan taken from the launcher"), "{name}: {role} planned again");
            }
            let prefix = s["prefix"].as_str().unwrap();
            assert!(iziman::runtime::transport::leftovers(prefix).is_empty());
        }
    }
}

/// One process or many, one core, a core per leg or the kernel's choice: the same bytes; and
/// the placement asked for is the one the summary reports, each leg's swarms on its own core
/// under "legs" when the machine has two (at the start the coordinator with the left leg's, the
/// stability agent with the right leg's; then every move follows the support: the support leg's
/// swarms away from the coordinator, the stability agent beside it in double support only).
#[test]
fn every_placement_writes_the_same_bytes() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for (name, particles) in [("walk", "20"), ("walk", "60"), ("walk", "100"), ("paper", "20")] {
        let cfg = root().join(format!("config/{name}.toml"));
        let mut first: Option<(String, Vec<u8>)> = None;
        for pin in ["one-core", "legs", "none", "auto"] {
            // Across processes, with the agents polling their inboxes before they sleep (the
            // default) and sleeping at once: polling changes when a message is seen, never which.
            for mode in ["--in-process", "--multi-process", "--multi-process, sleeping at once"] {
                let out = dir.path().join(format!("{name}-{particles}-{pin}{}", mode.replace([' ', ','], "")));
                let pin_set = format!("launch.pin=\"{pin}\"");
                let p_set = format!("swarm.particles={particles}");
                let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-plots"];
                args.extend(["--set", &pin_set, "--set", &p_set, "--set", "gait.steps=3"]);
                args.extend(["--trace", "info,iziman::placement=debug"]);
                if mode == "--in-process" {
                    args.push(mode);
                }
                if mode.ends_with("at once") {
                    args.extend(["--set", "launch.spin_us=0"]);
                }
                let o = iziman(&args);
                assert!(o.status.success(), "{name} {pin} {mode}: {}", String::from_utf8_lossy(&o.stderr));
                let bytes = trajectory(&out);
                let label = format!("{name} ({particles} particles) pin {pin} {mode}");
                match &first {
                    None => first = Some((label.clone(), bytes)),
                    Some((l, b)) => assert!(*b == bytes, "{label} differs from {l}"),
                }
                let s = summary(&out);
                let expected = match pin {
                    "one-core" => "one-core",
                    "none" => "kernel",
                    _ if cores >= 2 => "legs",
                    _ => "one-core",
                };
                assert_eq!(s["placement"], expected, "{label}");
                if mode != "--in-process" {
                    assert!(s["start_s"].as_f64().unwrap() > 0.0 && s["stop_s"].as_f64().unwrap() > 0.0, "{label}");
                    let cpu = |role: &str| {
                        s["processes"].as_array().unwrap().iter().find(|p| p["role"] == role).unwrap()["cpu"].clone()
                    };
                    if expected == "legs" {
                        for j in ["hip", "knee", "ankle"] {
                            assert_ne!(cpu(&format!("swarm-l_{j}")), cpu(&format!("swarm-r_{j}")), "{label}: {j}");
                            assert_eq!(cpu(&format!("swarm-l_{j}")), cpu("coordinator"), "{label}: {j}");
                            assert_eq!(cpu(&format!("swarm-r_{j}")), cpu("stability"), "{label}: {j}");
                        }
                        // Each move: with the support while the agent polls, else back to
                        // its start core (sleeping at once, or backing off on a busy machine).
                        let (here, other) = (cpu("coordinator"), cpu("stability"));
                        let moves = |role: &str| -> Vec<serde_json::Value> {
                            let trace = std::fs::read_to_string(out.join(format!("trace/{role}.jsonl"))).unwrap();
                            let lines = trace.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap());
                            lines
                                .filter(|l| l["fields"]["message"] == "moved to its core")
                                .map(|l| l["fields"].clone())
                                .collect()
                        };
                        let mut followed = 0;
                        for m in moves("stability") {
                            let want = match m["follows_support"] == true {
                                true if m["phase"] == "double" => &here,
                                _ => &other,
                            };
                            assert_eq!((&m["core"], &m["took"]), (want, &true.into()), "{label}: stability {m}");
                            followed += (m["follows_support"] == true) as usize;
                        }
                        for side in ["left", "right"] {
                            for j in ["hip", "knee", "ankle"] {
                                for m in moves(&format!("swarm-{}_{j}", &side[..1])) {
                                    let want = match m["follows_support"] == true {
                                        true if m["root"] == side => &other,
                                        true => &here,
                                        false if side == "right" => &other,
                                        false => &here,
                                    };
                                    assert_eq!(
                                        (&m["core"], &m["took"]),
                                        (want, &true.into()),
                                        "{label}: {side} {j} {m}"
                                    );
                                    followed += (m["follows_support"] == true) as usize;
                                }
                            }
                        }
                        // From 100 particles each swarm has a helper thread, and it is always on
                        // the core its swarm is not on for the frame (its move comes first).
                        let helper = particles.parse::<usize>().unwrap() >= iziman::config::SWARM_HELPER_PARTICLES;
                        let mut helper_moves = 0;
                        for side in ["left", "right"] {
                            for j in ["hip", "knee", "ankle"] {
                                let role = format!("swarm-{}_{j}", &side[..1]);
                                let trace = std::fs::read_to_string(out.join(format!("trace/{role}.jsonl"))).unwrap();
                                let said = |m: &str| {
                                    trace
                                        .lines()
                                        .map(|l| {
                                            serde_json::from_str::<serde_json::Value>(l).unwrap()["fields"].clone()
                                        })
                                        .filter(|f| f["message"] == m)
                                        .collect::<Vec<_>>()
                                };
                                let started = said("a helper thread for the swarm's lone searches");
                                assert_eq!(started.len(), helper as usize, "{label}: {role}");
                                assert!(started.iter().all(|f| f["helper"] == true), "{label}: {role}");
                                let mains = said("moved to its core");
                                let start = if side == "left" { &here } else { &other };
                                for h in said("moved its helper thread") {
                                    assert!(helper, "{label}: {role} moved a helper it has not");
                                    let frame = h["frame"].as_u64().unwrap();
                                    let main = mains
                                        .iter()
                                        .rev()
                                        .find(|m| m["frame"].as_u64().unwrap() <= frame)
                                        .map_or(start, |m| &m["core"]);
                                    assert_ne!(&h["core"], main, "{label}: {role} helper {h}");
                                    helper_moves += 1;
                                }
                            }
                        }
                        assert_eq!(helper_moves > 0, helper, "{label}: helper moves");
                        // Sleeping at once, nothing follows the support. (Polling, whether an
                        // agent follows depends on how busy the machine is: the unit tests of
                        // `runtime::cores` check the moves themselves.)
                        if mode.ends_with("at once") {
                            assert_eq!(followed, 0, "{label}");
                        }
                    }
                    if expected == "kernel" {
                        assert!(cpu("coordinator").is_null(), "{label}");
                    }
                    if expected != "legs" {
                        // No helper thread off the legs placement, whatever the search size.
                        let trace = std::fs::read_to_string(out.join("trace/swarm-l_ankle.jsonl")).unwrap();
                        assert!(!trace.contains("a helper thread for the swarm"), "{label}");
                    }
                }
            }
        }
    }
}

#[test]
fn killing_any_agent_mid_walk_changes_nothing_but_the_restart_count() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "slow.toml", 300, "");
    let reference = in_process_reference(&cfg, dir.path());
    for slot in [1usize, 6, 7] {
        let out = dir.path().join(format!("killed{slot}"));
        let child = launch(&cfg, &out, &[]);
        let agents = wait_for_agents(child.id());
        // A fifth of a second into the walk (about a second long here, longer on a busy machine).
        wait_until_walking(&out);
        std::thread::sleep(Duration::from_millis(200));
        let victim = slot_pid(&agents, slot);
        // SAFETY: kill(2) on a pid we just read.
        unsafe { libc::kill(victim as i32, libc::SIGKILL) };
        let (code, err) = finish(child);
        assert_eq!(code, 0, "slot {slot}: {err}");
        assert!(trajectory(&out) == reference, "slot {slot}: the walk after the restart differs");
        let s = summary(&out);
        assert_eq!(s["restarts"], 1, "slot {slot}");
        assert_eq!(s["processes"].as_array().unwrap().len(), 9);
        assert_clean(&agents, s["prefix"].as_str().unwrap());
    }
}

#[test]
fn ctrl_c_stops_everything_within_two_seconds() {
    interrupt_stops_everything_within_two_seconds(libc::SIGINT);
}

#[test]
fn sigterm_stops_everything_within_two_seconds() {
    interrupt_stops_everything_within_two_seconds(libc::SIGTERM);
}

/// A closed terminal (SIGHUP) stops the run as Ctrl-C does; under `nohup` (SIGHUP ignored
/// from the start) the walk goes on to its end.
#[test]
fn a_hangup_stops_the_run_unless_started_under_nohup() {
    interrupt_stops_everything_within_two_seconds(libc::SIGHUP);
    use std::os::unix::process::CommandExt;
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "slow.toml", 400, "");
    let out = dir.path().join("nohup");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_iziman"));
    cmd.arg("run").arg(&cfg).arg("--out").arg(&out).args(["--quiet", "--no-plots"]);
    cmd.current_dir(root()).stdout(Stdio::null()).stderr(Stdio::piped());
    // SAFETY: between fork and exec only signal(2), async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGHUP, libc::SIG_IGN);
            Ok(())
        });
    }
    let child = cmd.spawn().unwrap();
    let agents = wait_for_agents(child.id());
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGHUP) };
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    assert!(out.join("trajectory.csv").exists());
    assert_clean(&agents, summary(&out)["prefix"].as_str().unwrap());
}

fn interrupt_stops_everything_within_two_seconds(sig: i32) {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = lengthened(&config(dir.path(), "slow.toml", 400, ""), 40);
    let out = dir.path().join("interrupted");
    let child = launch(&cfg, &out, &[]);
    let agents = wait_for_agents(child.id());
    std::thread::sleep(Duration::from_millis(500));
    let t0 = Instant::now();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, sig) };
    let (code, err) = finish(child);
    assert!(t0.elapsed() < Duration::from_secs(2), "took {:?}", t0.elapsed());
    assert_eq!(code, 130, "{err}");
    assert!(!out.join("trajectory.csv").exists(), "a trajectory after Ctrl-C");
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert_eq!(inc["complete"], false);
    assert_clean(&agents, inc["prefix"].as_str().unwrap());
}

/// A SIGKILLed launcher cannot clean up: its agents die of their parent-death signal, and its
/// janitor kills what is left (here a launch script's background child, in the script's
/// process group) and removes the run's files, with no other run needed.
#[test]
fn the_janitor_of_a_sigkilled_launcher_ends_its_processes_and_removes_its_files() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let marker = "987653.5";
    let script = swarm_script_with_a_background_child(dir.path(), marker);
    let cfg = config(dir.path(), "slow.toml", 400, &format!("[launch]\nswarm = [\"{}\"]\n", script.display()));
    let cfg = lengthened(&cfg, 40);
    let child = launch(&cfg, &dir.path().join("k"), &[]);
    let launcher = child.id();
    let agents = wait_for_agents(launcher);
    let janitor: Vec<u32> = all_children(launcher).into_iter().filter(|(_, c)| is_janitor(c)).map(|(p, _)| p).collect();
    assert_eq!(janitor.len(), 1, "{:?}", all_children(launcher));
    std::thread::sleep(Duration::from_millis(300));
    let prefix = format!("iziman_{launcher:x}_");
    let stale = |p: &str| iziman::runtime::transport::leftovers(p).len();
    assert!(stale(&prefix) > 0, "a running walk has its files");
    assert!(!processes_naming(marker).is_empty(), "the scripts' children did not start");
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(launcher as i32, libc::SIGKILL) };
    let _ = finish(child);
    let gone = || {
        agents.iter().all(|(p, _)| !alive(*p))
            && !alive(janitor[0])
            && processes_naming(marker).is_empty()
            && stale(&prefix) == 0
    };
    let until = Instant::now() + Duration::from_secs(10);
    while !gone() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(agents.iter().all(|(p, _)| !alive(*p)), "agents outlived their launcher");
    assert!(processes_naming(marker).is_empty(), "a script's child outlived the launcher");
    let left = iziman::runtime::transport::leftovers(&prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
    assert!(!alive(janitor[0]), "the janitor outlived its work");
    // The directory says the run did not end, and the next run may replace it.
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("k/incomplete.json")).unwrap()).unwrap();
    assert_eq!(inc["complete"], false);
    assert!(inc["reason"].as_str().unwrap().contains("killed"), "{inc}");
    let o = iziman(&["run", "config/paper.toml", "--out", dir.path().join("k").to_str().unwrap(), "--no-plots"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dir.path().join("k/incomplete.json").exists());
}

/// The janitor refuses a prefix that is not a run's: it would name other files and processes.
#[test]
fn a_janitor_refuses_a_prefix_that_is_not_a_runs() {
    for bad in ["", "iziman_", "iceoryx2", "iziman_1_2_/.."] {
        let o = iziman(&["janitor", "--prefix", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--prefix") && err.contains("iziman_<hex>_<hex>_"), "{err}");
    }
}

/// A run killed outright in one process, over a previous run's directory: what is left says the
/// run did not end; the previous run's trajectory, summary and plots are not left to pass for
/// this one.
#[test]
fn a_run_killed_outright_leaves_its_directory_marked_incomplete() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    run_walk("config/paper.toml", &out, &["--in-process", "--quiet"]);
    assert!(out.join("summary.json").exists() && out.join("plots").exists());
    let cfg = lengthened(&config(dir.path(), "slow.toml", 400, ""), 40);
    let child = launch(&cfg, &out, &["--in-process", "--quiet"]);
    let until = Instant::now() + Duration::from_secs(20);
    while !out.join("incomplete.json").exists() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    let _ = finish(child);
    for stale in ["summary.json", "trajectory.csv", "plots", "trajectory.partial.csv"] {
        assert!(!out.join(stale).exists(), "{stale} left beside a killed run");
    }
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert_eq!(inc["complete"], false);
    assert_eq!(inc["reason"], iziman::rundir::RUNNING);
    assert_eq!(iziman(&["check", out.to_str().unwrap()]).status.code(), Some(2), "check took a killed run");
}

/// With its janitor killed too, a SIGKILLed launcher's files stay until the next run sweeps them.
#[test]
fn the_next_run_sweeps_the_files_of_a_launcher_killed_with_its_janitor() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = lengthened(&config(dir.path(), "slow.toml", 400, ""), 40);
    let child = launch(&cfg, &dir.path().join("k"), &[]);
    let launcher = child.id();
    let agents = wait_for_agents(launcher);
    std::thread::sleep(Duration::from_millis(300));
    for (pid, _) in all_children(launcher).into_iter().filter(|(_, c)| is_janitor(c)) {
        // SAFETY: kill(2) on our child's child, not yet reaped (its parent is alive).
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    }
    std::thread::sleep(Duration::from_millis(50));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(launcher as i32, libc::SIGKILL) };
    let _ = finish(child);
    let until = Instant::now() + Duration::from_secs(10);
    while agents.iter().any(|(p, _)| alive(*p)) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(agents.iter().all(|(p, _)| !alive(*p)), "agents outlived their launcher");
    let prefix = format!("iziman_{launcher:x}_");
    let stale = |p: &str| iziman::runtime::transport::leftovers(p).len();
    assert!(stale(&prefix) > 0, "without a janitor a SIGKILLed launcher cannot clean up; the test expects its files");
    let o = iziman(&["run", "--out", dir.path().join("next").to_str().unwrap()]);
    assert!(o.status.success());
    assert_eq!(stale(&prefix), 0, "the next run did not sweep the dead run's files");
}

fn faulty_run(
    joint: &str,
    program: &[&str],
    particles: usize,
    launch_extra: &str,
) -> (tempfile::TempDir, i32, String, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let plain = config(dir.path(), "plain.toml", particles, "");
    let reference = in_process_reference(&plain, dir.path());
    let cmd: Vec<String> = program.iter().map(|s| format!("{s:?}")).collect();
    let extra = format!("[launch]\n{launch_extra}\n[launch.joints]\n{joint} = [{}]\n", cmd.join(", "));
    let cfg = config(dir.path(), "faulty.toml", particles, &extra);
    let out = dir.path().join("out");
    let child = launch(&cfg, &out, &[]);
    let (code, err) = finish(child);
    (dir, code, err, reference)
}

#[test]
fn a_crashing_agent_is_restarted_and_the_walk_is_identical() {
    let _g = serial();
    let marker = tempfile::tempdir().unwrap();
    let m = marker.path().join("crashed").display().to_string();
    let (dir, code, err, reference) =
        faulty_run("r_ankle", &[&bin("iziman-fault-crash"), "--after", "60", "--marker", &m], 20, "");
    assert_eq!(code, 0, "{err}");
    let out = dir.path().join("out");
    assert!(trajectory(&out) == reference);
    let s = summary(&out);
    assert_eq!(s["restarts"], 1);
    assert!(Path::new(&m).exists(), "the fault agent never crashed");
    assert!(err.contains("killed by signal 6 (SIGABRT"), "the restart does not say how the agent died:\n{err}");
    let pids: Vec<u32> = s["processes"].as_array().unwrap().iter().map(|p| p["pid"].as_u64().unwrap() as u32).collect();
    assert!(pids.iter().all(|p| !alive(*p)), "an agent outlived the run");
    assert!(
        iziman::runtime::transport::leftovers(s["prefix"].as_str().unwrap()).is_empty(),
        "the crash left files behind"
    );
}

/// A `/dev/shm` too small for the run's queues (a private 1 MB tmpfs over it, in a mount
/// namespace of the test's own; and a user namespace unless the test runs as root) is named before anything starts: a tmpfs hands out pages only
/// when they are written, so without the check the first process to write past the room left
/// died of SIGBUS, the launcher itself ("Bus error", exit code 135) or an agent, restarted until
/// its restarts ran out. An agent that still dies of it (the room taken by someone else during
/// the walk, here by `--bus-error`) is restarted, and the trace says what killed it.
#[test]
fn a_full_dev_shm_is_named() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    // `script` run over a private tmpfs of `size` on /dev/shm, then `iziman run` into `out`,
    // which ends the script with its exit code; and what is left in that /dev/shm after it.
    let walk_over = |size: &str, script: &str, out: &Path| {
        // Root needs no user namespace (and a machine may refuse unprivileged ones to root alike).
        // SAFETY: geteuid(2) cannot fail.
        let namespaces: &[&str] =
            if unsafe { libc::geteuid() } == 0 { &["--mount"] } else { &["--user", "--map-root-user", "--mount"] };
        let o = Command::new("unshare")
            .args(namespaces)
            .args(["sh", "-c"])
            .arg(format!(
                "mount -t tmpfs -o size={size} tmpfs /dev/shm && {script} \"$0\" \"$@\"; c=$?; ls /dev/shm; exit $c"
            ))
            .arg(env!("CARGO_BIN_EXE_iziman"))
            .args(["run", "config/walk.toml", "--out", out.to_str().unwrap(), "--quiet", "--no-plots"])
            .current_dir(root())
            .output()
            .expect("unshare (util-linux) runs the walk over a small /dev/shm");
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(!err.contains("unshare:") && !err.contains("mount:"), "the namespace could not be made: {err}");
        (o.status.code(), err, String::from_utf8_lossy(&o.stdout).to_string())
    };
    let out = dir.path().join("small");
    let (code, err, left) = walk_over("1M", "", &out);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("/dev/shm has 1.0 MB free and a run of 8 agents needs about 6.8 MB of shared memory"),
        "{err}"
    );
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert!(inc["reason"].as_str().unwrap().contains("/dev/shm has 1.0 MB free"), "{inc}");
    assert!(!out.join("trajectory.csv").exists());
    assert_eq!(left.trim(), "", "files left in /dev/shm");
    // Room taken by the files of a dead run (launcher pid 0x3ffffe, beyond the usual pids) is
    // counted only after the run has swept them: the walk goes ahead.
    let out = dir.path().join("swept");
    let stale = "head -c 4000000 /dev/zero > /dev/shm/iziman_3ffffe_1_stale.data &&";
    let (code, err, left) = walk_over("8M", stale, &out);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.join("trajectory.csv").exists());
    assert_eq!(left.trim(), "", "files left in /dev/shm");

    let marker = tempfile::tempdir().unwrap();
    let m = marker.path().join("crashed").display().to_string();
    let crash = [&bin("iziman-fault-crash"), "--after", "60", "--marker", &m, "--bus-error"];
    let (dir, code, err, reference) = faulty_run("r_ankle", &crash, 20, "");
    assert_eq!(code, 0, "{err}");
    assert!(trajectory(&dir.path().join("out")) == reference);
    assert!(err.contains("error: SIGBUS: a page of shared memory could not be had; is /dev/shm full?"), "{err}");
    assert!(err.contains("killed by signal 7 (SIGBUS: a page of shared memory could not be had"), "{err}");
    let s = summary(&dir.path().join("out"));
    assert_eq!(s["restarts"], 1);
    assert!(iziman::runtime::transport::leftovers(s["prefix"].as_str().unwrap()).is_empty());
}

#[test]
fn a_silent_agent_is_treated_as_dead() {
    let _g = serial();
    let marker = tempfile::tempdir().unwrap();
    let m = marker.path().join("silent").display().to_string();
    let (dir, code, err, reference) =
        faulty_run("l_hip", &[&bin("iziman-fault-hang"), "--after", "40", "--marker", &m], 20, "deadline_ms = 400");
    assert_eq!(code, 0, "{err}");
    let out = dir.path().join("out");
    assert!(trajectory(&out) == reference);
    assert_eq!(summary(&out)["restarts"], 1);
    assert!(err.contains("deadline missed"), "no trace of the missed deadline:\n{err}");
}

#[test]
fn an_agent_that_ignores_sigterm_is_killed() {
    let _g = serial();
    let (dir, code, err, reference) = faulty_run("l_ankle", &[&bin("iziman-fault-ignore-term")], 20, "grace_ms = 200");
    assert_eq!(code, 0, "{err}");
    let out = dir.path().join("out");
    assert!(trajectory(&out) == reference);
    let s = summary(&out);
    let pids: Vec<u32> = s["processes"].as_array().unwrap().iter().map(|p| p["pid"].as_u64().unwrap() as u32).collect();
    assert!(pids.iter().all(|p| !alive(*p)), "an agent survived the stop ladder");
    assert!(iziman::runtime::transport::leftovers(s["prefix"].as_str().unwrap()).is_empty());
}

#[test]
fn messages_outside_the_hierarchy_are_dropped() {
    let _g = serial();
    let (dir, code, err, reference) = faulty_run("r_knee", &[&bin("iziman-fault-garbage")], 20, "");
    assert_eq!(code, 0, "{err}");
    let out = dir.path().join("out");
    assert!(trajectory(&out) == reference, "a message outside the hierarchy was acted on");
    assert!(err.contains("message outside the protocol dropped"), "no trace of the dropped messages");
    assert_eq!(summary(&out)["restarts"], 0);
    let o = iziman(&["inspect", out.to_str().unwrap(), "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rejected = r["rejected_messages"].as_array().unwrap();
    assert!(rejected.iter().any(|m| m["agent"] == "swarm-r_knee"), "inspect does not list the rejected messages");
    // Its second hello was refused: it was not restarted, so no frame was searched again.
    assert!(
        rejected.iter().any(|m| m["by"] == "launcher"
            && m["agent"] == "swarm-r_knee"
            && m["reason"] == "a hello from an agent that was not started again"),
        "inspect does not list the second hello: {rejected:?}"
    );
    // The poisoned replies the transport refused, each for its reason, on the swarm's service.
    for reason in ["not sealed with the run's key", "a sender that may not write to this service", "a replayed"] {
        assert!(
            rejected.iter().any(|m| m["what"] == "message refused"
                && m["service"] == "iziman/out/4"
                && m["reason"].as_str().is_some_and(|r| r.starts_with(reason))),
            "inspect does not list a refusal for {reason:?}: {rejected:?}"
        );
    }
}

#[test]
fn when_restarts_run_out_the_run_fails_and_says_so() {
    let _g = serial();
    let (dir, code, err, _) =
        faulty_run("l_knee", &[&bin("iziman-fault-hang"), "--after", "0"], 20, "deadline_ms = 200\nmax_restarts = 2");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("restarts"), "{err}");
    let out = dir.path().join("out");
    assert!(!out.join("trajectory.csv").exists());
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert_eq!(inc["complete"], false);
    assert!(iziman::runtime::transport::leftovers(inc["prefix"].as_str().unwrap()).is_empty());
}

#[test]
fn two_walks_at_once_do_not_see_each_other() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = root().join("config/paper.toml");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let ca = launch(&cfg, &a, &["--seed", "11"]);
    let cb = launch(&cfg, &b, &["--seed", "12"]);
    let (ea, eb) = (finish(ca), finish(cb));
    assert_eq!(ea.0, 0, "{}", ea.1);
    assert_eq!(eb.0, 0, "{}", eb.1);
    for (out, seed) in [(&a, "11"), (&b, "12")] {
        let solo = dir.path().join(format!("solo{seed}"));
        let o =
            iziman(&["run", cfg.to_str().unwrap(), "--out", solo.to_str().unwrap(), "--seed", seed, "--in-process"]);
        assert!(o.status.success());
        assert!(trajectory(out) == trajectory(&solo), "seed {seed}: a concurrent run changed the walk");
    }
}

/// Two users' runs at once on one machine: each user has an iceoryx2 root of its own (before
/// 2026-12-25 the second user's run failed, "node creation: InternalError", on the first one's
/// root, readable by its owner only). Needs root, to start the second user's run as `nobody`.
#[test]
fn two_users_walk_at_once() {
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::process::CommandExt;
    const NOBODY: u32 = 65534;
    // `cmd` run as `nobody`.
    fn as_nobody(cmd: &mut Command) -> &mut Command {
        // SAFETY: between fork and exec only async-signal-safe calls: setgroups(2), setgid(2), setuid(2).
        unsafe {
            cmd.pre_exec(|| {
                if libc::setgroups(0, std::ptr::null()) != 0 || libc::setgid(NOBODY) != 0 || libc::setuid(NOBODY) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            })
        }
    }
    // Root, and able to become `nobody` (not so in a user namespace that does not map it).
    if as_nobody(&mut Command::new(env!("CARGO_BIN_EXE_iziman"))).arg("--version").output().is_err() {
        eprintln!("two_users_walk_at_once: not run, it needs root to start a second user's run");
        return;
    }
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let cfg = root().join("config/walk.toml");
    let reference = in_process_reference(&cfg, dir.path());
    // The first user's walk, long enough to be on while the second one's runs.
    let slow = lengthened(&config(dir.path(), "slow.toml", 300, ""), 40);
    let first = dir.path().join("first");
    let child = launch(&slow, &first, &["--no-plots"]);
    let agents = wait_for_agents(child.id());
    wait_until_walking(&first);
    let second = dir.path().join("second");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_iziman"));
    cmd.arg("run").arg(&cfg).arg("--out").arg(&second).args(["--quiet", "--no-plots"]).current_dir(root());
    let o = as_nobody(&mut cmd).output().unwrap();
    assert!(o.status.success(), "the second user's run: {}", String::from_utf8_lossy(&o.stderr));
    assert!(alive(child.id()), "the first run ended before the second: the test needs a longer walk");
    assert!(trajectory(&second) == reference, "the second user's walk differs");
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    assert_clean(&agents, summary(&first)["prefix"].as_str().unwrap());
    let theirs = format!("/dev/shm/iceoryx2-iziman-{NOBODY}");
    assert!(!Path::new(&theirs).exists(), "{theirs} left behind");
}

#[test]
fn a_lone_iziman_binary_runs_its_agents_as_iziman_agent() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let lone = dir.path().join("iziman");
    std::fs::copy(env!("CARGO_BIN_EXE_iziman"), &lone).unwrap();
    let out = dir.path().join("out");
    let cfg = root().join("config/paper.toml");
    let o = Command::new(&lone).args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["processes"].as_array().unwrap().len(), 8);
    let solo = dir.path().join("solo");
    let o = iziman(&["run", cfg.to_str().unwrap(), "--out", solo.to_str().unwrap(), "--in-process"]);
    assert!(o.status.success());
    assert!(trajectory(&out) == trajectory(&solo));
}

/// A multi-process walk of 300-particle swarms (`extra` appended to its configuration), a fifth
/// of a second into its walk (about a second long here, longer on a busy machine): its directory,
/// the bytes one process writes for it, its output directory, the launcher and the agents.
fn into_a_walk(extra: &str) -> (tempfile::TempDir, Vec<u8>, PathBuf, Child, Vec<(u32, String)>) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "slow.toml", 300, extra);
    let reference = in_process_reference(&cfg, dir.path());
    let out = dir.path().join("out");
    let child = launch(&cfg, &out, &[]);
    let agents = wait_for_agents(child.id());
    wait_until_walking(&out);
    std::thread::sleep(Duration::from_millis(200));
    (dir, reference, out, child, agents)
}

/// Waits for the run of `child` (at most 120 s: a hung run fails the test) and asserts that it
/// succeeded with the walk of `reference`, `restarts` restarts and nothing left; returns its stderr.
fn walks_the_same(child: Child, out: &Path, reference: &[u8], agents: &[(u32, String)], restarts: u64) -> String {
    let (code, err) = finish_within(child, Duration::from_secs(120), |_| {});
    assert_eq!(code, 0, "{err}");
    assert!(trajectory(out) == reference, "the walk differs from one process's");
    let s = summary(out);
    assert_eq!(s["restarts"], restarts, "{err}");
    assert_clean(agents, s["prefix"].as_str().unwrap());
    err
}

#[test]
fn a_hung_coordinator_is_restarted_and_the_walk_is_identical() {
    // Only the launcher watches the coordinator. Stopped for good (SIGSTOP, standing for a
    // deadlock or an endless loop), it sends nothing; after ten deadlines of that it is killed and
    // started again, and the new one replays the journal: the walk an undisturbed run makes.
    let _g = serial();
    let (_dir, reference, out, child, agents) = into_a_walk("[launch]\ndeadline_ms = 300\n");
    // SAFETY: kill(2) on the pid of our own run's coordinator.
    unsafe { libc::kill(slot_pid(&agents, 7) as i32, libc::SIGSTOP) };
    let err = walks_the_same(child, &out, &reference, &agents, 1);
    assert!(err.contains("restarting agent") && err.contains("it sent nothing for 3000 ms"), "{err}");
}

#[test]
fn a_coordinator_paused_with_its_launcher_is_not_taken_for_hung() {
    // The whole run stopped for longer than the coordinator may be silent (a debugger, a frozen
    // process tree): the launcher, woken first, counts the silence afresh, so nothing restarts.
    let _g = serial();
    let (_dir, reference, out, child, agents) = into_a_walk("[launch]\ndeadline_ms = 300\n");
    let (launcher, coordinator) = (child.id() as i32, slot_pid(&agents, 7) as i32);
    // SAFETY: kill(2) on our own launcher and its coordinator.
    unsafe {
        libc::kill(coordinator, libc::SIGSTOP);
        libc::kill(launcher, libc::SIGSTOP);
    }
    std::thread::sleep(Duration::from_secs(4));
    unsafe { libc::kill(launcher, libc::SIGCONT) };
    std::thread::sleep(Duration::from_millis(100));
    unsafe { libc::kill(coordinator, libc::SIGCONT) };
    walks_the_same(child, &out, &reference, &agents, 0);
}

#[test]
fn pausing_agents_changes_nothing() {
    // SIGSTOP and SIGCONT (a debugger, a shell's job control, a busy host) interrupt the agents'
    // waits; an interrupted wait is a spurious wake-up, so the walk goes on and comes out the same.
    let _g = serial();
    let (_dir, reference, out, child, agents) = into_a_walk("");
    for slot in [7usize, 1, 6] {
        let pid = slot_pid(&agents, slot) as i32;
        // SAFETY: kill(2) on pids of our own run's agents.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(300));
        unsafe { libc::kill(pid, libc::SIGCONT) };
        std::thread::sleep(Duration::from_millis(200));
    }
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    assert!(trajectory(&out) == reference, "the walk after the pauses differs");
    assert_clean(&agents, summary(&out)["prefix"].as_str().unwrap());
}

/// Live processes whose command line names `needle`, with it.
pub fn processes_naming(needle: &str) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let cmd = String::from_utf8_lossy(&std::fs::read(format!("/proc/{p}/cmdline")).unwrap_or_default())
            .replace('\0', " ");
        if cmd.contains(needle) && alive(p) {
            out.push((p, cmd));
        }
    }
    out
}

/// Waits until process `pid` catches SIGINT (its `SigCgt` mask in `/proc`).
fn wait_for_handler(pid: u32) {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let caught = status
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
            .unwrap_or(0);
        if caught & (1 << (libc::SIGINT - 1)) != 0 {
            return;
        }
        assert!(Instant::now() < until, "iziman run never caught SIGINT");
        std::thread::sleep(Duration::from_micros(200));
    }
}

#[test]
fn a_signal_at_any_moment_of_the_start_stops_the_run_cleanly() {
    // Before this fix the handlers were installed once every agent was spawned: a SIGINT or
    // SIGTERM in the first ~55 ms killed the launcher by its default action.
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "slow.toml", 300, "");
    for (i, (delay_ms, sig)) in
        [(0u64, libc::SIGINT), (5, libc::SIGTERM), (20, libc::SIGINT), (50, libc::SIGTERM), (120, libc::SIGINT)]
            .into_iter()
            .enumerate()
    {
        let out = dir.path().join(format!("early{i}"));
        let child = launch(&cfg, &out, &[]);
        // From the moment `iziman run` catches SIGINT (a few instructions after exec; before that
        // no program can), any signal must give a clean interrupted run.
        wait_for_handler(child.id());
        std::thread::sleep(Duration::from_millis(delay_ms));
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, sig) };
        let (code, err) = finish(child);
        assert_eq!(code, 130, "signal {sig} after {delay_ms} ms: {err}");
        assert!(!out.join("trajectory.csv").exists());
        let inc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
        let prefix = inc["prefix"].as_str().unwrap().to_string();
        assert!(!prefix.is_empty());
        let until = Instant::now() + Duration::from_secs(10);
        while !processes_naming(&prefix).is_empty() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(processes_naming(&prefix).is_empty(), "after {delay_ms} ms: agents left running");
        let left = iziman::runtime::transport::leftovers(&prefix);
        assert!(left.is_empty(), "after {delay_ms} ms: files left behind: {left:?}");
    }
}

/// Until the configuration is validated `iziman run` has written nothing and keeps the default
/// action of a signal: a Ctrl-C while it validates a long planned walk (7,000 steps, about 5 s
/// here) ends it at once, where the counting handler made it wait for the validation's end. So
/// too when it was started with SIGINT ignored and blocked (a script's background job has it
/// ignored): a run stops on a Ctrl-C at any moment, whatever its parent left it.
#[test]
fn a_ctrl_c_while_a_long_walk_is_validated_ends_the_run_at_once_leaving_nothing() {
    use std::os::unix::process::{CommandExt, ExitStatusExt};
    let dir = tempfile::tempdir().unwrap();
    for ignored in [false, true] {
        let out = dir.path().join(format!("long-{ignored}"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_iziman"));
        cmd.args(["run", "config/walk.toml", "--out"]).arg(&out).args(["--set", "gait.steps=7000", "--quiet"]);
        cmd.current_dir(root()).stdout(Stdio::null()).stderr(Stdio::piped());
        // Whatever the test's own parent left (the suite run in a script's background inherits
        // SIGINT ignored), the child starts as a shell's foreground job would, or as a background
        // one with SIGINT ignored and blocked.
        // SAFETY: between fork and exec only async-signal-safe calls: signal(2), sigprocmask(2).
        unsafe {
            cmd.pre_exec(move || {
                let mut set: libc::sigset_t = std::mem::zeroed();
                libc::sigemptyset(&mut set);
                libc::sigaddset(&mut set, libc::SIGINT);
                if ignored {
                    libc::signal(libc::SIGINT, libc::SIG_IGN);
                    libc::sigprocmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
                } else {
                    libc::signal(libc::SIGINT, libc::SIG_DFL);
                    libc::sigprocmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
        let mask = |name: &str| {
            let m = status.lines().find_map(|l| l.strip_prefix(name)).unwrap().trim();
            u64::from_str_radix(m, 16).unwrap() & (1 << (libc::SIGINT - 1))
        };
        assert_eq!(mask("SigCgt:"), 0, "SIGINT caught while the walk is validated (ignored: {ignored})");
        assert_eq!(mask("SigIgn:"), 0, "SIGINT ignored while the walk is validated (ignored: {ignored})");
        assert_eq!(mask("SigBlk:"), 0, "SIGINT blocked while the walk is validated (ignored: {ignored})");
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.signal(), Some(libc::SIGINT), "ignored: {ignored}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(!out.exists(), "the run directory was made (ignored: {ignored})");
    }
}

/// The limit of open files: a soft one set low is raised toward the hard one (every process of
/// a run holds iceoryx2's descriptors, the launcher about 200) and the run walks as ever; a hard
/// one too low for the run fails it before anything is started, naming the limit and what the
/// run needs (exit 1), with nothing left running.
#[test]
fn a_low_limit_of_open_files_is_raised_or_named_before_the_run_starts() {
    use std::os::unix::process::CommandExt;
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = root().join("config/walk.toml");
    let reference = in_process_reference(&cfg, dir.path());
    for hard_too in [false, true] {
        let out = dir.path().join(format!("limited-{hard_too}"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_iziman"));
        cmd.arg("run").arg(&cfg).arg("--out").arg(&out).args(["--quiet", "--no-plots"]);
        cmd.current_dir(root()).stdout(Stdio::null()).stderr(Stdio::piped());
        // SAFETY: between fork and exec only async-signal-safe calls: getrlimit(2), setrlimit(2).
        unsafe {
            cmd.pre_exec(move || {
                let mut r: libc::rlimit = std::mem::zeroed();
                libc::getrlimit(libc::RLIMIT_NOFILE, &mut r);
                r.rlim_cur = 128;
                if hard_too {
                    r.rlim_max = 128;
                }
                if libc::setrlimit(libc::RLIMIT_NOFILE, &r) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().unwrap();
        let pid = child.id();
        let (code, err) = finish(child);
        if hard_too {
            assert_eq!(code, 1, "{err}");
            assert!(err.contains("may open 128 files") && err.contains("ulimit -n 256"), "{err}");
            assert!(all_children(pid).is_empty());
            let inc: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
            assert!(inc["reason"].as_str().unwrap().contains("may open 128 files"), "{inc}");
            assert!(!out.join("trajectory.csv").exists());
        } else {
            assert_eq!(code, 0, "{err}");
            assert!(trajectory(&out) == reference, "the walk under a raised limit differs");
        }
    }
}

#[test]
fn ctrl_c_in_one_process_leaves_an_incomplete_run() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = lengthened(&config(dir.path(), "slow.toml", 300, ""), 40);
    let out = dir.path().join("one");
    let child = launch(&cfg, &out, &["--in-process"]);
    std::thread::sleep(Duration::from_millis(600));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let (code, err) = finish(child);
    assert_eq!(code, 130, "{err}");
    assert!(!out.join("trajectory.csv").exists());
    let inc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incomplete.json")).unwrap()).unwrap();
    assert_eq!(inc["reason"], "interrupted");
    let frames = inc["frames_committed"].as_u64().unwrap();
    assert!(frames > 0, "{inc}");
    let partial = std::fs::read_to_string(out.join("trajectory.partial.csv")).unwrap();
    assert_eq!(partial.lines().count() as u64, frames + 1, "the partial trajectory has every committed frame");
    assert!(iziman(&["check", out.to_str().unwrap()]).status.code() == Some(2), "check refuses an incomplete run");
}

/// A launch program for a swarm that is a script leaving a child in the background (`sleep
/// MARKER`, in the script's process group) and then running the swarm agent.
fn swarm_script_with_a_background_child(dir: &Path, marker: &str) -> std::path::PathBuf {
    let script = dir.join("swarm.sh");
    std::fs::write(&script, format!("#!/bin/sh\nsleep {marker} &\nexec {} \"$@\"\n", bin("iziman-swarm"))).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    script
}

#[test]
fn what_an_agent_program_leaves_behind_is_ended_with_the_run() {
    // A launch program that is a script with a background child: before the launcher became the
    // run's subreaper, the child outlived the run, holding the launcher's stderr open.
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let marker = "987654.5";
    let script = swarm_script_with_a_background_child(dir.path(), marker);
    let cfg = config(dir.path(), "script.toml", 20, &format!("[launch]\nswarm = [\"{}\"]\n", script.display()));
    let out = dir.path().join("out");
    // No pipes: without the fix a pipe would stay open as long as the orphans live.
    let status = Command::new(env!("CARGO_BIN_EXE_iziman"))
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--no-plots"])
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let until = Instant::now() + Duration::from_secs(10);
    while !processes_naming(marker).is_empty() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(processes_naming(marker).is_empty(), "the scripts' children outlived the run");
}

#[test]
fn two_runs_into_one_directory_are_refused_but_one() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let cfg = config(dir.path(), "slow.toml", 200, "");
    // A previous run in the directory: both would be allowed to replace it, one at a time.
    let first =
        iziman(&["run", "config/paper.toml", "--out", out.to_str().unwrap(), "--in-process", "--no-plots", "--quiet"]);
    assert!(first.status.success());
    let start = || {
        Command::new(env!("CARGO_BIN_EXE_iziman"))
            .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-plots", "--quiet"])
            .current_dir(root())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (start(), start());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let mut codes = [a.status.code(), b.status.code()];
    codes.sort();
    assert_eq!(
        codes,
        [Some(0), Some(2)],
        "{} / {}",
        String::from_utf8_lossy(&a.stderr),
        String::from_utf8_lossy(&b.stderr)
    );
    let refused = if a.status.code() == Some(2) { &a } else { &b };
    assert!(String::from_utf8_lossy(&refused.stderr).contains("another run is writing it"));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(!left.iter().any(|n| n.to_string_lossy().contains("iziman-lock")), "{left:?}");
    let check = iziman(&["check", out.to_str().unwrap()]);
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stdout));
}

/// Waits until the launcher writing `out` has started the walk (every agent said hello).
pub fn wait_until_walking(out: &Path) {
    let trace = out.join("trace/launcher.jsonl");
    let until = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(&trace).unwrap_or_default().contains("every agent is ready") {
        assert!(Instant::now() < until, "the walk did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The run's prefix, read from an agent's command line (where any process can read it).
fn prefix_of(agents: &[(u32, String)]) -> String {
    let cmd = &agents[0].1;
    let rest = &cmd[cmd.find("--prefix ").expect("an agent names its prefix") + "--prefix ".len()..];
    rest.split(' ').next().unwrap().to_string()
}

#[test]
fn a_rogue_process_that_knows_the_prefix_changes_nothing() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    // A walk long enough (about 4 s here) to outlast the rogue's 1.5 s: once its agents stop,
    // their places on the services are free, and a publisher taken then could still send only
    // what the agents refuse (sealed with another key).
    let cfg = lengthened(&config(dir.path(), "slow.toml", 300, ""), 40);
    let reference = in_process_reference(&cfg, dir.path());
    let out = dir.path().join("attacked");
    let child = launch(&cfg, &out, &[]);
    let agents = wait_for_agents(child.id());
    let prefix = prefix_of(&agents);
    // Once every agent holds its ports (the walk has started), the rogue tries every service.
    wait_until_walking(&out);
    let rogue =
        Command::new(bin("iziman-fault-rogue")).args(["--prefix", &prefix, "--for-ms", "1500"]).output().unwrap();
    assert!(rogue.status.success(), "{}", String::from_utf8_lossy(&rogue.stderr));
    let report: serde_json::Value = serde_json::from_slice(&rogue.stdout).unwrap();
    let mut child = child;
    assert!(
        child.try_wait().unwrap().is_none()
            && !std::fs::read_to_string(out.join("trace/launcher.jsonl")).unwrap().contains("walk complete"),
        "the walk ended before the rogue gave up: the test needs a longer walk"
    );
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    // It could open the services and wake every agent, but publish on none of them: each has
    // its owners' publishers and no room for another.
    assert_eq!(report["opened"], true, "{report}");
    assert_eq!(report["publishers"], 0, "{report}");
    assert!(report["publishers_refused"].as_u64().unwrap() >= 16, "{report}");
    assert!(report["wakeups"].as_u64().unwrap() > 0, "{report}");
    assert!(trajectory(&out) == reference, "the rogue changed the walk");
    let s = summary(&out);
    assert_eq!(s["restarts"], 0);
    assert_clean(&agents, &prefix);
}

#[test]
fn a_paused_launcher_loses_no_journal_record() {
    // The launcher stopped for 3 s while the coordinator commits about 600 frames a second: the
    // journal's service never overflows (the coordinator waits for room), so every record arrives
    // in order and the walk is the one-process walk.
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("config/walk.toml")).unwrap();
    let cfg = dir.path().join("long.toml");
    std::fs::write(&cfg, text.replace("steps = 10", "steps = 80")).unwrap();
    let reference = in_process_reference(&cfg, dir.path());
    let out = dir.path().join("paused");
    let child = launch(&cfg, &out, &["--quiet", "--no-plots"]);
    let agents = wait_for_agents(child.id());
    wait_until_walking(&out);
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_secs(3));
    // SAFETY: as above.
    unsafe { libc::kill(child.id() as i32, libc::SIGCONT) };
    let (code, err) = finish(child);
    assert_eq!(code, 0, "{err}");
    assert!(trajectory(&out) == reference, "the walk after the pause differs");
    assert_clean(&agents, &prefix_of(&agents));
}

#[test]
fn set_overrides_reach_every_process_and_match_the_edited_file() {
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let paper = root().join("config/paper.toml");
    let (set, many) = (dir.path().join("set"), dir.path().join("many"));
    let args = ["--set", "gait.steps=4", "--set", "swarm.particles=30", "--quiet", "--no-plots"];
    let o = iziman(
        &[&["run", paper.to_str().unwrap(), "--out", set.to_str().unwrap(), "--in-process"][..], &args].concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = iziman(&[&["run", paper.to_str().unwrap(), "--out", many.to_str().unwrap()][..], &args].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The same walk as the file edited by hand, in one process and in many.
    let text = std::fs::read_to_string(&paper).unwrap();
    assert!(text.contains("steps = 10") && text.contains("particles = 20"));
    let edited = dir.path().join("edited.toml");
    std::fs::write(&edited, text.replace("steps = 10", "steps = 4").replace("particles = 20", "particles = 30"))
        .unwrap();
    let reference = in_process_reference(&edited, dir.path());
    assert!(trajectory(&set) == reference, "--set gives another walk than the edited file");
    assert!(trajectory(&many) == reference, "the agents did not get the overrides");
    assert_eq!(summary(&set)["steps"], 4);
}

#[test]
fn agents_die_with_their_launcher_under_a_subreaper() {
    // Under a child subreaper the agents of a SIGKILLed launcher are re-parented to it, not to
    // pid 1; killed from 20 ms to 1 s after the start (before, while and after the agents are
    // forked and exec'd), none outlives it.
    let _g = serial();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "slow.toml", 300, "");
    let mut orphans = 0;
    for (i, ms) in [20u64, 50, 80, 130, 200, 300, 1000].into_iter().enumerate() {
        let out = dir.path().join(format!("k{i}"));
        let o = Command::new(bin("iziman-fault-subreaper"))
            .args(["--kill-after-ms", &ms.to_string(), "--"])
            .arg(env!("CARGO_BIN_EXE_iziman"))
            .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--no-plots"])
            .current_dir(root())
            .stderr(Stdio::null())
            .output()
            .unwrap();
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["left_alive"], 0, "killed after {ms} ms: {report}");
        orphans += report["orphans_seen"].as_u64().unwrap();
    }
    // The later kills come once the agents run: their orphans were there to outlive it.
    assert!(orphans > 0, "no kill came after the agents started");
    // What the killed launchers left in shared memory goes with the next run's sweep.
    iziman::runtime::transport::cleanup_stale_runs();
}

/// An agent handed bytes that are not a plan says so in its trace and takes none (it plans the
/// walk itself; it then fails here for want of the run's key, no launcher having started it, and
/// leaves no shared-memory file behind).
#[test]
fn an_agent_handed_a_broken_plan_says_so_and_takes_none() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("plan.bin");
    std::fs::write(&garbage, b"not a plan").unwrap();
    let trace = dir.path().join("trace");
    let cfg = root().join("config/walk.toml");
    let line = format!(
        "exec '{}' agent --prefix iziman_broken_plan_ --config '{}' --slot 0 --trace-dir '{}' --trace-log info 4<'{}'",
        env!("CARGO_BIN_EXE_iziman"),
        cfg.display(),
        trace.display(),
        garbage.display()
    );
    let o = Command::new("bash").args(["-c", &line]).env("IZIMAN_PLAN_FD", "4").output().unwrap();
    assert!(!o.status.success());
    let text = std::fs::read_to_string(trace.join("swarm-l_hip.jsonl")).unwrap();
    assert!(text.contains("the launcher's plan was not taken") && text.contains("does not decode"), "{text}");
    assert!(!text.contains("plan taken from the launcher"), "{text}");
    let left = iziman::runtime::transport::leftovers("iziman_broken_plan_");
    assert!(left.is_empty(), "files left behind: {left:?}");
}
