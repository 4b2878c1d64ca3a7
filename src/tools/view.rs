//! `iziman view DIR`: the walk as a moving picture. One self-contained HTML file (no network, no
//! external script): the walker's side, front and top views drawn on canvases from the run's
//! `trajectory.csv`, with the COM, the ZMP and the support polygon, a play/pause button, a frame
//! slider and the frame's time, phase and support.
//!
//! The page reads its starting state from the address's fragment: `#frame=40` shows frame 40,
//! `#play` starts playing. Once it has drawn, `<body>` carries `data-frame` (the frame shown)
//! and each canvas `data-scale`, `data-ox`, `data-oy` (pixels per metre and the pixel of the
//! view's origin) and `data-left`, `data-top` (where its drawing area starts on the page), so
//! that a test can find where a point must be drawn.

use std::path::Path;

use serde_json::{Value, json};

use crate::rundir::{ReadError, Row, read_summary, read_trajectory, support_of};

/// The page for the run in `dir` (complete runs; a failed run's frames are in
/// `trajectory.partial.csv`, and `view` shows those when there is no `trajectory.csv`).
pub fn page(dir: &Path) -> Result<String, ReadError> {
    let rows = match read_trajectory(dir) {
        Ok(r) => r,
        Err(e) => {
            let partial = dir.join(crate::rundir::PARTIAL);
            if !partial.exists() {
                return Err(e);
            }
            let text = crate::rundir::read_text(dir, crate::rundir::PARTIAL)?;
            crate::rundir::parse_trajectory(&text, crate::rundir::PARTIAL)?
        }
    };
    let summary = read_summary(dir).ok();
    let breadth = crate::rundir::foot_breadth_of(dir, &rows);
    let height = summary.as_ref().and_then(|s| s["walker"]["height_m"].as_f64()).unwrap_or(0.4);
    let data = json!({
        "title": dir.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default(),
        "height": height,
        "frames": rows.iter().map(|r| frame_json(r, breadth)).collect::<Vec<_>>(),
    });
    // `</` cannot end the script early: JSON never needs it unescaped.
    let data = data.to_string().replace("</", "<\\/");
    Ok(TEMPLATE.replace("/*DATA*/null", &data))
}

/// One frame: time, phase, support, the twelve points, COM, ZMP and the support polygon.
fn frame_json(r: &Row, breadth: f64) -> Value {
    let r6 = |v: f64| (v * 1e6).round() / 1e6;
    let p: Vec<[f64; 3]> = r.p.iter().map(|p| [r6(p.x), r6(p.y), r6(p.z)]).collect();
    let poly: Vec<[f64; 2]> = support_of(r, breadth)
        .map(|poly| poly.vertices().iter().map(|v| [r6(v[0]), r6(v[1])]).collect())
        .unwrap_or_default();
    json!({
        "f": r.frame,
        "t": r.t,
        "phase": r.phase,
        "support": r.support,
        "p": p,
        "com": [r6(r.com.x), r6(r.com.y), r6(r.com.z)],
        "zmp": r.zmp.map(|z| [r6(z[0]), r6(z[1])]),
        "poly": poly,
    })
}

/// The page; `/*DATA*/null` is replaced by the run's data.
const TEMPLATE: &str = r##"<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>iziman view</title>
<style>
  body { font: 14px system-ui, sans-serif; margin: 12px; background: #fff; color: #222; }
  .views { display: flex; gap: 12px; flex-wrap: wrap; }
  figure { margin: 0; }
  figcaption { font-size: 12px; color: #555; }
  canvas { border: 1px solid #ddd; background: #fff; }
  .bar { display: flex; gap: 10px; align-items: center; margin: 10px 0; }
  #slider { width: 480px; }
  .key span { display: inline-block; margin-right: 14px; }
  .sw { display: inline-block; width: 12px; height: 12px; vertical-align: -1px; margin-right: 4px; }
</style>
</head>
<body>
<h3 id="title">iziman view</h3>
<div class="bar">
  <button id="play" type="button">Play</button>
  <input id="slider" type="range" min="0" max="0" value="0" step="1">
  <span id="label"></span>
</div>
<div class="views">
  <figure><canvas id="side" width="560" height="360"></canvas><figcaption>Side view (x forward, z up)</figcaption></figure>
  <figure><canvas id="front" width="280" height="360"></canvas><figcaption>Front view, from behind (y to the left, z up)</figcaption></figure>
  <figure><canvas id="top" width="560" height="220"></canvas><figcaption>Top view: support polygon, COM and ZMP on the ground</figcaption></figure>
</div>
<p class="key">
  <span><i class="sw" style="background:#1f5fbf"></i>left leg</span>
  <span><i class="sw" style="background:#d62728"></i>right leg</span>
  <span><i class="sw" style="background:#222"></i>trunk</span>
  <span><i class="sw" style="background:#18a03c"></i>COM</span>
  <span><i class="sw" style="background:#ff8c00"></i>ZMP</span>
  <span><i class="sw" style="background:#c8c8c8"></i>support polygon</span>
</p>
<script>
"use strict";
const DATA = /*DATA*/null;
const F = DATA.frames;
const COL = { left: "#1f5fbf", right: "#d62728", trunk: "#222222", com: "#18a03c", zmp: "#ff8c00", poly: "#c8c8c8", ground: "#888888" };
// Point indices of a row: pelvis, neck, then hip, knee, ankle, heel, toe of the left and the right leg.
const PELVIS = 0, NECK = 1, L = 2, R = 7;
const HIP = 0, KNEE = 1, ANKLE = 2, HEEL = 3, TOE = 4;
document.getElementById("title").textContent = "iziman view: " + DATA.title + " (" + F.length + " frames)";

function bounds(pick) {
  let lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
  for (const fr of F) for (const q of pick(fr)) {
    for (let k = 0; k < 2; k++) { lo[k] = Math.min(lo[k], q[k]); hi[k] = Math.max(hi[k], q[k]); }
  }
  return { lo, hi };
}
// A view maps two world coordinates (a horizontal one, a vertical one) to pixels, the same for every frame.
function view(id, pick) {
  const c = document.getElementById(id);
  const b = bounds(pick);
  const pad = 24;
  const w = Math.max(b.hi[0] - b.lo[0], 1e-6), h = Math.max(b.hi[1] - b.lo[1], 1e-6);
  const s = Math.min((c.width - 2 * pad) / w, (c.height - 2 * pad) / h);
  // Centred, the vertical axis up (in the top view, +y: the walker's left).
  const ox = (c.width - s * w) / 2 - s * b.lo[0];
  const oy = (c.height + s * h) / 2 + s * b.lo[1];
  // Where the drawing lands on the page (a test finds a point's pixel from these).
  const rect = c.getBoundingClientRect();
  c.dataset.scale = s; c.dataset.ox = ox; c.dataset.oy = oy;
  c.dataset.left = rect.left + window.scrollX + c.clientLeft; c.dataset.top = rect.top + window.scrollY + c.clientTop;
  return { c, g: c.getContext("2d"), s, ox, oy, px: (u, v) => [ox + s * u, oy - s * v] };
}
const all = fr => fr.p.concat([fr.com]);
const side = view("side", fr => all(fr).map(q => [q[0], q[2]]).concat([[all(fr)[0][0], 0]]));
const front = view("front", fr => all(fr).map(q => [-q[1], q[2]]).concat([[0, 0]]));
const topView = view("top", fr => fr.p.map(q => [q[0], q[1]]).concat(fr.poly));

function line(v, pts, colour, width) {
  v.g.strokeStyle = colour; v.g.lineWidth = width; v.g.lineCap = "round"; v.g.lineJoin = "round";
  v.g.beginPath();
  pts.forEach((q, i) => { const [x, y] = v.px(q[0], q[1]); if (i) v.g.lineTo(x, y); else v.g.moveTo(x, y); });
  v.g.stroke();
}
function dot(v, q, colour, r) {
  const [x, y] = v.px(q[0], q[1]);
  v.g.fillStyle = colour; v.g.beginPath(); v.g.arc(x, y, r, 0, 2 * Math.PI); v.g.fill();
}
function cross(v, q, colour, r) {
  const [x, y] = v.px(q[0], q[1]);
  v.g.strokeStyle = colour; v.g.lineWidth = 3; v.g.beginPath();
  v.g.moveTo(x - r, y - r); v.g.lineTo(x + r, y + r); v.g.moveTo(x - r, y + r); v.g.lineTo(x + r, y - r); v.g.stroke();
}
function ground(v) {
  v.g.strokeStyle = COL.ground; v.g.lineWidth = 1; v.g.beginPath();
  v.g.moveTo(0, v.oy); v.g.lineTo(v.c.width, v.oy); v.g.stroke();
}
function legs(v, fr, proj) {
  for (const [b, colour] of [[L, COL.left], [R, COL.right]]) {
    const q = i => proj(fr.p[b + i]);
    line(v, [q(HIP), q(KNEE), q(ANKLE), q(HEEL), q(TOE), q(ANKLE)], colour, 4);
  }
  line(v, [proj(fr.p[L + HIP]), proj(fr.p[PELVIS]), proj(fr.p[R + HIP])], COL.trunk, 4);
  line(v, [proj(fr.p[PELVIS]), proj(fr.p[NECK])], COL.trunk, 5);
}
function draw(k) {
  const fr = F[k];
  for (const v of [side, front, topView]) v.g.clearRect(0, 0, v.c.width, v.c.height);
  // Side: x against z; the support polygon's extent and the ZMP on the ground line.
  ground(side);
  if (fr.poly.length) {
    const xs = fr.poly.map(q => q[0]);
    line(side, [[Math.min(...xs), 0], [Math.max(...xs), 0]], COL.poly, 8);
  }
  legs(side, fr, q => [q[0], q[2]]);
  dot(side, [fr.com[0], fr.com[2]], COL.com, 6);
  if (fr.zmp) cross(side, [fr.zmp[0], 0], COL.zmp, 6);
  // Front: the walker seen from ahead, its left on the right of the picture (−y to the right).
  ground(front);
  if (fr.poly.length) {
    const ys = fr.poly.map(q => -q[1]);
    line(front, [[Math.min(...ys), 0], [Math.max(...ys), 0]], COL.poly, 8);
  }
  legs(front, fr, q => [-q[1], q[2]]);
  dot(front, [-fr.com[1], fr.com[2]], COL.com, 6);
  if (fr.zmp) cross(front, [-fr.zmp[1], 0], COL.zmp, 6);
  // Top: the support polygon filled, the soles outlined, COM and ZMP.
  if (fr.poly.length) {
    topView.g.fillStyle = COL.poly; topView.g.beginPath();
    fr.poly.forEach((q, i) => { const [x, y] = topView.px(q[0], q[1]); if (i) topView.g.lineTo(x, y); else topView.g.moveTo(x, y); });
    topView.g.closePath(); topView.g.fill();
  }
  for (const [b, colour] of [[L, COL.left], [R, COL.right]]) line(topView, [fr.p[b + HEEL], fr.p[b + TOE]], colour, 3);
  dot(topView, fr.com, COL.com, 5);
  if (fr.zmp) cross(topView, fr.zmp, COL.zmp, 5);
  document.getElementById("label").textContent =
    "frame " + fr.f + " / " + F[F.length - 1].f + "   t = " + fr.t.toFixed(3) + " s   " + fr.phase + " support, on " + fr.support;
  document.getElementById("slider").value = k;
  document.body.dataset.frame = fr.f;
}

const slider = document.getElementById("slider");
const button = document.getElementById("play");
slider.max = F.length - 1;
let k = 0, timer = null;
const dt = F.length > 1 ? F[1].t - F[0].t : 0.02;
function play() {
  button.textContent = "Pause";
  document.body.dataset.playing = "1";
  let last = performance.now();
  timer = setInterval(() => {
    const now = performance.now();
    const n = Math.max(1, Math.round((now - last) / 1000 / dt));
    last = now;
    k = (k + n) % F.length;
    draw(k);
  }, Math.max(10, dt * 1000));
}
function pause() {
  clearInterval(timer); timer = null; button.textContent = "Play"; document.body.dataset.playing = "0";
}
button.addEventListener("click", () => (timer ? pause() : play()));
slider.addEventListener("input", () => { pause(); k = Number(slider.value); draw(k); });
document.addEventListener("keydown", e => {
  if (e.key === " ") { e.preventDefault(); timer ? pause() : play(); }
  if (e.key === "ArrowRight") { pause(); k = Math.min(F.length - 1, k + 1); draw(k); }
  if (e.key === "ArrowLeft") { pause(); k = Math.max(0, k - 1); draw(k); }
});
const hash = new URLSearchParams(location.hash.slice(1));
if (hash.has("frame")) k = Math.min(F.length - 1, Math.max(0, F.findIndex(fr => fr.f >= Number(hash.get("frame")))));
if (k < 0) k = 0;
draw(k);
document.body.dataset.ready = "1";
if (hash.has("play")) play();
</script>
</body>
</html>
"##;

#[cfg(test)]
mod tests {
    #[test]
    fn the_data_cannot_close_the_script() {
        let s = serde_json::json!({"t": "</script>"}).to_string().replace("</", "<\\/");
        assert!(!s.contains("</script>"));
    }
}
