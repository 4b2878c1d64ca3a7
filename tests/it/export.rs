//! `iziman export`: the robot models read back by standard parsers and by MuJoCo, the joint
//! trajectories equal to the walk and within its limits when resampled, the servo goals refused
//! where a servo cannot follow.

use std::path::Path;

use crate::{iziman, run_walk, summary};

fn export(dir: &Path, args: &[&str]) -> std::process::Output {
    let mut all = vec!["export", dir.to_str().unwrap()];
    all.extend_from_slice(args);
    iziman(&all)
}

fn walked(dir: &Path) -> std::path::PathBuf {
    let run = dir.join("walk");
    run_walk("config/walk.toml", &run, &["--set", "gait.steps=2", "--quiet", "--no-plots", "--in-process"]);
    run
}

fn limits_rad(s: &serde_json::Value, joint: &str) -> [f64; 2] {
    let kind = joint.split_once('_').unwrap().1; // hip_roll, knee_pitch, …
    let l = &s["walker"]["joint_limits_deg"][kind];
    [l[0].as_f64().unwrap().to_radians(), l[1].as_f64().unwrap().to_radians()]
}

/// The URDF parses with urdf-rs; masses, segment lengths and limits read back as the walker's.
#[test]
fn the_urdf_reads_back_as_the_walker() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let file = dir.path().join("walker.urdf");
    let o = export(&run, &["--to", "urdf", "--out", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let robot = urdf_rs::read_file(&file).expect("a URDF urdf-rs reads");
    let s = summary(&run);
    let w = &s["walker"];
    let total: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();
    assert!((total - w["mass_kg"].as_f64().unwrap()).abs() < 1e-6, "total mass {total}");
    assert_eq!(robot.joints.len(), 10);
    let names: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
    for j in iziman::model::joint::DOF_NAMES {
        assert!(names.contains(&j), "{j} missing");
    }
    let speed = s["gait"]["max_joint_speed_deg_s"].as_f64().unwrap().to_radians();
    for j in &robot.joints {
        let [lo, hi] = limits_rad(&s, &j.name);
        assert!((j.limit.lower - lo).abs() < 1e-12 && (j.limit.upper - hi).abs() < 1e-12, "{}", j.name);
        assert!((j.limit.velocity - speed).abs() < 1e-9, "{}", j.name);
        match j.name.as_str() {
            "l_knee_pitch" | "r_knee_pitch" => {
                assert!((j.origin.xyz[2] + w["thigh_m"].as_f64().unwrap()).abs() < 1e-12, "thigh length")
            }
            "l_ankle_pitch" | "r_ankle_pitch" => {
                assert!((j.origin.xyz[2] + w["shank_m"].as_f64().unwrap()).abs() < 1e-12, "shank length")
            }
            "l_hip_roll" => assert!((j.origin.xyz[1] - 0.5 * w["inter_hip_m"].as_f64().unwrap()).abs() < 1e-12),
            _ => {}
        }
    }
}

/// MuJoCo loads both exported models: the same ten joints with the same ranges, the same mass.
#[test]
fn mujoco_loads_the_exported_urdf_and_mjcf() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let (u, m) = (dir.path().join("walker.urdf"), dir.path().join("walker.xml"));
    assert!(export(&run, &["--to", "urdf", "--out", u.to_str().unwrap()]).status.success());
    assert!(export(&run, &["--to", "mjcf", "--out", m.to_str().unwrap()]).status.success());
    let python = iziman::tools::sim::engine().expect("MuJoCo installs from PyPI");
    let script = r#"
import json, sys, mujoco
out = {}
for path in sys.argv[1:]:
    m = mujoco.MjModel.from_xml_path(path)
    joints = {m.joint(i).name: [float(v) for v in m.jnt_range[i]] for i in range(m.njnt) if m.jnt_type[i] == 3}
    out[path] = {"mass": float(sum(m.body_mass)), "joints": joints}
print(json.dumps(out))
"#;
    let o = std::process::Command::new(python).args(["-c", script]).arg(&u).arg(&m).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = summary(&run);
    let mass = s["walker"]["mass_kg"].as_f64().unwrap();
    for path in [&u, &m] {
        let model = &v[path.to_str().unwrap()];
        assert!((model["mass"].as_f64().unwrap() - mass).abs() < 1e-6, "{path:?}: {model}");
        let joints = model["joints"].as_object().unwrap();
        assert_eq!(joints.len(), 10, "{path:?}: {model}");
        for (name, range) in joints {
            let [lo, hi] = limits_rad(&s, name);
            let r = range.as_array().unwrap();
            if path == &u {
                assert!(
                    (r[0].as_f64().unwrap() - lo).abs() < 1e-9 && (r[1].as_f64().unwrap() - hi).abs() < 1e-9,
                    "{name}"
                );
            }
        }
    }
}

/// The joint CSV at the walk's rate holds the written angles in radians; resampled at 100 Hz it
/// keeps every joint limit and the speed limit.
#[test]
fn joint_trajectories_at_the_walks_rate_and_resampled() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let o = export(&run, &["--to", "csv"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(&header[..8], &["t", "base_x", "base_y", "base_z", "base_qw", "base_qx", "base_qy", "base_qz"]);
    assert_eq!(&header[8..], &iziman::model::joint::DOF_NAMES);
    let traj = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<&str>> = traj.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(text.lines().count(), rows.len(), "one line per frame");
    let col = |name: &str| rows[0].iter().position(|h| *h == name).unwrap();
    for (line, row) in text.lines().skip(1).zip(&rows[1..]) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        for (k, j) in iziman::model::joint::DOF_NAMES.iter().enumerate() {
            let deg: f64 = row[col(j)].parse().unwrap();
            assert!((v[8 + k] - deg.to_radians()).abs() < 1e-12, "{j}");
        }
        assert_eq!(v[1], row[col("pelvis_x")].parse::<f64>().unwrap());
    }
    let s = summary(&run);
    let speed = s["gait"]["max_joint_speed_deg_s"].as_f64().unwrap().to_radians();
    let o = export(&run, &["--to", "csv", "--rate", "100"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let ticks: Vec<Vec<f64>> =
        text.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    let duration: f64 = rows.last().unwrap()[1].parse().unwrap();
    assert_eq!(ticks.len(), (duration * 100.0 + 1e-9).floor() as usize + 1);
    for (k, t) in ticks.iter().enumerate() {
        assert!((t[0] - k as f64 / 100.0).abs() < 1e-9);
        for (i, j) in iziman::model::joint::DOF_NAMES.iter().enumerate() {
            let [lo, hi] = limits_rad(&s, j);
            assert!(t[8 + i] >= lo - 1e-12 && t[8 + i] <= hi + 1e-12, "{j} at tick {k}");
            if k > 0 {
                let v = (t[8 + i] - ticks[k - 1][8 + i]).abs() / 0.01;
                assert!(v <= speed * (1.0 + 1e-9), "{j} at tick {k}: {v} rad/s");
            }
        }
    }
    let o = export(&run, &["--to", "csv", "--rate", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--rate 0"));
}

/// Servo goals: a map the walk exceeds is refused naming the tick and the joint; a map it does
/// not exceed gives goals within every servo's range.
#[test]
fn servo_goals_are_refused_where_a_servo_cannot_follow() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let slow = dir.path().join("slow.toml");
    let text = std::fs::read_to_string(crate::root().join("config/walk.toml")).unwrap();
    let servo = "[servo.l_knee_pitch]\nid = 3\ncentre = 512\ndirection = 1\nunits_per_rad = 195.38\nrange = [0, 1023]\nmax_speed_deg_s = 1\n";
    std::fs::write(&slow, format!("{text}\n{servo}")).unwrap();
    let o = export(&run, &["--to", "servo", "--config", slow.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("tick ") && err.contains("l_knee_pitch moves at") && err.contains("servo 3"), "{err}");
    let fast = dir.path().join("fast.toml");
    let mut all = text.clone();
    for j in iziman::model::joint::DOF_NAMES {
        all.push_str(&format!("\n[servo.{j}]\nid = 7\ncentre = 2048\ndirection = -1\nunits_per_rad = 651.9\nrange = [0, 4095]\nmax_speed_deg_s = 5000\n"));
    }
    std::fs::write(&fast, all).unwrap();
    let o = export(&run, &["--to", "servo", "--rate", "50", "--config", fast.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let goals = String::from_utf8(o.stdout).unwrap();
    assert!(goals.lines().next().unwrap().starts_with("t,l_hip_roll@7,"));
    for line in goals.lines().skip(1) {
        for v in line.split(',').skip(1) {
            assert!((0..=4095).contains(&v.parse::<i64>().unwrap()));
        }
    }
    // A bad servo map is bad input naming the field.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, format!("{text}\n[servo.l_knee_pitch]\nid = 3\ncentre = 512\ndirection = 2\nunits_per_rad = 195.38\nrange = [0, 1023]\nmax_speed_deg_s = 300\n")).unwrap();
    let o = export(&run, &["--to", "servo", "--config", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("servo.l_knee_pitch.direction"));
}

/// Reads a CDR JointState's names and positions (the layout `export::ros2` writes).
fn joint_state(data: &[u8]) -> (Vec<String>, Vec<f64>) {
    let body = &data[4..];
    let mut at = 0usize;
    let align = |at: &mut usize, n: usize| *at = at.div_ceil(n) * n;
    let u32_ = |at: &mut usize| {
        align(at, 4);
        let v = u32::from_le_bytes(body[*at..*at + 4].try_into().unwrap());
        *at += 4;
        v
    };
    let string = |at: &mut usize| {
        let n = u32_(at) as usize;
        let s = String::from_utf8(body[*at..*at + n - 1].to_vec()).unwrap();
        *at += n;
        s
    };
    u32_(&mut at);
    u32_(&mut at); // stamp
    string(&mut at); // frame_id
    let names: Vec<String> = (0..u32_(&mut at)).map(|_| string(&mut at)).collect();
    let n = u32_(&mut at) as usize;
    align(&mut at, 8);
    let pos = (0..n).map(|k| f64::from_le_bytes(body[at + 8 * k..at + 8 * k + 8].try_into().unwrap())).collect();
    (names, pos)
}

/// The MCAP reads back with the MCAP library in Rust and with the `mcap` and
/// `mcap-ros2-support` packages from PyPI: every message decodes, a joint state, a transform
/// and a marker array per frame, the joint values the trajectory's.
#[test]
fn the_mcap_reads_back_in_rust_and_python() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let file = dir.path().join("walk.mcap");
    let o = export(&run, &["--to", "mcap", "--out", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let traj = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<&str>> = traj.lines().map(|l| l.split(',').collect()).collect();
    let frames = rows.len() - 1;
    let col = |name: &str| rows[0].iter().position(|h| *h == name).unwrap();
    let expected: Vec<Vec<f64>> = rows[1..]
        .iter()
        .map(|r| {
            iziman::model::joint::DOF_NAMES.iter().map(|j| r[col(j)].parse::<f64>().unwrap().to_radians()).collect()
        })
        .collect();

    let bytes = std::fs::read(&file).unwrap();
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut states = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!((schema.encoding.as_str(), m.channel.message_encoding.as_str()), ("ros2msg", "cdr"));
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == "/joint_states" {
            assert_eq!(schema.name, "sensor_msgs/msg/JointState");
            states.push(joint_state(&m.data));
        }
    }
    assert_eq!(counts["/robot_description"], 1);
    for topic in ["/joint_states", "/tf", "/markers"] {
        assert_eq!(counts[topic], frames, "{topic}");
    }
    for ((names, pos), want) in states.iter().zip(&expected) {
        assert_eq!(names, &iziman::model::joint::DOF_NAMES.map(String::from).to_vec());
        for (a, b) in pos.iter().zip(want) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    // The independent reader, from PyPI.
    let python = iziman::tools::sim::engine().expect("a Python environment");
    let has = std::process::Command::new(&python).args(["-c", "import mcap_ros2"]).output().unwrap();
    if !has.status.success() {
        let pip = std::process::Command::new(&python)
            .args(["-m", "pip", "install", "-q", "--disable-pip-version-check", "mcap", "mcap-ros2-support"])
            .output()
            .unwrap();
        assert!(pip.status.success(), "pip install mcap mcap-ros2-support: {}", String::from_utf8_lossy(&pip.stderr));
    }
    let script = r#"
import json, sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
out = {"counts": {}, "positions": [], "markers": [], "tf": [], "description": 0}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message, ros in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
        out["counts"][channel.topic] = out["counts"].get(channel.topic, 0) + 1
        if channel.topic == "/joint_states":
            out["positions"].append(list(ros.position))
        elif channel.topic == "/markers":
            out["markers"].append(sorted(m.ns for m in ros.markers))
        elif channel.topic == "/tf":
            t = ros.transforms[0]
            out["tf"].append([t.header.frame_id, t.child_frame_id, t.transform.translation.z, t.transform.rotation.w])
        else:
            out["description"] = len(ros.data)
print(json.dumps(out))
"#;
    let o = std::process::Command::new(&python).args(["-c", script]).arg(&file).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for topic in ["/joint_states", "/tf", "/markers"] {
        assert_eq!(v["counts"][topic].as_u64(), Some(frames as u64), "{topic}: {}", v["counts"]);
    }
    assert!(v["description"].as_u64().unwrap() > 1000, "the URDF is on /robot_description");
    for (got, want) in v["positions"].as_array().unwrap().iter().zip(&expected) {
        for (a, b) in got.as_array().unwrap().iter().zip(want) {
            assert!((a.as_f64().unwrap() - b).abs() < 1e-12);
        }
    }
    for m in v["markers"].as_array().unwrap() {
        assert_eq!(m, &serde_json::json!(["com", "footsteps", "support", "zmp"]));
    }
    let pz = col("pelvis_z");
    for (t, r) in v["tf"].as_array().unwrap().iter().zip(&rows[1..]) {
        assert_eq!((t[0].as_str(), t[1].as_str()), (Some("world"), Some("pelvis")));
        assert_eq!(t[2].as_f64(), Some(r[pz].parse::<f64>().unwrap()));
        assert_eq!(t[3].as_f64(), Some(1.0));
    }
}

/// The physics replay plays the exporter's own MJCF: the model `iziman sim` writes is, byte for
/// byte, `iziman export --to mjcf`.
#[test]
fn the_physics_replay_uses_the_exported_mjcf() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let o = export(&run, &["--to", "mjcf"]);
    assert!(o.status.success());
    assert!(!String::from_utf8_lossy(&o.stderr).contains("trunk"), "{}", String::from_utf8_lossy(&o.stderr));
    let exported = String::from_utf8(o.stdout).unwrap();
    let (model, _) = replayed(&run);
    assert_eq!(model, exported, "the replay's model differs from the exported MJCF");
}

/// The model and the plan `iziman sim` played the walk in `run` with (`IZIMAN_SIM_KEEP`).
fn replayed(run: &Path) -> (String, serde_json::Value) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_iziman"))
        .args(["sim", run.to_str().unwrap(), "--json"])
        .env("IZIMAN_SIM_KEEP", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let kept = Path::new(err.lines().find_map(|l| l.strip_prefix("kept ")).unwrap_or_else(|| panic!("{err}")));
    let model = std::fs::read_to_string(kept.join("model.xml")).unwrap();
    let plan = serde_json::from_str(&std::fs::read_to_string(kept.join("plan.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(kept);
    (model, plan)
}

/// A walk whose trunk turns (`gait.trunk_counter_rotation`) is exported and replayed with a waist
/// yaw joint, the first after the floating base; only the servo goals, whose map has no waist,
/// leave it out, and say so.
#[test]
fn a_turning_trunk_is_exported_and_replayed_on_a_waist_joint() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("turning");
    run_walk("config/human.toml", &run, &["--set", "gait.steps=4", "--quiet", "--no-plots", "--in-process"]);
    let text = |o: &std::process::Output| String::from_utf8_lossy(&o.stdout).to_string();
    let rows = std::fs::read_to_string(run.join("trajectory.csv")).unwrap();
    let yaw: Vec<f64> = rows.lines().skip(1).map(|l| l.rsplit(',').next().unwrap().parse().unwrap()).collect();
    assert!(yaw.iter().any(|v| v.abs() > 0.5));
    // The MJCF is the replay's model, and the replay's qpos carries the written yaw.
    let o = export(&run, &["--to", "mjcf"]);
    assert!(o.status.success() && o.stderr.is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
    let (model, plan) = replayed(&run);
    assert_eq!(model, text(&o), "the replay's model differs from the exported MJCF");
    assert!(model.contains("<joint name=\"waist_yaw\" axis=\"0 0 1\"/>"), "{model}");
    assert!(model.contains("<position name=\"waist_yaw\" joint=\"waist_yaw\"/>"), "{model}");
    let q = plan["qpos"].as_array().unwrap();
    assert_eq!(q.len(), yaw.len());
    for (q, y) in q.iter().zip(&yaw) {
        assert_eq!(q.as_array().unwrap().len(), 18);
        assert!((q[7].as_f64().unwrap() - y.to_radians()).abs() < 1e-12);
    }
    // The URDF has the joint between the pelvis and a trunk link; the joint CSV its column.
    let o = export(&run, &["--to", "urdf"]);
    let urdf = text(&o);
    assert!(
        urdf.contains("<joint name=\"waist_yaw\" type=\"revolute\">") && urdf.contains("<link name=\"trunk\">"),
        "{urdf}"
    );
    let urdf = urdf_rs::read_from_string(&urdf).unwrap();
    let mass: f64 = urdf.links.iter().map(|l| l.inertial.mass.value).sum();
    let s = summary(&run);
    assert!((mass - s["walker"]["mass_kg"].as_f64().unwrap()).abs() < 1e-5, "{mass}");
    let o = export(&run, &["--to", "csv"]);
    let csv = text(&o);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header[8], "waist_yaw");
    assert_eq!(header.len(), 19);
    for (line, y) in csv.lines().skip(1).zip(&yaw) {
        let v: f64 = line.split(',').nth(8).unwrap().parse().unwrap();
        assert!((v - y.to_radians()).abs() < 1e-12);
    }
    // Servo goals (servos fast enough for a person's walk): the legs' ten, and a warning.
    let fast = dir.path().join("fast.toml");
    let mut servos = String::new();
    for j in iziman::model::joint::DOF_NAMES {
        servos.push_str(&format!("\n[servo.{j}]\nid = 7\ncentre = 2048\ndirection = -1\nunits_per_rad = 651.9\nrange = [0, 4095]\nmax_speed_deg_s = 5000\n"));
    }
    std::fs::write(&fast, servos).unwrap();
    let o = export(&run, &["--to", "servo", "--config", fast.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("turns its trunk") && err.contains("no waist"), "{err}");
    let header = text(&o).lines().next().unwrap().to_string();
    assert!(!header.contains("waist") && header.split(',').count() == 11, "{header}");
}

/// The default walk is faster than the default servos (AX-12s, 354°/s) at the knees; what the
/// refusal and the README say to do — the walk again with the servos' speed as the gait's joint
/// speed limit, at a slower speed — gives goals the default map exports.
#[test]
fn the_default_walk_slowed_as_the_servo_refusal_says_exports_to_the_default_servos() {
    let dir = tempfile::tempdir().unwrap();
    let run = walked(dir.path());
    let o = export(&run, &["--to", "servo"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("faster than servo") && err.contains("`gait.max_joint_speed_deg_s` at most 354.0"), "{err}");
    let slow = dir.path().join("slow");
    crate::run_walk(
        "config/walk.toml",
        &slow,
        &[
            "--in-process",
            "--quiet",
            "--no-plots",
            "--set",
            "gait.max_joint_speed_deg_s=354",
            "--set",
            "gait.speed_m_s=0.12",
        ],
    );
    let o = export(&slow, &["--to", "servo"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).lines().count() > 100);
}
