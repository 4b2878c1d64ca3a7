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
    run_walk("config/paper.toml", &clean, &[]);
    assert_eq!(findings(&clean), (0, vec![]));
    type Edit = fn(f64) -> f64;
    let cases: [(&str, usize, Edit, u64); 13] = [
        ("l_knee_x", 50, |v| v + 0.001, 2),       // a segment length
        ("com_x", 60, |v| v + 0.001, 1),          // the written COM
        ("r_knee_pitch", 70, |_| 150.0, 3),       // a joint limit
        ("l_toe_z", 80, |v| v - 0.01, 4),         // below the ground
        ("margin", 90, |v| v + 0.001, 1),         // the written margin
        ("l_hip_roll", 100, |v| v + 7.0, 5),      // a jump faster than max_joint_speed
        ("t", 10, |v| v + 1.0, 6),                // time is frame · dt
        ("zmp_y", 40, |v| v + 0.001, 9),          // the written ZMP
        ("zmp_margin", 45, |v| v + 0.001, 9),     // the written ZMP margin
        ("l_knee_pitch", 30, |v| v + 5.0, 2),     // an angle that disagrees with the points
        ("fitness", 35, |_| f64::NAN, 3),         // NaN where eq. 14 is written
        ("trunk_yaw", 120, |v| v + 7.0, 5),       // the trunk turning faster than max_joint_speed
        ("trunk_yaw", 125, |_| f64::INFINITY, 3), // a trunk yaw that is not a number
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

/// A copy of `clean` in `base/name`, changed by `edit`.
fn variant(base: &Path, clean: &Path, name: &str, edit: impl Fn(&Path)) -> std::path::PathBuf {
    let dir = base.join(name);
    std::fs::create_dir(&dir).unwrap();
    for f in ["trajectory.csv", "summary.json"] {
        std::fs::copy(clean.join(f), dir.join(f)).unwrap();
    }
    edit(&dir);
    dir
}

#[test]
fn the_run_directory_as_a_whole_is_checked() {
    let base = tempfile::tempdir().unwrap();
    let clean = base.path().join("clean");
    run_walk("config/paper.toml", &clean, &["--in-process", "--no-plots", "--trace", "off"]);
    let edit_csv = |d: &Path, f: &dyn Fn(Vec<String>) -> Vec<String>| {
        let text = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
        let lines = f(text.lines().map(String::from).collect());
        std::fs::write(d.join("trajectory.csv"), lines.join("\n") + "\n").unwrap();
    };
    // Every data row of the trajectory, as cells, changed by `f`.
    let edit_rows = |d: &Path, f: &dyn Fn(&mut Vec<String>)| {
        edit_csv(d, &|l| {
            let rows = l[1..].iter().map(|line| {
                let mut c: Vec<String> = line.split(',').map(String::from).collect();
                f(&mut c);
                c.join(",")
            });
            std::iter::once(l[0].clone()).chain(rows).collect()
        })
    };
    type Case<'a> = (&'a str, Box<dyn Fn(&Path) + 'a>, u64);
    let cases: Vec<Case> = vec![
        (
            "dropped last row",
            Box::new(|d: &Path| {
                edit_csv(d, &|mut l| {
                    l.pop();
                    l
                })
            }),
            6,
        ),
        (
            "hip pitch columns swapped",
            Box::new(|d: &Path| {
                let head = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
                let head: Vec<&str> = head.lines().next().unwrap().split(',').collect();
                let col = |name: &str| head.iter().position(|c| *c == name).unwrap();
                let (a, b) = (col("l_hip_pitch"), col("r_hip_pitch"));
                edit_rows(d, &|c| c.swap(a, b))
            }),
            2,
        ),
        (
            "every angle set to 0",
            Box::new(|d: &Path| {
                edit_rows(d, &|c| {
                    for a in &mut c[40..50] {
                        *a = "0".into();
                    }
                })
            }),
            2,
        ),
        (
            "frames edited in the summary",
            Box::new(|d: &Path| {
                let s = std::fs::read_to_string(d.join("summary.json")).unwrap();
                let frames = crate::summary(d)["frames"].as_u64().unwrap();
                std::fs::write(d.join("summary.json"), s.replace(&format!("\"frames\": {frames},"), "\"frames\": 5,"))
                    .unwrap();
            }),
            6,
        ),
        ("incomplete.json present", Box::new(|d: &Path| std::fs::write(d.join("incomplete.json"), "{}").unwrap()), 6),
    ];
    for (i, (what, edit, invariant)) in cases.iter().enumerate() {
        let dir = variant(base.path(), &clean, &format!("v{i}"), edit);
        let (code, inv) = findings(&dir);
        assert_eq!(code, 1, "{what}: check passed it");
        assert!(inv.contains(invariant), "{what}: expected invariant {invariant}, got {inv:?}");
    }
    // A row with one field more than the header is not a trajectory at all.
    let dir = variant(base.path(), &clean, "extra", |d: &Path| {
        edit_csv(d, &|mut l| {
            l[3].push_str(",1");
            l
        })
    });
    assert_eq!(iziman(&["check", dir.to_str().unwrap()]).status.code(), Some(2));
    // NaN and infinities parse as numbers but are none. To `check` one is a broken invariant
    // (3, above); every other reader refuses the file, naming the line and the column (export
    // would otherwise send it to a robot).
    for (what, value) in [("nan", "NaN"), ("inf", "inf"), ("neg_inf", "-inf")] {
        let dir = variant(base.path(), &clean, what, |d: &Path| {
            edit_csv(d, &|mut l| {
                let mut f: Vec<String> = l[5].split(',').map(String::from).collect();
                f[40] = value.into();
                l[5] = f.join(",");
                l
            })
        });
        assert!(findings(&dir).1.contains(&3), "{what}: check did not report invariant 3");
        refused_by_every_reader(&dir, what, &["line 6", "l_hip_pitch", "finite"]);
    }
    // A row left out, or one written twice: to `check` a frame out of sequence (invariant 6);
    // every other reader takes the rows as the walk's frames one after the other, and refuses the
    // file, naming the line (a replay would run the walk faster there, an export send a jump).
    for (what, edit, line, expected) in [
        (
            "missing_row",
            (|mut l: Vec<String>| {
                l.remove(6);
                l
            }) as fn(Vec<String>) -> Vec<String>,
            "line 7:",
            "frame 6, expected 5",
        ),
        (
            "repeated_row",
            |mut l: Vec<String>| {
                let r = l[6].clone();
                l.insert(6, r);
                l
            },
            "line 8:",
            "frame 5, expected 6",
        ),
    ] {
        let dir = variant(base.path(), &clean, what, |d: &Path| edit_csv(d, &edit));
        assert!(findings(&dir).1.contains(&6), "{what}: check did not report invariant 6");
        refused_by_every_reader(&dir, what, &[line, expected]);
    }
}

/// Every tool but `check` that reads the trajectory of `dir` refuses it as bad input (exit 2),
/// its error holding each of `must`.
fn refused_by_every_reader(dir: &Path, what: &str, must: &[&str]) {
    let d = dir.to_str().unwrap();
    for cmd in [
        vec!["export", d, "--to", "mcap", "--out", "/dev/null"],
        vec!["compare", d, "--reference", "builtin"],
        vec!["zmp", d],
        vec!["plot", d],
        vec!["view", d, "--out", "/dev/null"],
        vec!["sim", d],
    ] {
        let o = iziman(&cmd);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what} {cmd:?}: {err}");
        assert!(must.iter().all(|m| err.contains(m)), "{what} {cmd:?}: {err} lacks one of {must:?}");
    }
}

#[test]
fn an_unreadable_directory_is_bad_input() {
    let o = iziman(&["check", "/nonexistent/run"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn the_planned_rule_is_checked_for_timing_smoothness_and_swing() {
    let base = tempfile::tempdir().unwrap();
    let clean = base.path().join("clean");
    run_walk("config/walk.toml", &clean, &["--in-process", "--quiet", "--no-plots", "--trace", "off"]);
    assert_eq!(findings(&clean), (0, vec![]));
    // Each limit of invariants 10 and 11, made stricter than the walk meets, is found broken, and
    // so is a phase duration or speed other than the walk's (8).
    for (field, value, invariant) in [
        ("single_support_s", 0.2264, 8),
        ("double_support_s", 0.0755, 8),
        ("speed_m_s", 0.1988, 8),
        ("max_joint_accel_deg_s2", 100.0, 10),
        ("max_com_accel_m_s2", 1e-6, 10),
        ("clearance_m", 0.05, 11),
        ("max_touchdown_speed_m_s", 1e-9, 11),
    ] {
        let dir = variant(base.path(), &clean, field, |d| {
            let p = d.join("summary.json");
            let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            v["gait"][field] = serde_json::json!(value);
            std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        });
        let (code, inv) = findings(&dir);
        assert_eq!(code, 1, "{field}: check passed");
        assert!(inv.contains(&invariant), "{field}: expected invariant {invariant}, got {inv:?}");
    }
    // A joint that jumps in one frame breaks the acceleration limit (and the points, 2).
    let dir = variant(base.path(), &clean, "jerk", |d| tamper(d, 200, "l_hip_roll", |v| v + 3.0));
    assert!(findings(&dir).1.contains(&10));
    // So does the trunk's yaw, which moves no point: 10 alone.
    let dir = variant(base.path(), &clean, "trunk", |d| tamper(d, 200, "trunk_yaw", |v| v + 3.0));
    assert_eq!(findings(&dir), (1, vec![10]));
}
