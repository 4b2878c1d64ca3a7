//! `iziman inspect`.

use std::path::Path;

use crate::cli::failure::Failure;
use crate::tools::inspect::{self, InspectError};

/// `iziman inspect DIR [--frame N [--joint J]] [--json] [--chrome FILE]`.
pub(super) fn inspect(
    dir: &Path,
    frame: Option<u64>,
    joint: Option<&str>,
    json: bool,
    chrome: Option<&Path>,
) -> Result<bool, Failure> {
    let input = |e: InspectError| Failure::Input(e.into());
    if let Some(path) = chrome {
        let doc = inspect::chrome(dir).map_err(input)?;
        crate::cli::output::write_user_file("--chrome", path, "trace.json", doc.to_string().as_bytes())?;
        return Ok(true);
    }
    if let (Some(n), Some(j)) = (frame, joint) {
        let story = inspect::joint_story(dir, n, j).map_err(input)?;
        if json {
            outln!("{}", serde_json::to_string_pretty(&story).map_err(|e| Failure::Run(e.into()))?);
        } else {
            let at = match (story.step, &story.phase) {
                (Some(s), Some(p)) => format!(" (step {s}, {p} support)"),
                _ => String::new(),
            };
            outln!("{j} at frame {n}{at}:");
            for line in &story.text {
                outln!("  {line}");
            }
        }
        return Ok(true);
    }
    if let Some(n) = frame {
        let fl = inspect::frame_lines(dir, n).map_err(input)?;
        if json {
            outln!("{}", serde_json::to_string_pretty(&fl.lines).map_err(|e| Failure::Run(e.into()))?);
        } else {
            // Times from the run's first trace line; the role column as wide as its longest name.
            let width = fl.lines.iter().map(|l| l.role.len()).max().unwrap_or(8);
            outln!("{:>12}  {:<width$}  event", "time (ms)", "agent");
            for l in &fl.lines {
                let what = if l.message == "close" {
                    format!(
                        "end of {} {}",
                        l.span.get("name").and_then(|v| v.as_str()).unwrap_or("span"),
                        serde_json::Value::Object(l.fields.clone())
                    )
                } else {
                    format!("{} {}", l.message, serde_json::Value::Object(l.fields.clone()))
                };
                outln!("{:>12.3}  {:<width$}  {}", (l.t - fl.start) * 1e3, l.role, what);
            }
            outln!("{} lines for frame {n}", fl.lines.len());
        }
        return Ok(true);
    }
    let r = inspect::report(dir).map_err(input)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&r).map_err(|e| Failure::Run(e.into()))?);
    } else {
        out!("{}", inspect::render(&r));
    }
    Ok(true)
}
