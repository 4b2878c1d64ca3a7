//! `iziman sim DIR`: plays a written walk in MuJoCo, on a model generated from the walker's
//! anthropometry (`export::mjcf`), at the walk's own timing (or `--speed` times it), with every
//! joint position-servoed to the plan and the plan's inverse-dynamics torques fed forward — no
//! balance feedback beyond the servos — and reports whether the walker stays upright.
//!
//! MuJoCo comes from PyPI (the `mujoco` package ships the C library); on first use it is
//! installed into a virtual environment under the cache directory (`IZIMAN_CACHE_DIR`, else
//! `$XDG_CACHE_HOME/iziman`, else `~/.cache/iziman`). The replay itself is `sim_replay.py`, shipped
//! inside the binary.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::export::mjcf::{MjcfOptions, mjcf};
use crate::export::motion::{qpos_of, sole_points, supports, turns_trunk};
use crate::model::joint::Vec3;
use crate::model::zmp;
use crate::rundir::{ReadError, SUMMARY, gravity_of, read_summary, read_trajectory, summary_in_range, walker_of};
use crate::runtime::signals;

/// The MuJoCo release the replay is made with (the PyPI package's version).
pub const MUJOCO_VERSION: &str = "3.17.0";

const REPLAY: &str = include_str!("sim_replay.py");

/// How the walk is played.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Speed factor: 1 plays the walk at its own timing, 0.5 twice as slowly.
    pub speed: f64,
    /// Sole–floor friction coefficient.
    pub friction: f64,
    /// Every simulated segment mass is multiplied by this; the servos and the feed-forward keep
    /// the planner's masses.
    pub mass_scale: f64,
    /// Servo stiffness and damping are multiplied by this.
    pub stiffness: f64,
    /// A foot counts as loaded (its slip measured) from this share of the body's weight on its
    /// sole.
    pub loaded: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self { speed: 1.0, friction: 1.0, mass_scale: 1.0, stiffness: 1.0, loaded: DEFAULT_LOADED }
    }
}

/// Why a replay could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// An option is out of range.
    #[error("invalid --{option} {value}: {expected}")]
    Invalid {
        /// The option.
        option: &'static str,
        /// The value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The run directory could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// MuJoCo could not be installed or run.
    #[error("{0}")]
    Engine(String),
    /// Ctrl-C or SIGTERM: the replay (or the installation) was ended, its scratch files removed.
    #[error("interrupted")]
    Interrupted,
}

impl SimOptions {
    fn validate(&self) -> Result<(), SimError> {
        for (option, value, lo, hi, expected) in [
            ("speed", self.speed, 0.05, 20.0, "must be from 0.05 to 20"),
            ("friction", self.friction, 1e-3, 10.0, "must be from 0.001 to 10"),
            ("mass-scale", self.mass_scale, 0.1, 10.0, "must be from 0.1 to 10"),
            ("stiffness", self.stiffness, 1e-3, 100.0, "must be from 0.001 to 100"),
            ("loaded", self.loaded, 1e-3, 0.5, "must be from 0.001 to 0.5 (a share of the body's weight)"),
        ] {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(SimError::Invalid { option, value, expected });
            }
        }
        Ok(())
    }
}

/// Plays the walk in `dir` and returns the replay's report (`upright`, `fall_time_s`, COM
/// tracking, slip, ZMP, …).
pub fn simulate(dir: &Path, o: &SimOptions) -> Result<Value, SimError> {
    o.validate()?;
    let rows = read_trajectory(dir)?;
    let summary = read_summary(dir)?;
    let walker = walker_of(&summary)?;
    let gravity = gravity_of(&summary, SUMMARY)?;
    // A frame period no run writes (the configuration's range) would make the replay step
    // through years of a walk, or none of it.
    let dt = summary_in_range(&summary, &["dt_s"], "gait.dt_s", SUMMARY)? / o.speed;
    if rows.len() < 2 {
        return Err(SimError::Read(ReadError::Format {
            path: "trajectory.csv".into(),
            message: "fewer than 2 frames".into(),
        }));
    }
    let coms: Vec<Vec3> = rows.iter().map(|r| r.com).collect();
    // A walk whose trunk turns is played on a model with a waist yaw joint, the first after the
    // floating base.
    let waist_yaw = turns_trunk(&rows);
    let plan = json!({
        "dt": dt,
        "qpos": rows.iter().map(|r| qpos_of(r, waist_yaw)).collect::<Vec<_>>(),
        "support": rows.iter().map(|r| supports(r).to_vec()).collect::<Vec<_>>(),
        "com": coms.iter().map(|c| [c.x, c.y, c.z]).collect::<Vec<_>>(),
        "zmp": zmp::trajectory(&coms, dt, gravity),
        "soles": rows.iter().map(|r| sole_points(r).to_vec()).collect::<Vec<_>>(),
        "height": walker.height,
        "mass": walker.mass,
        "foot_length": walker.foot_length,
        "loaded": o.loaded,
    });
    let base = MjcfOptions::for_walker(&walker, gravity);
    let servo = MjcfOptions { kp: base.kp * o.stiffness, kd: base.kd * o.stiffness, waist_yaw, ..base };
    let model = mjcf(&walker, &MjcfOptions { friction: o.friction, mass_scale: o.mass_scale, ..servo });
    let python = engine()?;
    let work = WorkDir::new()?;
    let write = |name: &str, text: &str| {
        std::fs::write(work.0.join(name), text).map_err(|e| SimError::Engine(format!("cannot write {name}: {e}")))
    };
    write("model.xml", &model)?;
    write("plan.json", &plan.to_string())?;
    write("replay.py", REPLAY)?;
    // MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working directory: the scratch one.
    let out = output_of(
        Command::new(&python)
            .current_dir(&work.0)
            .arg(work.0.join("replay.py"))
            .arg(work.0.join("model.xml"))
            .arg(work.0.join("plan.json")),
        &python.display().to_string(),
    )?;
    if !out.status.success() {
        return Err(SimError::Engine(format!(
            "the MuJoCo replay failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let mut report: Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| SimError::Engine(format!("the MuJoCo replay printed no report ({e})")))?;
    report["holds_invariant_12"] = json!(holds_invariant_12(&report));
    report["speed"] = json!(o.speed);
    report["friction"] = json!(o.friction);
    report["mass_scale"] = json!(o.mass_scale);
    report["stiffness"] = json!(o.stiffness);
    report["loaded"] = json!(o.loaded);
    Ok(report)
}

/// The share of the body's weight on a sole from which the replay counts its foot as loaded
/// (`--loaded`): invariant 12's slip is measured while a foot is loaded.
pub const DEFAULT_LOADED: f64 = 0.05;

/// How far a loaded foot may slip under GAIT.md invariant 12, in foot lengths.
pub const SLIP_LIMIT: f64 = 0.01;

/// GAIT.md invariant 12 on a replay's report: upright (the trunk within 30° of the plan, the
/// pelvis above 60 % of its height: the replay's `upright`) and the loaded feet slipping less
/// than [`SLIP_LIMIT`]. A walk can stay upright and still fail it, its feet sliding.
pub fn holds_invariant_12(r: &Value) -> bool {
    r["upright"] == true && r["max_slip_foot_lengths"].as_f64().is_some_and(|s| s < SLIP_LIMIT)
}

/// The report for the terminal.
pub fn render(dir: &Path, r: &Value) -> String {
    let f = |k: &str| r[k].as_f64().map(|v| format!("{v:.4}")).unwrap_or_else(|| "-".into());
    let verdict = match r["fall_time_s"].as_f64() {
        None if holds_invariant_12(r) => "upright, its loaded feet held (GAIT.md invariant 12 holds)".to_string(),
        None => format!(
            "upright, but its loaded feet slip {:.1} % of a foot length (GAIT.md invariant 12 allows {} %)",
            100.0 * r["max_slip_foot_lengths"].as_f64().unwrap_or(f64::NAN),
            100.0 * SLIP_LIMIT
        ),
        Some(t) => format!("FELL at {t:.3} s of {:.3} s", r["planned_s"].as_f64().unwrap_or(0.0)),
    };
    format!(
        "{}: {verdict} (speed {}×, friction {}, mass ×{}, stiffness ×{}{}; MuJoCo {})\n  COM error rms {} m, max {} m; final pelvis {} m from the plan ({} h)\n  stance-foot slip {} m ({} foot lengths) while loaded{}; {}touchdown {} m ({} foot lengths) from the plan's sole\n  ZMP rms {} m from the plan\n{}",
        dir.display(),
        r["speed"],
        r["friction"],
        r["mass_scale"],
        r["stiffness"],
        r["loaded"].as_f64().map(|l| format!(", loaded from {} % of the weight", 100.0 * l)).unwrap_or_default(),
        r["mujoco"].as_str().unwrap_or("?"),
        f("com_rms_error_m"),
        f("com_max_error_m"),
        f("final_pelvis_error_m"),
        f("final_pelvis_error_h"),
        f("max_slip_m"),
        f("max_slip_foot_lengths"),
        slip_at(r),
        slide(r),
        f("max_touchdown_error_m"),
        f("max_touchdown_error_foot_lengths"),
        f("zmp_rms_error_m"),
        demand(r) + &free_moment(r),
    )
}

/// Where the largest slip was: which sole corner, when, and the share of the body's weight its
/// foot carried (`max_slip_at` of the report; empty when nothing slipped).
fn slip_at(r: &Value) -> String {
    let at = &r["max_slip_at"];
    match (at["leg"].as_str(), at["corner"].as_str(), at["t_s"].as_f64(), at["load_share"].as_f64()) {
        (Some(leg), Some(corner), Some(t), Some(load)) => {
            format!(" (the {leg} {corner} corner at {t:.3} s, its foot carrying {:.0} % of the weight)", 100.0 * load)
        }
        _ => String::new(),
    }
}

/// How much of the slip was sliding on the floor, and how often a foot bounced as it landed
/// (`max_slide_foot_lengths` and `touchdown_bounces` of the report).
fn slide(r: &Value) -> String {
    match (r["max_slide_foot_lengths"].as_f64(), r["touchdown_bounces"].as_u64()) {
        (Some(s), Some(b)) => format!("sliding on the floor {s:.4} foot lengths, {b} touchdown bounces; "),
        _ => String::new(),
    }
}

/// The plan's own feasibility line: where the planned motion needs its centre of pressure
/// against the support the plan gives it (`needed_cop_*` of the report).
fn demand(r: &Value) -> String {
    let frames = r["needed_cop_outside_frames"].as_u64().unwrap_or(0);
    let worst = r["needed_cop_max_outside_m"].as_f64();
    let at = |k: &str| r[k].as_f64().map(|t| format!("{t:.3} s")).unwrap_or_else(|| "-".into());
    match worst {
        Some(w) if frames == 0 => {
            format!("  the planned motion's centre of pressure stays inside its support (by {:.4} m or more)\n", -w)
        }
        _ if frames == 0 => String::new(),
        _ => format!(
            "  the planned motion needs its centre of pressure outside its support in {frames} frames{}: first at {}, worst {} m outside at {}\n",
            match r["needed_cop_pull_frames"].as_u64().unwrap_or(0) {
                0 => String::new(),
                p => format!(" ({p} of them a pull on the ground)"),
            },
            at("needed_cop_first_outside_s"),
            worst.map(|w| format!("{w:.4}")).unwrap_or_else(|| "-".into()),
            at("needed_cop_worst_s"),
        ),
    }
}

/// The plan's largest free moment: the moment about the vertical its motion needs from the
/// ground, which only the soles' friction gives (`needed_free_moment_*`; empty in a report
/// without it).
fn free_moment(r: &Value) -> String {
    match (r["needed_free_moment_max_nm"].as_f64(), r["needed_free_moment_max_bw_h"].as_f64()) {
        (Some(m), Some(rel)) => format!(
            "  the planned motion needs a moment about the vertical (from the soles' friction alone) of up to {m:.1} N m ({:.2} % of weight × height) at {}\n",
            100.0 * rel,
            r["needed_free_moment_worst_s"].as_f64().map(|t| format!("{t:.3} s")).unwrap_or_else(|| "-".into()),
        ),
        _ => String::new(),
    }
}

/// What `cmd` printed and how it ended, the child ending with this process whatever ends it:
/// the kernel kills it when this process dies (its parent-death signal), and a Ctrl-C or SIGTERM,
/// counted from the first child on, makes this process kill it and return
/// [`SimError::Interrupted`] (so that the scratch directory and the installation's lock are
/// removed on the way out). Before, an `iziman sim` ended by a signal left its replay running.
fn output_of(cmd: &mut Command, what: &str) -> Result<std::process::Output, SimError> {
    use std::io::Read;
    use std::os::unix::process::CommandExt;
    use std::process::Stdio;
    let parent = std::process::id();
    // SAFETY: between fork and exec, only die_with_parent's async-signal-safe calls.
    unsafe {
        cmd.pre_exec(move || {
            signals::die_with_parent(parent);
            Ok(())
        });
    }
    signals::install();
    if signals::interrupted() {
        return Err(SimError::Interrupted);
    }
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| SimError::Engine(format!("cannot run {what}: {e}")))?;
    // Read both pipes to their end on threads of their own, so that neither fills while the
    // child is waited for.
    fn drain(r: Option<impl Read + Send + 'static>) -> std::thread::JoinHandle<Vec<u8>> {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut r) = r {
                let _ = r.read_to_end(&mut bytes);
            }
            bytes
        })
    }
    let (stdout, stderr) = (drain(child.stdout.take()), drain(child.stderr.take()));
    let status = loop {
        if signals::interrupted() {
            let _ = child.kill();
            let _ = child.wait();
            return Err(SimError::Interrupted);
        }
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => return Err(SimError::Engine(format!("cannot wait for {what}: {e}"))),
        }
    };
    let bytes = |h: std::thread::JoinHandle<Vec<u8>>| h.join().unwrap_or_default();
    Ok(std::process::Output { status, stdout: bytes(stdout), stderr: bytes(stderr) })
}

/// A scratch directory for one replay, removed when dropped.
struct WorkDir(PathBuf);

/// The scratch directories' names: `iziman-sim-<pid>-<nanoseconds>` in the temporary directory.
const WORK_PREFIX: &str = "iziman-sim-";

impl WorkDir {
    fn new() -> Result<Self, SimError> {
        sweep_dead_work_dirs();
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        let dir = std::env::temp_dir().join(format!("{WORK_PREFIX}{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| SimError::Engine(format!("cannot create {}: {e}", dir.display())))?;
        Ok(Self(dir))
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        // `IZIMAN_SIM_KEEP=1` keeps the model, the plan and the script, to replay them by hand.
        // A kept directory is renamed out of the sweep's pattern (no pid after the prefix), so
        // that the next replay does not take it for a dead one's.
        if std::env::var_os("IZIMAN_SIM_KEEP").is_some() {
            let name = self.0.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_prefix(WORK_PREFIX));
            let kept = self.0.with_file_name(format!("{WORK_PREFIX}kept-{}", name.unwrap_or("replay")));
            let kept = if std::fs::rename(&self.0, &kept).is_ok() { kept } else { self.0.clone() };
            eprintln!("kept {}", kept.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Removes the scratch directories of replays whose process is gone (killed outright: nothing
/// ran its clean-up), and returns how many.
fn sweep_dead_work_dirs() -> usize {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let pid = name.to_str().and_then(|n| n.strip_prefix(WORK_PREFIX)).and_then(|r| r.split('-').next());
        let Some(pid) = pid.and_then(|p| p.parse::<i32>().ok()) else { continue };
        if crate::rundir::process_gone(pid)
            && e.file_type().is_ok_and(|t| t.is_dir())
            && std::fs::remove_dir_all(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// Where MuJoCo's virtual environment lives.
pub fn engine_dir() -> PathBuf {
    let base = std::env::var_os("IZIMAN_CACHE_DIR")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("XDG_CACHE_HOME").map(|d| PathBuf::from(d).join("iziman")))
        .or_else(|| std::env::var_os("HOME").map(|d| PathBuf::from(d).join(".cache/iziman")))
        .unwrap_or_else(|| std::env::temp_dir().join("iziman-cache"));
    base.join(format!("mujoco-{MUJOCO_VERSION}"))
}

/// The Python of MuJoCo's virtual environment, installed from PyPI on first use. Concurrent
/// callers wait for one installation (a lock directory beside it).
pub fn engine() -> Result<PathBuf, SimError> {
    let venv = engine_dir();
    let python = venv.join("bin/python");
    let ready = venv.join(".ready");
    if ready.exists() {
        return Ok(python);
    }
    let parent = venv.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .map_err(|e| SimError::Engine(format!("cannot create {}: {e}", parent.display())))?;
    let lock = venv.with_extension("lock");
    let start = Instant::now();
    loop {
        match std::fs::create_dir(&lock) {
            Ok(()) => break,
            Err(_) if ready.exists() => return Ok(python),
            Err(_) => {
                // Another process is installing; a lock older than 15 minutes is stale.
                let stale = std::fs::metadata(&lock)
                    .and_then(|m| m.modified())
                    .map(|t| t.elapsed().unwrap_or_default() > Duration::from_secs(900))
                    .unwrap_or(false);
                if stale || start.elapsed() > Duration::from_secs(900) {
                    let _ = std::fs::remove_dir(&lock);
                }
                std::thread::sleep(Duration::from_millis(200));
            }
        }
    }
    let result = install(&venv, &ready);
    let _ = std::fs::remove_dir(&lock);
    result.map(|_| python)
}

fn install(venv: &Path, ready: &Path) -> Result<(), SimError> {
    if ready.exists() {
        return Ok(());
    }
    eprintln!("installing MuJoCo {MUJOCO_VERSION} from PyPI into {} (first use)", venv.display());
    let python = std::env::var_os("IZIMAN_PYTHON").unwrap_or_else(|| "python3".into());
    let run = |cmd: &mut Command, what: &str| -> Result<(), SimError> {
        let out = output_of(cmd, what)?;
        if out.status.success() {
            Ok(())
        } else {
            Err(SimError::Engine(format!("{what} failed: {}", String::from_utf8_lossy(&out.stderr).trim())))
        }
    };
    run(Command::new(&python).args(["-m", "venv", "--clear"]).arg(venv), "python3 -m venv")?;
    let pip = venv.join("bin/pip");
    let package = format!("mujoco=={MUJOCO_VERSION}");
    run(
        Command::new(&pip).args(["install", "--disable-pip-version-check", "-q", &package, "numpy"]),
        "pip install mujoco",
    )?;
    run(Command::new(venv.join("bin/python")).args(["-c", "import mujoco, numpy"]), "import mujoco")?;
    std::fs::write(ready, format!("mujoco {MUJOCO_VERSION}\n"))
        .map_err(|e| SimError::Engine(format!("cannot write {}: {e}", ready.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_says_where_the_planned_motion_needs_more_than_its_support() {
        let inside = json!({"needed_cop_outside_frames": 0, "needed_cop_max_outside_m": -0.0192});
        assert_eq!(
            demand(&inside),
            "  the planned motion's centre of pressure stays inside its support (by 0.0192 m or more)\n"
        );
        let outside = json!({
            "needed_cop_outside_frames": 12, "needed_cop_pull_frames": 1, "needed_cop_max_outside_m": 0.25,
            "needed_cop_first_outside_s": 0.5, "needed_cop_worst_s": 1.25,
        });
        assert_eq!(
            demand(&outside),
            "  the planned motion needs its centre of pressure outside its support in 12 frames (1 of them a pull on the ground): first at 0.500 s, worst 0.2500 m outside at 1.250 s\n"
        );
        // Every timestep a pull: no centre of pressure at all, still reported.
        let pulls = json!({"needed_cop_outside_frames": 3, "needed_cop_pull_frames": 3, "needed_cop_max_outside_m": null, "needed_cop_first_outside_s": 0.1});
        assert!(demand(&pulls).contains("3 frames (3 of them a pull") && demand(&pulls).contains("worst - m"));
        // A report without the measure (an older replay) prints nothing for it.
        assert_eq!(demand(&json!({})), "");
    }

    #[test]
    fn upright_is_not_enough_for_invariant_12_the_loaded_feet_must_hold() {
        let held = json!({"upright": true, "fall_time_s": null, "max_slip_foot_lengths": 0.0062});
        let sliding = json!({"upright": true, "fall_time_s": null, "max_slip_foot_lengths": 0.09});
        let fell = json!({"upright": false, "fall_time_s": 4.2, "planned_s": 7.9, "max_slip_foot_lengths": 0.001});
        assert!(holds_invariant_12(&held));
        assert!(!holds_invariant_12(&sliding) && !holds_invariant_12(&fell));
        // At the limit itself the invariant fails (less than 1 %), and a report without the
        // measure does not pass.
        assert!(!holds_invariant_12(&json!({"upright": true, "max_slip_foot_lengths": SLIP_LIMIT})));
        assert!(!holds_invariant_12(&json!({"upright": true})));
        let line = |r: &Value| render(Path::new("d"), r).lines().next().unwrap().to_string();
        assert!(line(&held).starts_with("d: upright, its loaded feet held (GAIT.md invariant 12 holds)"));
        assert!(
            line(&sliding).starts_with(
                "d: upright, but its loaded feet slip 9.0 % of a foot length (GAIT.md invariant 12 allows 1 %)"
            ),
            "{}",
            line(&sliding)
        );
        assert!(line(&fell).starts_with("d: FELL at 4.200 s of 7.900 s"));
        // Where the worst slip was, when the replay says.
        let at = json!({"upright": true, "max_slip_foot_lengths": 0.02, "max_slip_m": 0.0053,
            "max_slip_at": {"t_s": 3.398, "leg": "right", "corner": "heel inner", "load_share": 0.802}});
        assert!(
            render(Path::new("d"), &at).contains(
                "slip 0.0053 m (0.0200 foot lengths) while loaded (the right heel inner corner at 3.398 s, its foot carrying 80 % of the weight); touchdown"
            ),
            "{}",
            render(Path::new("d"), &at)
        );
        assert!(!render(Path::new("d"), &held).contains("corner"));
        // The free moment the plan needs, when the replay says.
        let turn = json!({"needed_free_moment_max_nm": 63.14, "needed_free_moment_max_bw_h": 0.00525, "needed_free_moment_worst_s": 2.16});
        assert_eq!(
            free_moment(&turn),
            "  the planned motion needs a moment about the vertical (from the soles' friction alone) of up to 63.1 N m (0.53 % of weight × height) at 2.160 s\n"
        );
        assert_eq!(free_moment(&held), "");
    }
}
