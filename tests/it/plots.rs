//! The plots: five valid SVG files with the expected series, each rendering to a non-blank image,
//! tick labels without trailing `.0`, a key of their own, one stick-figure panel per step, and
//! PNG versions with their text.

use std::path::Path;

use crate::iziman;

/// Renders an SVG and counts the pixels that are not white.
fn inked_fraction(svg: &[u8]) -> f64 {
    let tree = resvg::usvg::Tree::from_data(svg, &resvg::usvg::Options::default()).expect("valid SVG");
    let size = tree.size().to_int_size();
    let mut pix = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    pix.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pix.as_mut());
    let inked = pix.pixels().iter().filter(|p| p.red() < 240 || p.green() < 240 || p.blue() < 240).count();
    inked as f64 / (size.width() * size.height()) as f64
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join("plots").join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn run_writes_the_plots_that_render_with_their_series() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&["run", "config/paper.toml", "--out", out.to_str().unwrap(), "--in-process"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in iziman::tools::plot::PLOTS {
        let svg = read(&out, name);
        assert!(svg.starts_with("<svg") || svg.contains("<svg"), "{name} is not SVG");
        let ink = inked_fraction(svg.as_bytes());
        assert!(ink > 0.01, "{name} renders blank ({ink})");
    }
    let joints = read(&out, "joint_angles.svg");
    for label in ["hip pitch", "knee pitch", "ankle pitch", "gait cycle (%)", "angle (°)", "left", "right"] {
        assert!(joints.contains(label), "joint_angles.svg lacks {label:?}");
    }
    assert!(joints.matches("<polyline").count() >= 6, "two curves per joint");
    // Each leg over its own cycle (the right one from its own heel strike, not the left's).
    assert!(joints.contains("Mean stride of each leg, from its own heel strike"), "joint_angles.svg title");
    let com = read(&out, "com_path.svg");
    for label in ["COM projection", "left sole", "right sole", "x, forward (m)"] {
        assert!(com.contains(label), "com_path.svg lacks {label:?}");
    }
    assert!(com.matches("<polygon").count() >= 11, "a footprint per planted position");
    let sticks = read(&out, "stick_figures.svg");
    assert!(sticks.contains("z (m)") && sticks.contains("one panel per step"));
    for k in 1..=10 {
        assert!(sticks.contains(&format!("\nstep {k}\n")), "no panel for step {k}");
    }
    assert!(!sticks.contains("\nstep 11\n"));
    let time = read(&out, "com_time.svg");
    for label in ["time (s)", "x, forward (m)", "y, left (m)", "z, up (m)", "\nCOM\n"] {
        assert!(time.contains(label), "com_time.svg lacks {label:?}");
    }
    // Tick labels are the shortest text of their value: `20`, not `20.0`; the last one, `100`, is
    // there whole.
    for name in iziman::tools::plot::PLOTS {
        let svg = read(&out, name);
        // Text sits on a line of its own between the tags.
        let trailing: Vec<&str> = svg
            .lines()
            .filter(|l| {
                l.strip_suffix(".0")
                    .is_some_and(|n| !n.is_empty() && n.trim_start_matches('-').chars().all(|c| c.is_ascii_digit()))
            })
            .collect();
        assert!(trailing.is_empty(), "{name} has tick labels ending in .0: {trailing:?}");
        assert!(!svg.lines().any(|l| l == "-0"), "{name} has a -0 tick");
    }
    assert!(joints.contains("\n100\n"), "the last tick of the gait cycle");
    let conv = read(&out, "convergence.svg");
    assert!(conv.contains("exchange round") && conv.matches("frame ").count() >= 4);
}

#[test]
fn a_reference_band_is_drawn_behind_the_joint_curves() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&["run", "config/paper.toml", "--out", out.to_str().unwrap(), "--in-process", "--no-plots"]);
    assert!(o.status.success());
    assert!(!out.join("plots").exists(), "--no-plots wrote plots");
    let reference = dir.path().join("normative.csv");
    let mut csv = String::from("percent,joint,mean,sd\n");
    for p in (0..=100).step_by(10) {
        for (j, m) in [("hip", 15.0), ("knee", 30.0), ("ankle", 5.0)] {
            csv.push_str(&format!("{p},{j},{m},3\n"));
        }
    }
    std::fs::write(&reference, csv).unwrap();
    let o = iziman(&["plot", out.to_str().unwrap(), "--reference", reference.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let joints = read(&out, "joint_angles.svg");
    assert!(joints.contains("reference (mean ± sd)"));
    assert!(joints.matches("<polygon").count() >= 3, "a band per joint");

    std::fs::write(&reference, "percent,joint,mean\n0,hip,1\n").unwrap();
    let o = iziman(&["plot", out.to_str().unwrap(), "--reference", reference.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("percent,joint,mean,sd"));
}

#[test]
fn the_builtin_reference_is_drawn_and_compared_against() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&["run", "config/human.toml", "--out", out.to_str().unwrap(), "--in-process", "--no-plots", "-q"]);
    assert!(o.status.success());
    let o = iziman(&["plot", out.to_str().unwrap(), "--reference", "builtin"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(read(&out, "joint_angles.svg").matches("<polygon").count() >= 3, "a band per joint");
    // The shipped data: three sagittal joints, 51 points each, a knee that flexes to about 60°.
    let reference = iziman::tools::plot::read_reference(std::path::Path::new("builtin")).unwrap();
    assert!(reference.iter().all(|band| band.len() == 51));
    let knee_peak = reference[1].iter().map(|p| p.mean).fold(f64::MIN, f64::max);
    assert!((50.0..70.0).contains(&knee_peak), "{knee_peak}");
    // `compare --reference builtin`: both legs, every joint, and the walk's own timing.
    let o = iziman(&["compare", out.to_str().unwrap(), "--reference", "builtin", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let l = &f[0]["likeness"];
    let legs = l["legs"].as_array().unwrap();
    assert_eq!(legs.len(), 2, "{l}");
    for leg in legs {
        assert!(leg["cycles"].as_u64().unwrap() >= 3, "{leg}");
        let joints = leg["joints"].as_array().unwrap();
        assert_eq!(joints.len(), 3);
        for j in joints {
            let r = j["r"].as_f64().unwrap();
            assert!((-1.0..=1.0).contains(&r), "{j}");
            assert!(j["rom_deg"].as_f64().unwrap() > 0.0 && j["rms_deg"].as_f64().unwrap() >= 0.0, "{j}");
        }
    }
    // The planned human walk: 0.15 h steps at its configured speed, a quarter in double support.
    let g = &l["gait"];
    let s = crate::summary(&out);
    assert!((g["step_length_m"].as_f64().unwrap() - s["gait"]["step_length_m"].as_f64().unwrap()).abs() < 0.01, "{g}");
    assert!((g["double_support_share"].as_f64().unwrap() - 0.25).abs() < 0.05, "{g}");
    let text = iziman(&["compare", out.to_str().unwrap(), "--reference", "builtin"]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("l knee_pitch r"));
    // A reference that is not there is bad input.
    let o = iziman(&["compare", out.to_str().unwrap(), "--reference", "no/such.csv"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn plot_png_renders_each_plot_with_its_text() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = iziman(&[
        "run",
        "config/walk.toml",
        "--set",
        "gait.steps=2",
        "--out",
        out.to_str().unwrap(),
        "--in-process",
        "-q",
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = iziman(&["plot", out.to_str().unwrap(), "--png"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in iziman::tools::plot::PLOTS {
        let svg = std::fs::read(out.join("plots").join(name)).unwrap();
        let tree = resvg::usvg::Tree::from_data(&svg, &resvg::usvg::Options::default()).unwrap();
        let png = out.join("plots").join(name.replace(".svg", ".png"));
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let size = tree.size().to_int_size();
        assert_eq!((info.width, info.height), (2 * size.width(), 2 * size.height()), "{name}");
        // The title band (the top 20 pixels of the SVG) holds only the title's text: it is inked.
        let channels = info.color_type.samples();
        let band = &buf[..(40 * info.width as usize * channels)];
        let dark = band.chunks(channels).filter(|p| p[0] < 128 && p[1] < 128 && p[2] < 128).count();
        assert!(dark > 200, "{name}: the PNG has no title text ({dark} dark pixels)");
    }
}

/// A run directory without a readable `summary.json` (a trajectory another tool wrote) is
/// plotted and viewed with feet as wide as Winter's ratio makes their written length, and says
/// so: for the human walker that is its own foot breadth to 0.5 %, where a fixed fallback drew
/// the default 0.40 m walker's 0.022 m feet under a 1.75 m walker.
#[test]
fn a_run_without_its_summary_is_drawn_with_feet_as_wide_as_their_length_makes_them() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("human");
    crate::run_walk("config/human.toml", &dir, &["--in-process", "--quiet", "--no-plots", "--set", "gait.steps=2"]);
    let breadth = crate::summary(&dir)["walker"]["foot_breadth_m"].as_f64().unwrap();
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let d = dir.to_str().unwrap();
    let page = dir.join("v.html");
    for args in [vec!["plot", d], vec!["view", d, "--out", page.to_str().unwrap()]] {
        let o = iziman(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {err}");
        let drawn = crate::number_after(&err, "the feet are drawn ", " m wide")
            .unwrap_or_else(|| panic!("{args:?} did not say how wide it drew the feet: {err}"));
        assert!(err.contains("summary.json"), "{err}");
        assert!((drawn / breadth - 1.0).abs() < 0.005, "drawn {drawn} m, the walker's {breadth} m");
    }
    assert!(dir.join("plots/com_path.svg").exists() && page.exists());
}

/// Ctrl-C (SIGINT) at any moment of `iziman plot --png` or `iziman view`: the command ends at
/// once (exit 130) or has finished (0), and what it leaves in the run directory is whole —
/// every plot and page it wrote complete, no temporary `.NAME.tmp-PID` file. Before 2026-12-25
/// (later) a signal while a file was being drawn or written left its hidden temporary file.
#[test]
fn a_ctrl_c_while_plots_and_pages_are_written_leaves_only_whole_files() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    let long = ["--in-process", "--quiet", "--no-plots", "--trace", "off", "--set", "gait.steps=30"];
    crate::run_walk("config/walk.toml", &dir, &long);
    let d = dir.to_str().unwrap();
    let leftovers = |dir: &Path| -> Vec<String> {
        let mut names = Vec::new();
        for sub in [dir.to_path_buf(), dir.join("plots")] {
            for e in std::fs::read_dir(sub).into_iter().flatten().flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.contains(".tmp-") {
                    names.push(n);
                }
            }
        }
        names
    };
    let whole = |dir: &Path| {
        for e in std::fs::read_dir(dir.join("plots")).into_iter().flatten().flatten() {
            let (p, bytes) = (e.path(), std::fs::read(e.path()).unwrap());
            match p.extension().and_then(|x| x.to_str()) {
                Some("svg") => assert!(bytes.trim_ascii_end().ends_with(b"</svg>"), "{} is cut", p.display()),
                Some("png") => assert!(bytes.ends_with(&[0xAE, 0x42, 0x60, 0x82]), "{} is cut", p.display()),
                _ => {}
            }
        }
        if let Ok(page) = std::fs::read(dir.join("view.html")) {
            assert!(page.trim_ascii_end().ends_with(b"</html>"), "view.html is cut");
        }
    };
    let commands: [&[&str]; 2] = [&["plot", d, "--png"], &["view", d]];
    let (mut stopped, mut finished) = (0, 0);
    for args in commands {
        // How long the command takes whole, then signals spread over that time.
        let t0 = Instant::now();
        assert!(crate::iziman(args).status.success());
        let span = t0.elapsed();
        for k in 0..16u32 {
            let _ = std::fs::remove_dir_all(dir.join("plots"));
            let _ = std::fs::remove_file(dir.join("view.html"));
            let child = std::process::Command::new(env!("CARGO_BIN_EXE_iziman"))
                .args(args)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            std::thread::sleep(span * k / 16 + Duration::from_micros(300 * k as u64));
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            let o = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            match o.status.code() {
                Some(130) => {
                    stopped += 1;
                    assert!(err.contains("interrupted"), "{args:?}: {err}");
                }
                Some(0) => finished += 1,
                // Before the command took its signals (starting, reading its arguments): ended by
                // the default action, nothing written yet.
                None if o.status.signal() == Some(libc::SIGINT) => {}
                _ => panic!("{args:?} after {k}/16 of its time: {:?} {:?}: {err}", o.status.code(), o.status.signal()),
            }
            assert!(leftovers(&dir).is_empty(), "{args:?} stopped after {k}/16 of its time left {:?}", leftovers(&dir));
            whole(&dir);
        }
    }
    assert!(stopped > 0, "no signal met a command at work ({finished} finished first)");
}

/// What a process killed outright while it wrote a file leaves (`.NAME.tmp-PID`, nothing could
/// remove it) is removed by the next write of that file: a run into the same directory, `plot`,
/// `view`. A live process's temporary file is left alone.
#[test]
fn a_killed_writers_temporary_files_are_removed_by_the_next_write() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("walk");
    let quick = ["--in-process", "--quiet", "--trace", "off", "--set", "gait.steps=1"];
    crate::run_walk("config/walk.toml", &dir, &quick);
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    gone.wait().unwrap();
    let (dead, live) = (gone.id(), std::process::id());
    let stale = [
        dir.join(format!(".trajectory.csv.tmp-{dead}")),
        dir.join(format!(".summary.json.tmp-{dead}")),
        dir.join(format!(".view.html.tmp-{dead}")),
        dir.join("plots").join(format!(".com_path.svg.tmp-{dead}")),
    ];
    let kept = dir.join(format!(".summary.json.tmp-{live}"));
    for f in stale.iter().chain([&kept]) {
        std::fs::write(f, "half").unwrap();
    }
    crate::run_walk("config/walk.toml", &dir, &quick);
    assert!(crate::iziman(&["plot", dir.to_str().unwrap()]).status.success());
    assert!(crate::iziman(&["view", dir.to_str().unwrap()]).status.success());
    for f in &stale {
        assert!(!f.exists(), "{} is still there", f.display());
    }
    assert!(kept.exists(), "a live process's temporary file was removed");
}
