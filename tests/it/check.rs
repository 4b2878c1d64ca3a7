//! `iziman check` trusts nothing: a run it passes, once tampered with, fails with the right
//! invariant named.

use std::path::Path;

use crate::{iziman, run_walk};

fn tamper(dir: &Path, row: usize, column: &str, f: impl Fn(f64) -> f64) {
    let path = dir.join("trajectory.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let col = lines[0].split(',').position(|c| c == column).unwrap();
    let mut cells: Vec<String> = lines[row].split(',').map(String::from).collect();
    cells[col] = format!("{}", f(cells[col].parse::<f64>().unwrap()));
    lines[row] = cells.join(",");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
}

fn findings(dir: &Path) -> (i32, Vec<u64>) {
    let o = iziman(&["check", dir.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let inv = v.as_array().unwrap().iter().map(|f| f["invariant"].as_u64().unwrap()).collect();
    (o.status.code().unwrap(), inv)
}

#[test]
fn tampering_is_caught_invariant_by_invariant() {
    let base = tempfile::tempdir().unwrap();
    let clean = base.path().join("clean");
    run_walk("config/walk.toml", &clean, &[]);
    assert_eq!(findings(&clean), (0, vec![]));
    type Edit = fn(f64) -> f64;
    let cases: [(&str, usize, Edit, u64); 9] = [
        ("l_knee_x", 50, |v| v + 0.001, 2),   // a segment length
        ("com_x", 60, |v| v + 0.001, 1),      // the written COM
        ("r_knee_pitch", 70, |_| 150.0, 3),   // a joint limit
        ("l_toe_z", 80, |v| v - 0.01, 4),     // below the ground
        ("margin", 90, |v| v + 0.001, 1),     // the written margin
        ("l_hip_roll", 100, |v| v + 7.0, 5),  // a jump faster than max_joint_speed
        ("t", 10, |v| v + 1.0, 6),            // time is frame · dt
        ("zmp_y", 40, |v| v + 0.001, 9),      // the written ZMP
        ("zmp_margin", 45, |v| v + 0.001, 9), // the written ZMP margin
    ];
    for (i, (column, row, f, invariant)) in cases.iter().enumerate() {
        let dir = base.path().join(format!("t{i}"));
        std::fs::create_dir(&dir).unwrap();
        for name in ["trajectory.csv", "summary.json"] {
            std::fs::copy(clean.join(name), dir.join(name)).unwrap();
        }
        tamper(&dir, *row, column, f);
        let (code, inv) = findings(&dir);
        assert_eq!(code, 1, "{column}: check passed a tampered run");
        assert!(inv.contains(invariant), "{column}: expected invariant {invariant}, got {inv:?}");
    }
}

#[test]
fn an_unreadable_directory_is_bad_input() {
    let o = iziman(&["check", "/nonexistent/run"]);
    assert_eq!(o.status.code(), Some(2));
}
