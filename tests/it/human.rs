//! The imitation term (issue 12): the feet roll over heel and toe, the checker knows the contact
//! is then an edge, the walk is the same in every process layout, it follows the normative hip,
//! knee and ankle curves, and at weight 0 it is the plain gait.

use std::path::Path;

use crate::{iziman, run_walk, summary};

const CONFIG: &str = "config/human.toml";

fn rows(dir: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    text.lines().skip(1).map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect()
}

fn column(dir: &Path, name: &str) -> usize {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    text.lines().next().unwrap().split(',').position(|c| c == name).unwrap()
}

#[test]
fn the_imitation_gait_rolls_over_heel_and_toe_and_follows_the_normative_curves() {
    let base = tempfile::tempdir().unwrap();
    let (one, many) = (base.path().join("one"), base.path().join("many"));
    run_walk(CONFIG, &one, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    run_walk(CONFIG, &many, &["--quiet", "--no-plots", "--trace", "off"]);
    let a = std::fs::read(one.join("trajectory.csv")).unwrap();
    assert_eq!(a, std::fs::read(many.join("trajectory.csv")).unwrap(), "one process and many differ");
    assert_eq!(summary(&one)["foot_roll"], true);

    // Every invariant, with the contact of a rolling sole its heel or toe edge.
    let o = iziman(&["check", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));

    // Supporting soles on their heel (after a heel strike) and on their toe (before toe-off).
    let r = rows(&one);
    let support = column(&one, "support");
    let text = std::fs::read_to_string(one.join("trajectory.csv")).unwrap();
    let supports: Vec<String> = text.lines().skip(1).map(|l| l.split(',').nth(support).unwrap().to_string()).collect();
    let (mut heel_only, mut toe_only) = (0, 0);
    for (row, s) in r.iter().zip(&supports) {
        if s != "both" {
            continue;
        }
        for side in ["l", "r"] {
            let (h, t) = (row[column(&one, &format!("{side}_heel_z"))], row[column(&one, &format!("{side}_toe_z"))]);
            if h.abs() <= 1e-6 && t > 0.01 {
                heel_only += 1;
            }
            if t.abs() <= 1e-6 && h > 0.01 {
                toe_only += 1;
            }
        }
    }
    assert!(heel_only >= 8 && toe_only >= 8, "heel strikes {heel_only}, toe-offs {toe_only}");

    // A sole end lifting off or landing (within 1 mm of the ground in one of two consecutive
    // frames, above it in the other) does not scuff sideways: across the walk it moves at most
    // 1 mm between them (measured 0.42 mm; placing a swinging foot by its ankle moved a lifting
    // toe 7.9 mm in one frame, docs/ALGORITHM.md item 21).
    let ends = ["l_heel", "l_toe", "r_heel", "r_toe"]
        .map(|end| (end, column(&one, &format!("{end}_y")), column(&one, &format!("{end}_z"))));
    let mut scuff = (0.0f64, 0, "");
    for (k, pair) in r.windows(2).enumerate() {
        for (end, y, z) in ends {
            let (low, high) = (pair[0][z].min(pair[1][z]), pair[0][z].max(pair[1][z]));
            if low < 1e-3 && high > 1e-6 && (pair[1][y] - pair[0][y]).abs() > scuff.0 {
                scuff = ((pair[1][y] - pair[0][y]).abs(), k + 1, end);
            }
        }
    }
    assert!(scuff.0 < 1e-3, "{} moved {:.2} mm sideways into frame {}", scuff.2, 1e3 * scuff.0, scuff.1);

    // The same trajectory claimed flat-footed breaks invariant 4.
    let flat = base.path().join("flat");
    std::fs::create_dir(&flat).unwrap();
    std::fs::copy(one.join("trajectory.csv"), flat.join("trajectory.csv")).unwrap();
    let mut s = summary(&one);
    s["foot_roll"] = serde_json::Value::Bool(false);
    std::fs::write(flat.join("summary.json"), s.to_string()).unwrap();
    let o = iziman(&["check", flat.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success() && out.contains("invariant 4") && out.contains("not on the ground"), "{out}");

    // Against the built-in normative data, what issue 12 asks: hip and knee r at least 0.8, the
    // ankle's at least 0.6, every range of motion within 25 % of the reference (measured: hip
    // 0.97, knee 0.91, ankle 0.63, the ranges +19 %, −1 % and −14 %; docs/HUMAN.md), the knee
    // flexing past 50° in swing (73°), at human walking speed (0.805 m/s).
    let o = iziman(&["compare", one.to_str().unwrap(), "--reference", "builtin", "--json"]);
    assert!(o.status.success());
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let like = &c[0]["likeness"];
    assert!(like["gait"]["speed_m_s"].as_f64().unwrap() >= 0.8, "{like}");
    for leg in like["legs"].as_array().unwrap() {
        for j in leg["joints"].as_array().unwrap() {
            let (name, r) = (j["joint"].as_str().unwrap(), j["r"].as_f64().unwrap());
            let rom = j["rom_deg"].as_f64().unwrap() / j["reference_rom_deg"].as_f64().unwrap();
            let least = if name == "ankle_pitch" { 0.6 } else { 0.8 };
            assert!(r >= least && (0.75..=1.25).contains(&rom), "{name}: r {r}, ROM ratio {rom}");
        }
    }
    let knee = column(&one, "l_knee_pitch");
    let peak = r.iter().zip(&supports).filter(|(_, s)| *s == "right").map(|(row, _)| row[knee]).fold(0.0, f64::max);
    assert!(peak >= 50.0, "left knee peaks at {peak}° in swing");
}

#[test]
fn imitation_weight_zero_is_the_plain_gait_and_out_of_range_is_refused() {
    let base = tempfile::tempdir().unwrap();
    let (plain, zero) = (base.path().join("plain"), base.path().join("zero"));
    let quiet = ["--in-process", "--quiet", "--no-plots", "--trace", "off"];
    run_walk("config/human-plain.toml", &plain, &quiet);
    let mut args = quiet.to_vec();
    args.extend(["--set", "gait.imitation=0"]);
    run_walk("config/human-plain.toml", &zero, &args);
    assert_eq!(
        std::fs::read(plain.join("trajectory.csv")).unwrap(),
        std::fs::read(zero.join("trajectory.csv")).unwrap()
    );
    assert_eq!(summary(&zero)["foot_roll"], false);
    // The push-off belongs to rolling feet: at weight 0 it changes nothing.
    let pushed = base.path().join("pushed");
    args.extend(["--set", "gait.toe_off_share=0.9", "--set", "gait.steepest_in_swing=0.15"]);
    run_walk("config/human-plain.toml", &pushed, &args);
    assert_eq!(
        std::fs::read(plain.join("trajectory.csv")).unwrap(),
        std::fs::read(pushed.join("trajectory.csv")).unwrap()
    );
    // (At weight 0 the imitation walk's plan rolls no foot: `plan::roll_tests`.)
    let o = iziman(&["check", zero.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));

    let bad = base.path().join("bad");
    let o = iziman(&["run", CONFIG, "--out", bad.to_str().unwrap(), "--set", "gait.imitation=1.5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("gait.imitation") && err.contains("1.5"), "{err}");
    assert!(!bad.join("trajectory.csv").exists());
    for (key, value) in [("gait.toe_off_share", "0.05"), ("gait.steepest_in_swing", "0.6")] {
        let o = iziman(&["run", CONFIG, "--out", bad.to_str().unwrap(), "--set", &format!("{key}={value}")]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(key) && err.contains(value), "{err}");
        assert!(!bad.exists());
    }
}
