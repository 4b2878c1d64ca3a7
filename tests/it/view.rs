//! `iziman view`: the self-contained page, rendered in a real headless Chromium (Debian's
//! package, installed on first use): the frame asked for is drawn where the run's data put it,
//! and play moves the walk on.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::{iziman, run_walk};

/// Debian's Chromium: on the path, or installed with apt-get on first use (never skipped).
fn chromium() -> PathBuf {
    let found = |p: &str| Path::new(p).exists().then(|| PathBuf::from(p));
    if let Some(p) = found("/usr/bin/chromium") {
        return p;
    }
    let _g = crate::runtime::serial();
    if let Some(p) = found("/usr/bin/chromium") {
        return p;
    }
    // As root, or through sudo without a password.
    let script = "if [ \"$(id -u)\" = 0 ]; then s=; else s='sudo -n'; fi; $s apt-get update -qq && DEBIAN_FRONTEND=noninteractive $s apt-get install -y -qq --no-install-recommends chromium";
    let o = Command::new("sh").args(["-c", script]).output().expect("sh runs");
    assert!(
        o.status.success(),
        "installing Debian's chromium for the viewer test failed (run as root, or install it: apt-get install chromium): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    found("/usr/bin/chromium").expect("apt-get installed /usr/bin/chromium")
}

/// Runs headless Chromium on `url` with `extra` flags, in its own profile; returns stdout.
fn browse(profile: &Path, url: &str, extra: &[&str]) -> String {
    let o = Command::new(chromium())
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run"])
        .args(["--force-device-scale-factor=1", "--window-size=1200,900"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("chromium runs");
    assert!(o.status.success(), "chromium {extra:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The value of `name="…"` in the first tag of the dumped DOM that has `marker`.
fn attr(dom: &str, marker: &str, name: &str) -> f64 {
    let at = dom.find(marker).unwrap_or_else(|| panic!("{marker} not in the page:\n{dom}"));
    let tag = &dom[dom[..at].rfind('<').unwrap()..at + dom[at..].find('>').unwrap()];
    let key = format!("{name}=\"");
    let v = &tag[tag.find(&key).unwrap_or_else(|| panic!("{name} not in {tag}")) + key.len()..];
    v[..v.find('"').unwrap()].parse().unwrap()
}

/// Whether a pixel within `r` of (x, y) has colour `c` (to within a little antialiasing).
fn has_colour(img: &(Vec<u8>, u32, u32), x: f64, y: f64, r: i64, c: [u8; 3]) -> bool {
    let (data, w, h) = img;
    for dy in -r..=r {
        for dx in -r..=r {
            let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
            if px < 0 || py < 0 || px >= *w as i64 || py >= *h as i64 {
                continue;
            }
            let i = (py as usize * *w as usize + px as usize) * 4;
            if (0..3).all(|k| (data[i + k] as i32 - c[k] as i32).abs() <= 24) {
                return true;
            }
        }
    }
    false
}

fn read_png(path: &Path) -> (Vec<u8>, u32, u32) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let rgba: Vec<u8> = match info.color_type {
        png::ColorType::Rgba => buf[..info.buffer_size()].to_vec(),
        png::ColorType::Rgb => buf[..info.buffer_size()].chunks(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect(),
        other => panic!("unexpected PNG colour type {other:?}"),
    };
    (rgba, info.width, info.height)
}

#[test]
fn the_viewer_draws_the_frame_asked_for_and_plays() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("walk");
    run_walk("config/walk.toml", &run, &["--set", "gait.steps=2", "--quiet", "--no-plots", "--in-process"]);
    let o = iziman(&["view", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(run.join("view.html")).unwrap();
    // Self-contained: nothing is fetched.
    assert!(!page.contains("http://") && !page.contains("https://") && !page.contains("src="), "the page links out");

    let rows: Vec<Vec<String>> = std::fs::read_to_string(run.join("trajectory.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    let frame = (rows.len() - 1) / 2;
    let value = |name: &str| rows[frame + 1][col(name)].parse::<f64>().unwrap();
    let url = format!("file://{}#frame={frame}", run.join("view.html").display());
    let profile = dir.path().join("profile");

    let dom = browse(&profile, &url, &["--dump-dom", "--virtual-time-budget=2000"]);
    assert_eq!(attr(&dom, "data-ready", "data-frame") as usize, frame, "the page shows another frame");
    let shot = dir.path().join("shot.png");
    browse(&profile, &url, &[&format!("--screenshot={}", shot.display()), "--virtual-time-budget=2000"]);
    let img = read_png(&shot);
    assert_eq!((img.1, img.2), (1200, 900));

    // Where the side view must draw this frame's COM (x, z), and the top view its ZMP (x, y).
    let at = |canvas: &str, u: f64, v: f64| {
        let m = format!("id=\"{canvas}\"");
        let (s, ox, oy) = (attr(&dom, &m, "data-scale"), attr(&dom, &m, "data-ox"), attr(&dom, &m, "data-oy"));
        (attr(&dom, &m, "data-left") + ox + s * u, attr(&dom, &m, "data-top") + oy - s * v)
    };
    let (cx, cy) = at("side", value("com_x"), value("com_z"));
    assert!(has_colour(&img, cx, cy, 2, [0x18, 0xa0, 0x3c]), "no COM disc at ({cx:.0}, {cy:.0}) of the side view");
    let (zx, zy) = at("top", value("zmp_x"), value("zmp_y"));
    assert!(has_colour(&img, zx, zy, 2, [0xff, 0x8c, 0x00]), "no ZMP cross at ({zx:.0}, {zy:.0}) of the top view");
    // The trunk, between pelvis and neck, and each leg's knee, in the side view.
    let (tx, ty) = at("side", 0.5 * (value("pelvis_x") + value("neck_x")), 0.5 * (value("pelvis_z") + value("neck_z")));
    assert!(has_colour(&img, tx, ty, 2, [0x22, 0x22, 0x22]), "no trunk at ({tx:.0}, {ty:.0})");
    let (kx, ky) = at("front", -value("r_knee_y"), value("r_knee_z"));
    assert!(has_colour(&img, kx, ky, 2, [0xd6, 0x27, 0x28]), "no right knee at ({kx:.0}, {ky:.0}) of the front view");
    let (kx, ky) = at("front", -value("l_knee_y"), value("l_knee_z"));
    assert!(has_colour(&img, kx, ky, 2, [0x1f, 0x5f, 0xbf]), "no left knee at ({kx:.0}, {ky:.0}) of the front view");
    // Empty canvas away from the walker stays white.
    assert!(has_colour(&img, 600.0, 880.0, 0, [255, 255, 255]));

    // Play: after two seconds of the page's time the walk has moved on.
    let url = format!("file://{}#frame=0&play", run.join("view.html").display());
    let dom = browse(&profile, &url, &["--dump-dom", "--virtual-time-budget=2000"]);
    assert_eq!(attr(&dom, "data-ready", "data-playing"), 1.0);
    assert!(attr(&dom, "data-ready", "data-frame") > 10.0, "playing did not advance the frame");
}
