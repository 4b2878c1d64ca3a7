//! The run configuration: the TOML schema (serde, `deny_unknown_fields`) and its validation into
//! the resolved parameters the engine uses ([`RunConfig`]).
//!
//! Every length a user may leave out defaults to a fraction of the walker's height, so one file
//! scales from a 0.40 m Bioloid to a 1.75 m human. Validation names the field, the value and what
//! was expected; nothing here does I/O except [`load`].

use std::path::Path;

mod describe;
mod error;
pub mod fields;
mod resolve;
mod run;
mod schema;
pub mod servo;

pub use describe::{describe, json_schema, no_effect};
pub use error::ConfigError;
pub use resolve::{effective, resolve};
pub use run::{
    Arbitration, ControllerSpec, Handover, MAX_CONTROLLERS, PARALLEL_REQUEST, Placement, RunConfig,
    SWARM_HELPER_PARTICLES, SwarmParams, handed_plan_taken, handed_plan_unused, handover, receive_handover,
};
pub use schema::{
    ArbitrationConfig, ConfigFile, ControllerConfig, GaitConfig, JointLimitsDeg, LaunchConfig, Pinning,
    StabilityConfig, StabilityModel, SwarmConfig, WalkerConfig,
};

/// The name that stands for the built-in default walk ([`BUILTIN_WALK`]) where a path is expected:
/// what `iziman run` uses when no `config/walk.toml` is at hand.
pub const BUILTIN: &str = "builtin:walk.toml";

/// The shipped default walk, `config/walk.toml`, built into the binary.
pub const BUILTIN_WALK: &str = include_str!("../../config/walk.toml");

/// The text of a configuration file ([`BUILTIN`] gives the built-in walk).
fn read(path: &Path) -> Result<String, ConfigError> {
    if path == Path::new(BUILTIN) {
        return Ok(BUILTIN_WALK.to_string());
    }
    read_small(path, MAX_CONFIG_BYTES, "a configuration is a TOML file of a few kilobytes")
        .map_err(|source| ConfigError::Io { path: path.display().to_string(), source })
}

/// The most a configuration file may hold, bytes: the shipped ones are about 1 kB, `iziman
/// config`'s output, every field with its comment, about 20 kB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Reads a small text file whole, refusing one of more than `limit` bytes (`what` says what was
/// expected) instead of reading on without end: `/dev/zero`, a pipe that never closes, or the
/// wrong file given by mistake.
pub fn read_small(path: &Path, limit: u64, what: &str) -> std::io::Result<String> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("more than {} MiB: {what}", limit as f64 / (1u64 << 20) as f64),
        ));
    }
    String::from_utf8(bytes)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("not UTF-8 text ({e})")))
}

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<RunConfig, ConfigError> {
    load_with(path, &[])
}

/// Reads a configuration file, applies `--set KEY=VALUE` overrides (in order), and validates the
/// result.
pub fn load_with(path: &Path, overrides: &[String]) -> Result<RunConfig, ConfigError> {
    parse_with(&read(path)?, &path.display().to_string(), overrides)
}

/// The file as written, overrides applied, not yet checked against the schema: what the user
/// set (for `iziman config`'s defaults and the no-effect warnings).
pub fn given_with(path: &Path, overrides: &[String]) -> Result<(toml::Table, ConfigFile), ConfigError> {
    let origin = path.display().to_string();
    table_with(&read(path)?, &origin, overrides)
}

fn table_with(text: &str, origin: &str, overrides: &[String]) -> Result<(toml::Table, ConfigFile), ConfigError> {
    let parse_error = |path: String| {
        move |e: toml::de::Error| ConfigError::Parse { path, message: e.to_string().trim_end().to_string() }
    };
    let mut table: toml::Table = toml::from_str(text).map_err(parse_error(origin.to_string()))?;
    for o in overrides {
        apply_override(&mut table, o)?;
    }
    // Without overrides the text itself is parsed again, so that errors point at its lines.
    let file: ConfigFile = if overrides.is_empty() {
        toml::from_str(text).map_err(parse_error(origin.to_string()))?
    } else {
        table.clone().try_into().map_err(parse_error(format!("{origin} with --set")))?
    };
    Ok((table, file))
}

/// [`parse`] with overrides: each `KEY=VALUE` sets the dotted key (`gait.steps=4`,
/// `walker.limits.knee_pitch=[0, 120]`, tables created as needed) to the value read as TOML, or as
/// a string when it is not TOML (`stability.model=zmp`). The result is validated as a file would be.
pub fn parse_with(text: &str, origin: &str, overrides: &[String]) -> Result<RunConfig, ConfigError> {
    resolve(table_with(text, origin, overrides)?.1)
}

fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let fail = |why: String| ConfigError::Override { arg: arg.to_string(), why };
    let (key, value) = arg.split_once('=').ok_or_else(|| fail("expected KEY=VALUE, e.g. gait.steps=4".into()))?;
    let path: Vec<&str> = key.trim().split('.').map(str::trim).collect();
    if path.iter().any(|p| p.is_empty()) {
        return Err(fail(format!("{key:?} is not a dotted key such as gait.steps")));
    }
    let value = value.trim();
    let value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let (last, tables) = path.split_last().expect("a key has at least one part");
    let mut here = table;
    for (i, part) in tables.iter().enumerate() {
        let entry = here.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        here = entry.as_table_mut().ok_or_else(|| fail(format!("{} is not a table", path[..=i].join("."))))?;
    }
    here.insert(last.to_string(), value);
    Ok(())
}

/// Parses and validates configuration text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<RunConfig, ConfigError> {
    let file: ConfigFile = toml::from_str(text)
        .map_err(|e| ConfigError::Parse { path: origin.to_string(), message: e.to_string().trim_end().to_string() })?;
    resolve(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        let c = parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n", "t").unwrap();
        assert!((c.walker.foot_breadth - 0.022).abs() < 1e-12);
        assert!((c.gait.min_margin - 0.0022).abs() < 1e-12);
        assert_eq!(c.swarm.iterations_per_round(), 5);
    }

    #[test]
    fn errors_name_field_and_value() {
        let e = parse("[walker]\nheight_m = -1.0\nmass_kg = 1.7\n", "t").unwrap_err().to_string();
        assert!(e.contains("walker.height_m") && e.contains("-1"), "{e}");
        let e =
            parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[swarm]\nparticles = 0\n", "t").unwrap_err().to_string();
        assert!(e.contains("swarm.particles") && e.contains('0'), "{e}");
        let e = parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\nwings = 2\n", "t").unwrap_err().to_string();
        assert!(e.contains("wings"), "{e}");
        let e = parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[gait]\nstep_length_m = 0.5\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("gait.step_length_m") && e.contains("0.5"), "{e}");
    }

    /// Any value of any numeric field is either refused naming that field, or gives a
    /// configuration every later stage can use without panicking (durations, the model): every
    /// field against every edge value.
    #[test]
    fn any_value_of_any_field_is_refused_or_usable() {
        for (table, key) in FIELDS {
            for value in VALUES {
                let text = if table == "walker" {
                    let other = if key == "height_m" { "mass_kg = 1.7" } else { "height_m = 0.4" };
                    format!("[walker]\n{other}\n{key} = {value}\n")
                } else {
                    format!("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[{table}]\n{key} = {value}\n")
                };
                match parse(&text, "t") {
                    Ok(c) => {
                        assert!(std::time::Duration::try_from_secs_f64(c.launch.restart_window_s).is_ok(), "{text}");
                        let m = c.model();
                        assert!(m.stance_height.is_finite() && m.ik_reach > 0.0, "{text}");
                        assert!(c.gait.dt >= 1e-3 && c.walker.height >= 0.05 && c.walker.mass >= 0.01, "{text}");
                    }
                    // The field itself, or the one its value makes impossible (`swarm.rounds`
                    // past `swarm.iterations`); a value TOML cannot hold is a parse error naming
                    // the line.
                    Err(ConfigError::Invalid { field, .. }) => {
                        assert!(field.contains('.') || field == "controller", "{table}.{key} = {value}: {field}")
                    }
                    Err(ConfigError::Parse { message, .. }) => assert!(!message.is_empty()),
                    Err(e) => panic!("{table}.{key} = {value}: {e}"),
                }
            }
        }
    }

    /// The numeric fields of the schema, by table.
    const FIELDS: [(&str, &str); 21] = [
        ("walker", "height_m"),
        ("walker", "mass_kg"),
        ("gait", "steps"),
        ("gait", "step_length_m"),
        ("gait", "clearance_m"),
        ("gait", "dt_s"),
        ("gait", "min_margin_m"),
        ("gait", "max_joint_speed_deg_s"),
        ("gait", "stance_knee_deg"),
        ("gait", "max_phase_frames"),
        ("gait", "max_retries"),
        ("swarm", "particles"),
        ("swarm", "iterations"),
        ("swarm", "rounds"),
        ("swarm", "c1"),
        ("swarm", "chi"),
        ("launch", "restart_window_s"),
        ("launch", "deadline_ms"),
        ("launch", "grace_ms"),
        ("launch", "spin_us"),
        ("stability", "gravity_m_s2"),
    ];

    /// Values at and beyond every edge: zero, negative, subnormal, huge, infinite, not a number.
    const VALUES: [&str; 14] = [
        "0",
        "-1",
        "1",
        "0.5",
        "40",
        "5e-324",
        "1e-300",
        "1e-9",
        "1e20",
        "1.7976931348623157e308",
        "inf",
        "-inf",
        "nan",
        "18446744073709551615",
    ];
}
