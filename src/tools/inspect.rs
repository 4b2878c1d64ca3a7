//! `iziman inspect DIR`: merges the JSON traces of every process of a run (`DIR/trace/*.jsonl`)
//! and answers a user's questions about it: what happened at each step, why postures were vetoed,
//! where the time went, what restarted, which messages were dropped. `--frame N` lists everything
//! about one frame, `--json` prints the report as one document, `--chrome FILE` writes the Chrome
//! trace event format (one track per agent process) for Perfetto or chrome://tracing.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::rundir::read_summary;

/// One line of a trace.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Line {
    /// Seconds since the Unix epoch.
    pub t: f64,
    /// The process's role (`coordinator`, `swarm-l_knee`, …, `launcher`).
    pub role: String,
    /// Its pid.
    pub pid: u64,
    /// The event's message (`close` for a span that ended).
    pub message: String,
    /// The event's fields.
    pub fields: Map<String, Value>,
    /// The spans it happened in, outermost first (without the root `agent` span).
    pub spans: Vec<Map<String, Value>>,
    /// For `close`: the span that ended.
    pub span: Map<String, Value>,
}

/// Why a run directory could not be inspected.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// Missing or unreadable files.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The path.
        path: String,
        /// Why.
        message: String,
    },
    /// `--joint` is not a joint.
    #[error("invalid --joint {joint:?}: must be one of l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle")]
    NoSuchJoint {
        /// The name given.
        joint: String,
    },
    /// `--frame` past the run's frames.
    #[error("invalid --frame {frame}: the run has frames 0 to {last}")]
    NoSuchFrame {
        /// The frame asked for.
        frame: u64,
        /// The run's last frame (for an incomplete run, the frame it stopped at).
        last: u64,
    },
}

/// Parses `2026-12-12T10:59:32.398524Z` into seconds since the epoch.
pub fn parse_time(s: &str) -> Option<f64> {
    let (date, time) = s.trim_end_matches('Z').split_once('T')?;
    let mut d = date.split('-').map(|p| p.parse::<i64>());
    let (y, m, day) = (d.next()?.ok()?, d.next()?.ok()?, d.next()?.ok()?);
    let mut t = time.split(':');
    let (hh, mm, ss) = (t.next()?.parse::<f64>().ok()?, t.next()?.parse::<f64>().ok()?, t.next()?.parse::<f64>().ok()?);
    // Days from civil (Howard Hinnant's algorithm).
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some(days as f64 * 86_400.0 + hh * 3600.0 + mm * 60.0 + ss)
}

/// Parses tracing's span durations (`611ms`, `2.24µs`, `1.5s`, `300ns`) into seconds.
pub fn parse_duration(s: &str) -> Option<f64> {
    for (suffix, scale) in [("ns", 1e-9), ("µs", 1e-6), ("us", 1e-6), ("ms", 1e-3), ("s", 1.0)] {
        if let Some(v) = s.strip_suffix(suffix) {
            return v.trim().parse::<f64>().ok().map(|v| v * scale);
        }
    }
    None
}

/// Reads every trace file of a run, merged in time order.
pub fn read_traces(dir: &Path) -> Result<Vec<Line>, InspectError> {
    read_traces_where(dir, None)
}

/// The lines of [`read_traces`] whose message is `message`, in time order. A line is parsed only
/// when its text holds the message as JSON writes it: a plot that needs one kind of line does
/// not parse the whole trace.
pub fn read_traces_saying(dir: &Path, message: &str) -> Result<Vec<Line>, InspectError> {
    let lines = read_traces_where(dir, Some(&serde_json::to_string(message).unwrap_or_default()))?;
    Ok(lines.into_iter().filter(|l| l.message == message).collect())
}

fn read_traces_where(dir: &Path, needle: Option<&str>) -> Result<Vec<Line>, InspectError> {
    let tdir = dir.join("trace");
    let entries = std::fs::read_dir(&tdir)
        .map_err(|e| InspectError::Read { path: tdir.display().to_string(), message: e.to_string() })?;
    let mut lines = Vec::new();
    for e in entries.flatten() {
        let path = e.path();
        if path.extension().and_then(|x| x.to_str()) != Some("jsonl") {
            continue;
        }
        let bytes = std::fs::read(&path)
            .map_err(|e| InspectError::Read { path: path.display().to_string(), message: e.to_string() })?;
        // A process killed while it wrote leaves its last line cut anywhere, inside a character
        // too: such a line is skipped as one that does not parse, the rest of the file still read.
        let text = String::from_utf8_lossy(&bytes);
        for l in text.lines().filter(|l| needle.is_none_or(|n| l.contains(n))) {
            let Ok(v) = serde_json::from_str::<Value>(l) else { continue };
            let Some(t) = v["timestamp"].as_str().and_then(parse_time) else { continue };
            let mut spans: Vec<Map<String, Value>> = v["spans"]
                .as_array()
                .map(|a| a.iter().filter_map(|s| s.as_object().cloned()).collect())
                .unwrap_or_default();
            let root = spans.first().filter(|s| s.get("name").and_then(Value::as_str) == Some("agent")).cloned();
            let span = v["span"].as_object().cloned().unwrap_or_default();
            let root =
                root.or_else(|| (span.get("name").and_then(Value::as_str) == Some("agent")).then(|| span.clone()));
            if spans.first().and_then(|s| s.get("name")).and_then(Value::as_str) == Some("agent") {
                spans.remove(0);
            }
            let role = root.as_ref().and_then(|r| r.get("role")).and_then(Value::as_str).unwrap_or("?").to_string();
            let pid = root.as_ref().and_then(|r| r.get("pid")).and_then(Value::as_u64).unwrap_or(0);
            let mut fields = v["fields"].as_object().cloned().unwrap_or_default();
            let message = fields.remove("message").and_then(|m| m.as_str().map(String::from)).unwrap_or_default();
            lines.push(Line { t, role, pid, message, fields, spans, span });
        }
    }
    lines.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(lines)
}

fn span_value(l: &Line, name: &str, key: &str) -> Option<Value> {
    l.spans.iter().rev().find(|s| s.get("name").and_then(Value::as_str) == Some(name)).and_then(|s| s.get(key)).cloned()
}

fn field_u64(l: &Line, key: &str) -> Option<u64> {
    l.fields.get(key).and_then(Value::as_u64)
}

/// The report `inspect` prints, as JSON.
pub fn report(dir: &Path) -> Result<Value, InspectError> {
    let lines = read_traces(dir)?;
    let summary = read_summary(dir).unwrap_or(Value::Null);
    let mut r = Report::default();
    for l in &lines {
        r.add(l);
    }
    Ok(r.finish(lines.len(), &summary))
}

/// What the report gathers from the trace lines, line by line.
#[derive(Default)]
struct Report {
    steps: BTreeMap<u64, Map<String, Value>>,
    veto_reasons: BTreeMap<String, u64>,
    agents: BTreeMap<String, Map<String, Value>>,
    restarts: Vec<Value>,
    /// The coordinator's account of a stalled phase, if the walk stalled.
    stalled: Option<Value>,
    rejected: Vec<Value>,
    deadlines: Vec<Value>,
    vetoes: Vec<Value>,
    joints: BTreeMap<String, Map<String, Value>>,
    decisions: Vec<Value>,
    controllers: BTreeMap<String, Map<String, Value>>,
}

/// Adds one to `m[group][key]`.
fn bump(m: &mut Map<String, Value>, group: &str, key: &str) {
    let g = m.entry(group).or_insert_with(|| json!({}));
    let n = g[key].as_u64().unwrap_or(0);
    g[key] = json!(n + 1);
}

/// Adds `by` to the count `m[key]`.
fn add_count(m: &mut Map<String, Value>, key: &str, by: u64) {
    let n = m.get(key).and_then(Value::as_u64).unwrap_or(0);
    m.insert(key.into(), json!(n + by));
}

fn str_field(l: &Line, key: &str) -> String {
    l.fields.get(key).and_then(Value::as_str).unwrap_or("?").to_string()
}

impl Report {
    fn add(&mut self, l: &Line) {
        // The frame span carries the step (0 for the standing and centring frames).
        let step = span_value(l, "frame", "step")
            .or_else(|| (l.message == "close").then(|| l.span.get("step").cloned()).flatten())
            .or_else(|| span_value(l, "step", "step"))
            .and_then(|v| v.as_u64());
        let span = l.span.get("name").and_then(Value::as_str);
        match l.message.as_str() {
            "veto" => self.veto(l, step),
            "footfall" => {
                if let Some(s) = field_u64(l, "step") {
                    let e = self.steps.entry(s).or_default();
                    for k in ["length", "swing_frames", "shift_frames"] {
                        if let Some(v) = l.fields.get(k) {
                            e.insert(k.into(), v.clone());
                        }
                    }
                }
            }
            "search converged" => {
                if let Some(s) = step {
                    let rounds = l.fields.get("fitness_by_round").and_then(Value::as_str).map(|v| v.split(',').count());
                    add_count(self.steps.entry(s).or_default(), "search_rounds", rounds.unwrap_or(0) as u64);
                }
            }
            "close" if span == Some("frame") => {
                if let Some(s) = step {
                    let phase = l.span.get("phase").and_then(Value::as_str).unwrap_or("?");
                    add_count(self.steps.entry(s).or_default(), &format!("{phase}_frames"), 1);
                }
            }
            "agent time" => {
                let a = self.agents.entry(l.role.clone()).or_default();
                for k in ["busy_s", "waiting_s", "messages"] {
                    let prev = a.get(k).and_then(Value::as_f64).unwrap_or(0.0);
                    a.insert(k.into(), json!(prev + l.fields.get(k).and_then(Value::as_f64).unwrap_or(0.0)));
                }
            }
            "close" if span == Some("walk") => {
                let a = self.agents.entry(l.role.clone()).or_default();
                let busy = l.fields.get("time.busy").and_then(Value::as_str).and_then(parse_duration).unwrap_or(0.0);
                a.insert("walk_s".into(), json!(busy));
            }
            "walk stalled" => {
                self.stalled = Some(json!({"step": l.fields.get("step"), "phase": l.fields.get("phase"),
                    "frames": l.fields.get("frames"), "diagnosis": l.fields.get("diagnosis")}))
            }
            "restarting agent" => {
                self.restarts.push(json!({"t": l.t, "agent": l.fields.get("agent"), "why": l.fields.get("why")}))
            }
            "message outside the protocol dropped"
            | "message refused"
            | "a non-finite best was dropped"
            | "an unknown message kind was dropped" => self.rejected.push(json!({"t": l.t, "by": l.role,
                "what": l.message, "agent": l.fields.get("agent"), "kind": l.fields.get("kind"),
                "error": l.fields.get("error"), "service": l.fields.get("service"), "from": l.fields.get("from"),
                "reason": l.fields.get("reason").or(l.fields.get("why"))})),
            "deadline missed; asking for a restart" => {
                self.deadlines.push(json!({"t": l.t, "agent": l.fields.get("agent")}))
            }
            "arbitration" => self.arbitration(l),
            "command rejected" => bump(
                self.controllers.entry(str_field(l, "controller")).or_default(),
                "rejected",
                &str_field(l, "reason"),
            ),
            "controller disabled" => {
                let agent = str_field(l, "agent");
                let name = agent.strip_prefix("controller-").unwrap_or(&agent).to_string();
                self.controllers.entry(name).or_default().insert("disabled".into(), json!(true));
            }
            _ => {}
        }
        let agent_close = l.message == "close" && span == Some("agent");
        if l.role != "launcher" && (l.message == "agent time" || agent_close) {
            let a = self.agents.entry(l.role.clone()).or_default();
            let pids = a.entry("pids").or_insert_with(|| json!([]));
            if let Some(arr) = pids.as_array_mut()
                && !arr.contains(&json!(l.pid))
            {
                arr.push(json!(l.pid));
            }
        }
    }

    fn veto(&mut self, l: &Line, step: Option<u64>) {
        let reason = str_field(l, "reason");
        *self.veto_reasons.entry(reason.clone()).or_default() += 1;
        if let Some(s) = step {
            let by = self.steps.entry(s).or_default().entry("vetoes").or_insert_with(|| json!({}));
            let n = by[&reason].as_u64().unwrap_or(0);
            by[&reason] = json!(n + 1);
        }
        self.vetoes.push(json!({"frame": field_u64(l, "frame"), "step": step, "reason": reason,
            "joint": l.fields.get("joint"), "value": l.fields.get("value"), "margin": l.fields.get("margin")}));
    }

    fn arbitration(&mut self, l: &Line) {
        let f = |k: &str| l.fields.get(k).and_then(Value::as_str).unwrap_or("").to_string();
        let j = self.joints.entry(f("joint")).or_default();
        add_count(j, "decisions", 1);
        bump(j, "reasons", &f("reason"));
        for w in f("winner").split('+').filter(|w| !w.is_empty() && *w != "none") {
            bump(j, "wins", w);
        }
        for w in f("losers").split('+').filter(|w| !w.is_empty()) {
            bump(j, "losses", w);
        }
        self.decisions.push(json!({"frame": field_u64(l, "frame"), "attempt": field_u64(l, "attempt"),
            "joint": f("joint"), "reason": f("reason"), "settled": f("settled"), "winner": f("winner"),
            "losers": f("losers"), "candidates": f("candidates")}));
    }

    fn finish(self, lines: usize, summary: &Value) -> Value {
        let total_vetoes: u64 = self.veto_reasons.values().sum();
        let mut common: Vec<(String, u64)> = self.veto_reasons.into_iter().collect();
        common.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut steps = self.steps;
        let stance = steps.remove(&0).unwrap_or_default();
        json!({
            "run": summary["prefix"].as_str().unwrap_or(""),
            "lines": lines,
            "stance": stance,
            "steps": steps.into_iter().map(|(k, mut v)| { v.insert("step".into(), json!(k)); Value::Object(v) }).collect::<Vec<_>>(),
            "vetoes": total_vetoes,
            "veto_reasons": common.iter().map(|(r, n)| json!({"reason": r, "count": n})).collect::<Vec<_>>(),
            "veto_events": self.vetoes,
            "arbitration": {"joints": self.joints, "decisions": self.decisions},
            "controllers": self.controllers,
            "agents": self.agents,
            "restarts": self.restarts,
            "stalled": self.stalled,
            "deadline_misses": self.deadlines,
            "rejected_messages": self.rejected,
        })
    }
}

/// The lines of one frame and when the run started (its first trace line), for readable times.
#[derive(Debug, Clone, Serialize)]
pub struct FrameLines {
    /// Seconds since the Unix epoch of the run's first trace line.
    pub start: f64,
    /// Every line about the frame, in time order.
    pub lines: Vec<Line>,
}

/// Every line about one frame, in time order.
pub fn frame_lines(dir: &Path, frame: u64) -> Result<FrameLines, InspectError> {
    // The frames the run has: a complete run's `frames`; an incomplete one's committed frames and
    // the one it stopped at.
    let incomplete = || -> Option<Value> {
        serde_json::from_str(&std::fs::read_to_string(dir.join(crate::rundir::INCOMPLETE)).ok()?).ok()
    };
    let last = crate::rundir::read_summary(dir)
        .ok()
        .and_then(|s| s["frames"].as_u64())
        .map(|n| n.saturating_sub(1))
        .or_else(|| incomplete().and_then(|s| s["frames_committed"].as_u64()));
    if let Some(last) = last
        && frame > last
    {
        return Err(InspectError::NoSuchFrame { frame, last });
    }
    let all = read_traces(dir)?;
    let start = all.first().map_or(0.0, |l| l.t);
    let lines = all
        .into_iter()
        .filter(|l| {
            field_u64(l, "frame") == Some(frame)
                || span_value(l, "frame", "frame").and_then(|v| v.as_u64()) == Some(frame)
                || (l.message == "close" && l.span.get("frame").and_then(Value::as_u64) == Some(frame))
        })
        .collect();
    Ok(FrameLines { start, lines })
}

/// The story of one joint in one frame (`inspect --frame N --joint J`): what its swarm found in
/// each round, what controllers commanded, how arbitration settled it, the vetoes of the frame,
/// the committed angles and how far the projection onto the plan moved them, and the value
/// `trajectory.csv` holds.
#[derive(Debug, Clone, Serialize)]
pub struct JointStory {
    /// The joint (`l_knee`, …).
    pub joint: String,
    /// The frame.
    pub frame: u64,
    /// The frame's step and phase (from its trace span), when traced.
    pub step: Option<u64>,
    /// `double` or `single`.
    pub phase: Option<String>,
    /// Each event of the story, in time order: `what` (search, command, arbitration, veto,
    /// commit, joint committed), seconds since the run started, and the event's fields.
    pub events: Vec<Value>,
    /// The joint's committed pitch and roll in `trajectory.csv` (or the partial one), degrees.
    pub csv_deg: Option<[f64; 2]>,
    /// The story in words.
    pub text: Vec<String>,
}

/// Why a joint's story cannot be told.
fn no_joint(joint: &str) -> InspectError {
    InspectError::NoSuchJoint { joint: joint.to_string() }
}

/// Builds [`JointStory`] for `joint` at `frame` of the run in `dir`.
pub fn joint_story(dir: &Path, frame: u64, joint: &str) -> Result<JointStory, InspectError> {
    let id =
        crate::model::joint::JointId::ALL.into_iter().find(|j| j.name() == joint).ok_or_else(|| no_joint(joint))?;
    let FrameLines { start, lines } = frame_lines(dir, frame)?;
    fn mine(l: &Line) -> Option<&str> {
        l.fields.get("joint").and_then(Value::as_str)
    }
    let num = |l: &Line, k: &str| l.fields.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
    let mut events = Vec::new();
    let mut text = Vec::new();
    let (mut step, mut phase) = (None, None);
    for l in &lines {
        step = step.or_else(|| span_value(l, "frame", "step").and_then(|v| v.as_u64()));
        phase = phase.or_else(|| span_value(l, "frame", "phase").and_then(|v| v.as_str().map(String::from)));
        let attempt = span_value(l, "search", "attempt").and_then(|v| v.as_u64()).or_else(|| field_u64(l, "attempt"));
        let what = match (l.message.as_str(), mine(l)) {
            ("best moves up the hierarchy", Some(j)) if j == joint => {
                text.push(format!(
                    "search{}: round {} — its swarm's best coordinates {}°, fitness {:.6}",
                    attempt.map(|a| format!(" (attempt {a})")).unwrap_or_default(),
                    field_u64(l, "round").unwrap_or(0),
                    l.fields.get("coords_deg").and_then(Value::as_str).unwrap_or("?"),
                    num(l, "fitness")
                ));
                "search"
            }
            ("arbitration", Some(j)) if j == joint => {
                text.push(format!(
                    "arbitration (attempt {}): {} ({}) — winner {}, losers {}; candidates (coordinates, rad) {}",
                    attempt.unwrap_or(0),
                    str_field(l, "settled"),
                    str_field(l, "reason"),
                    str_field(l, "winner"),
                    if str_field(l, "losers").is_empty() { "none".into() } else { str_field(l, "losers") },
                    str_field(l, "candidates")
                ));
                "arbitration"
            }
            (m, Some(j)) if j == joint && m.starts_with("command") => {
                text.push(format!("controller {}: {m} ({})", str_field(l, "controller"), str_field(l, "why")));
                "command"
            }
            ("veto", place) => {
                let at = match place {
                    Some(p) if p != "none" => format!(" at {p}"),
                    _ => String::new(),
                };
                let ours = if place == Some(joint) { " (this joint)" } else { "" };
                text.push(format!(
                    "veto (attempt {}, candidate {}): {}{at}{ours}, value {:.6}, margin {:.6} m",
                    attempt.unwrap_or(0),
                    field_u64(l, "candidate").unwrap_or(0),
                    str_field(l, "reason"),
                    num(l, "value"),
                    num(l, "margin")
                ));
                "veto"
            }
            ("joint committed", Some(j)) if j == joint => {
                let (p, r) = (num(l, "pitch_deg"), num(l, "roll_deg"));
                let (sp, sr) = (num(l, "searched_pitch_deg"), num(l, "searched_roll_deg"));
                text.push(format!("source: {}", str_field(l, "source")));
                if l.fields.get("projected").and_then(Value::as_bool) == Some(true) {
                    text.push(format!(
                        "projection: the coordinates gave pitch {sp:.4}°, roll {sr:.4}°; the COM particle moved the posture onto the plan, by {:+.4}° pitch, {:+.4}° roll",
                        p - sp,
                        r - sr
                    ));
                } else {
                    text.push("projection: none (the posture is committed as searched)".into());
                }
                text.push(format!("committed: pitch {p:.4}°, roll {r:.4}°"));
                "joint committed"
            }
            ("commit", _) => {
                text.push(format!(
                    "frame committed: margin {:.6} m{}",
                    num(l, "margin"),
                    if l.fields.get("held").and_then(Value::as_bool) == Some(true) { ", held" } else { "" }
                ));
                "commit"
            }
            ("search converged", _) => {
                text.push(format!(
                    "search converged (attempt {}): fitness by round {}",
                    attempt.unwrap_or(0),
                    str_field(l, "fitness_by_round")
                ));
                "search converged"
            }
            _ => continue,
        };
        let mut e = l.fields.clone();
        e.insert("what".into(), json!(what));
        e.insert("t_s".into(), json!(l.t - start));
        e.insert("role".into(), json!(l.role));
        events.push(Value::Object(e));
    }
    let csv_deg = csv_angles(dir, frame, id);
    match csv_deg {
        Some([p, r]) => text.push(format!("trajectory.csv: pitch {p}°, roll {r}°")),
        None => text.push("trajectory.csv: no row for this frame".into()),
    }
    if events.is_empty() {
        text.insert(0, "no trace lines for this joint: run with --trace debug to record its search and commit".into());
    }
    Ok(JointStory { joint: joint.to_string(), frame, step, phase, events, csv_deg, text })
}

/// The committed pitch and roll of `id` at `frame` in the run's trajectory (or the partial one).
fn csv_angles(dir: &Path, frame: u64, id: crate::model::joint::JointId) -> Option<[f64; 2]> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv"))
        .or_else(|_| std::fs::read_to_string(dir.join(crate::rundir::PARTIAL)))
        .ok()?;
    let mut rows = text.lines();
    let header: Vec<&str> = rows.next()?.split(',').collect();
    let col = |name: String| header.iter().position(|h| *h == name);
    let (pitch, roll) = (col(format!("{}_pitch", id.name())), col(format!("{}_roll", id.name())));
    let row: Vec<&str> =
        rows.map(|r| r.split(',').collect::<Vec<_>>()).find(|r| r.first() == Some(&frame.to_string().as_str()))?;
    let get = |c: Option<usize>| c.and_then(|c| row.get(c)).and_then(|v| v.parse::<f64>().ok());
    Some([get(pitch)?, get(roll).unwrap_or(0.0)])
}

/// The Chrome trace event document: a complete event per closed span and per agent phase, an
/// instant event per other line, one track (process) per agent process, the launcher left out.
pub fn chrome(dir: &Path) -> Result<Value, InspectError> {
    let lines = read_traces(dir)?;
    let t0 = lines.first().map(|l| l.t).unwrap_or(0.0);
    let us = |t: f64| ((t - t0) * 1e6).max(0.0);
    let mut events = Vec::new();
    let mut named = std::collections::BTreeSet::new();
    for l in lines.iter().filter(|l| l.role != "launcher" && l.role != "?") {
        if named.insert(l.pid) {
            events.push(json!({"name": "process_name", "ph": "M", "pid": l.pid, "tid": l.pid, "args": {"name": format!("{} ({})", l.role, l.pid)}}));
        }
        if l.message == "close" {
            let busy = l.fields.get("time.busy").and_then(Value::as_str).and_then(parse_duration).unwrap_or(0.0);
            let idle = l.fields.get("time.idle").and_then(Value::as_str).and_then(parse_duration).unwrap_or(0.0);
            let name = l.span.get("name").and_then(Value::as_str).unwrap_or("span");
            let dur = busy + idle;
            events.push(json!({"name": name, "ph": "X", "ts": us(l.t - dur), "dur": dur * 1e6, "pid": l.pid, "tid": l.pid, "args": l.span}));
        } else if l.message == "phase work" {
            let wall = l.fields.get("wall_us").and_then(Value::as_f64).unwrap_or(0.0) * 1e-6;
            let name = format!(
                "step {} {}",
                field_u64(l, "step").unwrap_or(0),
                l.fields.get("phase").and_then(Value::as_str).unwrap_or("")
            );
            events.push(json!({"name": name, "ph": "X", "ts": us(l.t - wall), "dur": wall * 1e6, "pid": l.pid, "tid": l.pid, "args": l.fields}));
        } else {
            events.push(json!({"name": l.message, "ph": "i", "s": "t", "ts": us(l.t), "pid": l.pid, "tid": l.pid, "args": l.fields}));
        }
    }
    Ok(json!({"traceEvents": events, "displayTimeUnit": "ms"}))
}

/// The report as text.
pub fn render(r: &Value) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "run {}  ({} trace lines)", r["run"].as_str().unwrap_or("?"), r["lines"]);
    let _ = writeln!(s, "\nsteps");
    let _ = writeln!(s, "  step  shift frames  swing frames  search rounds  length (m)  vetoes");
    for st in r["steps"].as_array().into_iter().flatten() {
        let vetoes =
            st["vetoes"].as_object().map(|m| m.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join(", "));
        let _ = writeln!(
            s,
            "  {:>4}  {:>12}  {:>12}  {:>13}  {:>10}  {}",
            st["step"],
            st["double_frames"].as_u64().unwrap_or(0),
            st["single_frames"].as_u64().unwrap_or(0),
            st["search_rounds"].as_u64().unwrap_or(0),
            st["length"].as_f64().map(|v| format!("{v:.4}")).unwrap_or_else(|| "-".into()),
            vetoes.unwrap_or_else(|| "none".into())
        );
    }
    let _ = writeln!(s, "\nvetoes: {}", r["vetoes"]);
    for v in r["veto_reasons"].as_array().into_iter().flatten() {
        let reason = v["reason"].as_str().unwrap_or("?");
        // Where: each veto's frame and the joint or sole point it names (the first dozen).
        let events: Vec<String> = r["veto_events"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|e| e["reason"].as_str() == Some(reason))
            .map(|e| match e["joint"].as_str().filter(|j| *j != "none") {
                Some(j) => format!("{} ({j})", e["frame"]),
                None => e["frame"].to_string(),
            })
            .collect();
        let more = if events.len() > 12 { format!(", … {} more", events.len() - 12) } else { String::new() };
        let shown = events.iter().take(12).cloned().collect::<Vec<_>>().join(", ");
        let _ = writeln!(s, "  {:<24} {:>5}  at frames {shown}{more}", reason, v["count"]);
    }
    render_arbitration(r, &mut s);
    let _ = writeln!(s, "\ntime per agent                 working (s)  waiting (s)  messages  pids");
    for (role, a) in r["agents"].as_object().into_iter().flatten() {
        let _ = writeln!(
            s,
            "  {:<28} {:>11.3}  {:>11.3}  {:>8}  {}",
            role,
            a["busy_s"].as_f64().or(a["walk_s"].as_f64()).unwrap_or(0.0),
            a["waiting_s"].as_f64().unwrap_or(0.0),
            a["messages"].as_f64().unwrap_or(0.0),
            a["pids"]
        );
    }
    if let Some(st) = r.get("stalled").filter(|v| !v.is_null()) {
        let _ = writeln!(
            s,
            "\nstalled: step {} ({}) did not finish within {} frames: {}",
            st["step"],
            st["phase"].as_str().unwrap_or("?"),
            st["frames"],
            st["diagnosis"].as_str().unwrap_or("?")
        );
    }
    let _ = writeln!(s, "\nrestarts: {}", r["restarts"].as_array().map(Vec::len).unwrap_or(0));
    for x in r["restarts"].as_array().into_iter().flatten() {
        let _ = writeln!(s, "  {} ({})", x["agent"].as_str().unwrap_or("?"), x["why"].as_str().unwrap_or("?"));
    }
    let _ = writeln!(s, "deadline misses: {}", r["deadline_misses"].as_array().map(Vec::len).unwrap_or(0));
    let _ = writeln!(s, "rejected messages: {}", r["rejected_messages"].as_array().map(Vec::len).unwrap_or(0));
    for x in r["rejected_messages"].as_array().into_iter().flatten().take(20) {
        let mut line = format!("  {} by {}", x["what"].as_str().unwrap_or("?"), x["by"].as_str().unwrap_or("?"));
        for k in ["agent", "service", "from", "kind", "reason"] {
            if !x[k].is_null() {
                let v = x[k].as_str().map(String::from).unwrap_or_else(|| x[k].to_string());
                line.push_str(&format!(", {k} {v}"));
            }
        }
        let _ = writeln!(s, "{line}");
    }
    s
}

/// The report's arbitration per joint and the controllers' rejected commands.
fn render_arbitration(r: &Value, s: &mut String) {
    let joints = r["arbitration"]["joints"].as_object().filter(|m| !m.is_empty());
    match joints {
        None => {
            let _ = writeln!(*s, "\narbitration: the joint swarms alone command every joint (no controllers)");
        }
        Some(joints) => {
            let counts = |v: &Value| {
                let mut kv: Vec<(String, u64)> = v
                    .as_object()
                    .map(|m| m.iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap_or(0))).collect())
                    .unwrap_or_default();
                kv.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
                let t = kv.iter().map(|(k, n)| format!("{k} {n}")).collect::<Vec<_>>().join(", ");
                if t.is_empty() { "-".to_string() } else { t }
            };
            let _ = writeln!(*s, "\narbitration per joint (decisions with more than one candidate)");
            for (joint, j) in joints {
                let _ = writeln!(*s, "  {joint:<8} {:>5} decisions", j["decisions"]);
                let _ = writeln!(*s, "           won by:  {}", counts(&j["wins"]));
                let _ = writeln!(*s, "           lost by: {}", counts(&j["losses"]));
                let _ = writeln!(*s, "           how:     {}", counts(&j["reasons"]));
            }
        }
    }
    for (name, c) in r["controllers"].as_object().into_iter().flatten() {
        let rejected = c["rejected"]
            .as_object()
            .map(|m| m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", "))
            .unwrap_or_else(|| "none".into());
        let disabled = if c["disabled"].as_bool() == Some(true) { "; disabled after repeated failures" } else { "" };
        let _ = writeln!(*s, "controller {name}: commands rejected: {rejected}{disabled}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lines of one message are those the whole trace holds with that message, and only
    /// those: a line that names the message in another field, or a near miss, is not one.
    #[test]
    fn the_lines_saying_a_message_are_the_whole_traces_lines_with_it() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("trace")).unwrap();
        let line = |t: u32, message: &str, error: &str| {
            format!(
                r#"{{"timestamp":"2026-12-21T10:00:00.{t:06}Z","level":"INFO","fields":{{"message":"{message}","error":"{error}"}},"target":"x","span":{{"name":"agent","role":"coordinator","pid":7,"run":"r"}},"spans":[{{"name":"agent","role":"coordinator","pid":7,"run":"r"}}]}}"#
            )
        };
        let text = [
            line(3, "walk failed", "a"),
            line(1, "commit", "walk failed"),
            line(2, "walk failed twice", "b"),
            line(4, "walk failed", "c"),
            "not json \"walk failed\"".to_string(),
        ]
        .join("\n");
        std::fs::write(dir.path().join("trace/coordinator.jsonl"), text).unwrap();
        let all: Vec<String> = read_traces(dir.path())
            .unwrap()
            .into_iter()
            .filter(|l| l.message == "walk failed")
            .map(|l| format!("{} {:?}", l.t, l.fields))
            .collect();
        let saying: Vec<String> = read_traces_saying(dir.path(), "walk failed")
            .unwrap()
            .into_iter()
            .map(|l| format!("{} {:?}", l.t, l.fields))
            .collect();
        assert_eq!(saying, all);
        assert_eq!(saying.len(), 2, "{saying:?}");
        assert!(saying[0].contains("\"a\"") && saying[1].contains("\"c\""), "{saying:?}");
    }
}
