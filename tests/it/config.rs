//! `iziman config`: the effective configuration as commented TOML, its round trip, the schema,
//! and the warnings for values the chosen model never reads.

use crate::{iziman, run_walk};

fn config_text(args: &[&str]) -> (String, String) {
    let mut all = vec!["config"];
    all.extend_from_slice(args);
    let o = iziman(&all);
    assert!(o.status.success(), "iziman {all:?}: {}", String::from_utf8_lossy(&o.stderr));
    (String::from_utf8(o.stdout).unwrap(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// The printed configuration, run as a file, gives the walk of the file it came from (with its
/// overrides), byte for byte; and printing it again gives the same text.
#[test]
fn the_printed_configuration_walks_the_same_walk() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["walk", "human", "human-plain", "paper", "classical"] {
        let config = format!("config/{name}.toml");
        let (text, warnings) = config_text(&[&config, "--set", "gait.steps=2"]);
        assert!(warnings.is_empty(), "{name}: {warnings}");
        let printed = dir.path().join(format!("{name}.toml"));
        std::fs::write(&printed, &text).unwrap();
        let (again, _) = config_text(&[printed.to_str().unwrap()]);
        assert_eq!(strip_defaults(&again), strip_defaults(&text), "{name}: printing is not a fixed point");
        let (a, b) = (dir.path().join(format!("{name}-a")), dir.path().join(format!("{name}-b")));
        let quiet = ["--quiet", "--no-plots", "--trace", "off", "--in-process"];
        let mut with_set = vec!["--set", "gait.steps=2"];
        with_set.extend_from_slice(&quiet);
        run_walk(&config, &a, &with_set);
        run_walk(printed.to_str().unwrap(), &b, &quiet);
        let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
        assert_eq!(read(&a), read(&b), "{name}: the printed configuration walks differently");
    }
}

/// The second print marks nothing as a default (every field is in the file): compare the rest.
fn strip_defaults(text: &str) -> String {
    text.lines().map(|l| l.trim_end_matches("  # (default)")).collect::<Vec<_>>().join("\n")
}

/// Every field comes with what it does, its range or its choices, and whether it is a default.
#[test]
fn every_field_has_its_description_range_and_default_mark() {
    let (text, _) = config_text(&["config/human.toml"]);
    for expected in [
        "# range: from 0.05 to 5 m\nheight_m = 1.75\n",
        "# range: from 1 to 100000 particles\nparticles = 20\n",
        "# range: from 0 to 4\nc1 = 1.49618  # (default)\n",
        "# one of: \"static\", \"zmp\", \"planned\"\nmodel = \"planned\"",
        "[walker.limits]\n",
        "# Knee flexion, 0 = straight.\n# range: from -180 to 180 degrees;",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in\n{text}");
    }
    // Users have the project's docs, not the contract it was built to.
    assert!(!text.contains("GAIT.md"), "the reference points at a file users do not have");
    // A default derived from the body (0.02 · √(h / 1.75 m) at 1.75 m): the value a run uses.
    assert!(text.contains("\ndt_s = 0.02  # (default)\n"), "{text}");
    let lines: Vec<&str> = text.lines().collect();
    for (i, l) in lines.iter().enumerate() {
        if !l.starts_with('#') && !l.starts_with('[') && l.contains(" = ") {
            assert!(lines[i - 1].starts_with("# "), "no description above {l:?}");
        }
    }
}

#[test]
fn the_schema_is_json_schema_with_the_descriptions() {
    let (text, _) = config_text(&["--schema"]);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["$schema"], "https://json-schema.org/draft/2020-12/schema");
    let steps = &v["$defs"]["GaitConfig"]["properties"]["steps"];
    assert!(steps["description"].as_str().unwrap().starts_with("Number of steps"), "{steps}");
}

/// A value the chosen model never reads is warned about (naming the field and why), on `run` and
/// on `config`; the printed configuration keeps it as a comment.
#[test]
fn values_without_effect_are_warned_about() {
    let (text, warnings) = config_text(&["config/paper.toml", "--set", "gait.speed_m_s=0.3"]);
    assert!(
        warnings.contains("warning: gait.speed_m_s has no effect under stability.model = \"static\""),
        "{warnings}"
    );
    assert!(text.contains("# speed_m_s = 0.3  # no effect under stability.model = \"static\""), "{text}");
    // The push-off of rolling feet, without the imitation term that rolls them.
    let (_, warnings) = config_text(&["config/human-plain.toml", "--set", "gait.toe_off_share=0.7"]);
    assert!(warnings.contains("warning: gait.toe_off_share has no effect with gait.imitation = 0"), "{warnings}");
    let (_, warnings) = config_text(&["config/human.toml"]);
    assert!(!warnings.contains("toe_off_share"), "{warnings}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w");
    let o = iziman(&[
        "run",
        "config/paper.toml",
        "--set",
        "gait.speed_m_s=0.3",
        "--set",
        "gait.steps=1",
        "--out",
        out.to_str().unwrap(),
        "--in-process",
        "-q",
        "--no-plots",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.matches("has no effect").count(), 1, "{err}");
}

#[test]
fn a_bad_configuration_is_refused_by_config_too() {
    let o = iziman(&["config", "config/walk.toml", "--set", "gait.imitation=2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("gait.imitation") && err.contains("from 0 to 1"), "{err}");
    assert!(o.stdout.is_empty());
}

/// The fenced blocks of README.md and docs/*.md: fenced blocks between "```lang" and "```".
fn fenced_blocks() -> Vec<(String, String, String)> {
    let mut files = vec![crate::root().join("README.md")];
    for e in std::fs::read_dir(crate::root().join("docs")).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "md") {
            files.push(e.path());
        }
    }
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let mut lines = text.lines();
        while let Some(l) = lines.next() {
            if let Some(lang) = l.trim_start().strip_prefix("```") {
                let body: Vec<&str> = lines.by_ref().take_while(|l| !l.trim_start().starts_with("```")).collect();
                out.push((f.display().to_string(), lang.trim().to_string(), body.join("\n")));
            }
        }
    }
    out
}

/// Every TOML block of the docs is configuration that loads (a fragment joined to the default
/// walk), and every `iziman` command in their shell blocks is a real subcommand with real flags.
#[test]
fn the_docs_code_blocks_work() {
    let blocks = fenced_blocks();
    assert!(blocks.iter().any(|(_, l, _)| l == "toml") && blocks.iter().any(|(_, l, _)| l == "sh"));
    for (file, lang, body) in &blocks {
        match lang.as_str() {
            "toml" => {
                let text = if body.contains("[walker]") {
                    body.clone()
                } else {
                    format!("{}\n{body}\n", iziman::config::BUILTIN_WALK)
                };
                if let Err(e) = iziman::config::parse(&text, file) {
                    panic!("{file}: a TOML block does not load: {e}\n{body}");
                }
            }
            "sh" => {
                for line in body.lines() {
                    let words: Vec<&str> = line.split('#').next().unwrap().split_whitespace().collect();
                    let Some(at) = words.iter().position(|w| *w == "iziman" || w.ends_with("/iziman") || *w == "--")
                    else {
                        continue;
                    };
                    if words[at] == "--" && !line.contains("cargo run") {
                        continue;
                    }
                    let Some(sub) = words.get(at + 1) else { continue };
                    // The subcommand and its flags, with `--help` instead of running it.
                    let flags: Vec<&str> = words[at + 2..].iter().copied().filter(|w| w.starts_with("--")).collect();
                    let help = iziman(&[sub, "--help"]);
                    assert!(help.status.success(), "{file}: `{line}`: no subcommand {sub}");
                    let text = String::from_utf8_lossy(&help.stdout);
                    for f in &flags {
                        let name = f.split('=').next().unwrap();
                        assert!(text.contains(name), "{file}: `{line}`: {sub} has no {name}");
                    }
                }
            }
            _ => {}
        }
    }
}
