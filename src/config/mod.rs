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
pub(crate) use resolve::walker;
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

/// What the user gave: the file as written with the `--set` overrides applied, not yet checked
/// against the schema (for `iziman config`'s defaults, the no-effect warnings and
/// [`resolve_given`]).
#[derive(Debug, Clone)]
pub struct Given {
    /// The file's table, overrides applied.
    pub table: toml::Table,
    /// Each override's dotted key, in order, with the value the file had there before it (`None`:
    /// the file left it to its default).
    pub overridden: Vec<(String, Option<toml::Value>)>,
}

/// The file as written, overrides applied ([`Given`]), and the same parsed.
pub fn given_with(path: &Path, overrides: &[String]) -> Result<(Given, ConfigFile), ConfigError> {
    let origin = path.display().to_string();
    table_with(&read(path)?, &origin, overrides)
}

fn table_with(text: &str, origin: &str, overrides: &[String]) -> Result<(Given, ConfigFile), ConfigError> {
    let parse_error = |path: String| {
        move |e: toml::de::Error| ConfigError::Parse { path, message: e.to_string().trim_end().to_string() }
    };
    let mut table: toml::Table = toml::from_str(text).map_err(parse_error(origin.to_string()))?;
    let mut overridden = Vec::new();
    for o in overrides {
        overridden.push(apply_override(&mut table, o)?);
    }
    // Without overrides the text itself is parsed again, so that errors point at its lines.
    let file: ConfigFile = if overrides.is_empty() {
        toml::from_str(text).map_err(parse_error(origin.to_string()))?
    } else {
        table.clone().try_into().map_err(parse_error(format!("{origin} with --set")))?
    };
    Ok((Given { table, overridden }, file))
}

/// Walks of at most this many steps have their refusals traced to a field the user set
/// ([`resolve_given`]): each field tried may plan the walk again (the default walk in about 10 ms).
const BLAME_MAX_STEPS: usize = 100;

/// At most this many of the user's fields are tried by [`resolve_given`].
const BLAME_MAX_FIELDS: usize = 32;

/// [`resolve`] a configuration the user gave as `given` (the file as written, the `--set`
/// overrides applied) and `file` (the same, parsed). A refusal names what breaks, which may be a field the user never
/// set (a joint limit the planned walk needs more of, the speed derived from the body, the sum of
/// the mass fractions): then the fields the user did set in `[walker]`, `[gait]` and
/// `[stability]` are put back to their defaults one at a time — the `--set` overrides first,
/// then the file's fields unless the refusal already names one of them — and the first that makes
/// the configuration valid leads the refusal (`invalid gait.clearance_m 0.015: …`), what breaks
/// after it.
pub fn resolve_given(given: &Given, file: ConfigFile) -> Result<RunConfig, ConfigError> {
    let steps = file.gait.steps;
    match resolve::resolve_marked(file) {
        Ok(cfg) => Ok(cfg),
        Err((e, plan)) if steps <= BLAME_MAX_STEPS => Err(blame(given, e, plan)),
        Err((e, _)) => Err(e),
    }
}

/// Refusal `e` led by the field the user set whose default makes the configuration valid
/// ([`resolve_given`]); `plan` says `e` is the planned walk's.
fn blame(given: &Given, e: ConfigError, plan: bool) -> ConfigError {
    let ConfigError::Invalid { field, value, expected } = &e else { return e };
    let ours = |key: &str| ["walker.", "gait.", "stability."].iter().any(|s| key.starts_with(s));
    let overridden = |key: &str| given.overridden.iter().any(|(k, _)| k == key);
    if overridden(field) {
        return e;
    }
    let mut set = Vec::new();
    leaves(&given.table, "", &mut set);
    set.retain(|(key, _)| ours(key));
    let named = set.iter().any(|(key, _)| key == field);
    // The overrides first (the user's latest word), each undone: the file's value back, or the
    // default where the file had none. Then, unless the refusal names one already, each of the
    // file's fields put back to its default.
    let mut tries: Vec<(&str, &str, Option<&toml::Value>)> = Vec::new();
    for (key, before) in given.overridden.iter().rev().filter(|(k, _)| ours(k)) {
        if let Some((_, written)) = set.iter().find(|(k, _)| k == key)
            && !tries.iter().any(|(k, ..)| k == key)
        {
            tries.push((key, written, before.as_ref()));
        }
    }
    if !named {
        tries.extend(set.iter().filter(|(k, _)| !overridden(k)).map(|(k, w)| (k.as_str(), w.as_str(), None)));
    }
    for (key, written, before) in tries.into_iter().take(BLAME_MAX_FIELDS) {
        let mut other = given.table.clone();
        put_leaf(&mut other, key, before.cloned());
        let Ok(file) = other.try_into::<ConfigFile>() else { continue };
        if resolve::resolve_marked(file).is_ok() {
            let valid = if plan { "the walk plans" } else { "the configuration is valid" };
            let back = match before {
                Some(v) => format!("as the file has it ({v})"),
                None => "at its default".to_string(),
            };
            return ConfigError::Invalid {
                field: key.to_string(),
                value: written.to_string(),
                expected: format!("{field} {value}: {expected} (with {key} {back} {valid})"),
            };
        }
    }
    e
}

/// Every value of `table` that is not a table, with its dotted key, in the table's order (arrays,
/// such as joint limits, are values).
fn leaves(table: &toml::Table, prefix: &str, out: &mut Vec<(String, String)>) {
    for (k, v) in table {
        let key = format!("{prefix}{k}");
        match v {
            toml::Value::Table(t) => leaves(t, &format!("{key}."), out),
            v => out.push((key, v.to_string())),
        }
    }
}

/// Sets the value at dotted `key` of `table` to `value`, or removes it for `None`.
fn put_leaf(table: &mut toml::Table, key: &str, value: Option<toml::Value>) {
    let mut parts: Vec<&str> = key.split('.').collect();
    let Some(last) = parts.pop() else { return };
    let mut here = table;
    for p in parts {
        match here.get_mut(p) {
            Some(toml::Value::Table(t)) => here = t,
            _ => return,
        }
    }
    match value {
        Some(v) => here.insert(last.to_string(), v),
        None => here.remove(last),
    };
}

/// [`parse`] with overrides: each `KEY=VALUE` sets the dotted key (`gait.steps=4`,
/// `walker.limits.knee_pitch=[0, 120]`, tables created as needed) to the value read as TOML, or as
/// a string when it is not TOML (`stability.model=zmp`). The result is validated as a file would be.
pub fn parse_with(text: &str, origin: &str, overrides: &[String]) -> Result<RunConfig, ConfigError> {
    let (given, file) = table_with(text, origin, overrides)?;
    resolve_given(&given, file)
}

/// Applies one override; returns its dotted key and the value it replaced.
fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(String, Option<toml::Value>), ConfigError> {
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
    let before = here.insert(last.to_string(), value);
    Ok((path.join("."), before))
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

    const WALK: &str = include_str!("../../config/walk.toml");

    fn field_of(overrides: &[&str]) -> (String, String) {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        match parse_with(WALK, "walk.toml", &o) {
            Err(ConfigError::Invalid { field, expected, .. }) => (field, expected),
            other => panic!("{overrides:?}: {other:?}"),
        }
    }

    #[test]
    fn steps_too_fast_for_the_walker_are_told_the_speed_at_which_they_plan() {
        // Shorter steps at the default speed come faster, and the ZMP leaves its margin: the
        // refusal names the fastest speed at which these steps plan, found by planning them.
        let (field, expected) = field_of(&["gait.step_length_m=0.048"]);
        assert_eq!(field, "gait.step_length_m");
        let speed: f64 = expected
            .split("these steps plan at gait.speed_m_s = ")
            .nth(1)
            .and_then(|rest| rest.split(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no speed in: {expected}"));
        assert!((0.1..0.199).contains(&speed), "{expected}");
        let at = |v: f64| {
            parse_with(WALK, "walk.toml", &["gait.step_length_m=0.048".into(), format!("gait.speed_m_s={v:.3}")])
        };
        assert!(at(speed).is_ok(), "{speed}: {:?}", at(speed).err());
        // A thousandth faster is refused: the printed speed is the fastest to that precision.
        match at(speed + 0.001) {
            Err(ConfigError::Invalid { field, expected, .. }) => {
                assert_eq!(field, "gait.speed_m_s");
                assert!(expected.contains("too fast for this walker"), "{expected}");
            }
            other => panic!("{other:?}"),
        }
        // A swing too high for the ZMP is not helped by walking slower, and the refusal says so.
        let (_, expected) = field_of(&["gait.clearance_m=0.015"]);
        assert!(expected.contains("no slower walk down to 0.0"), "{expected}");
        assert!(expected.contains("m/s plans these steps either: change the steps"), "{expected}");
    }

    #[test]
    fn a_refusal_is_led_by_the_field_the_user_set_that_causes_it() {
        // The swing's clearance takes the ZMP out of its margin: the override leads.
        let (field, expected) = field_of(&["gait.clearance_m=0.015"]);
        assert_eq!(field, "gait.clearance_m");
        assert!(expected.starts_with("gait.speed_m_s 0.199: too fast for this walker"), "{expected}");
        assert!(expected.ends_with("(with gait.clearance_m at its default the walk plans)"), "{expected}");
        // A later override undone gives the earlier one back, not the default.
        let (field, expected) = field_of(&["gait.clearance_m=0.011", "gait.clearance_m=0.015"]);
        assert_eq!(field, "gait.clearance_m");
        assert!(expected.ends_with("(with gait.clearance_m as the file has it (0.011) the walk plans)"), "{expected}");
        // A rule that is not the plan's: the sum of the mass fractions.
        let (field, expected) = field_of(&["walker.masses.foot=0.0087"]);
        assert_eq!(field, "walker.masses.foot");
        assert!(expected.contains("walker.masses sum 0.9884") && expected.ends_with("the configuration is valid)"));
        // The refusal already names the override: left as it is.
        let (field, _) = field_of(&["walker.limits.ankle_pitch=[-50, 25]"]);
        assert_eq!(field, "walker.limits.ankle_pitch");
        // Past BLAME_MAX_STEPS the refusal is not traced (each try would plan the long walk again).
        let (field, _) = field_of(&["gait.clearance_m=0.015", &format!("gait.steps={}", BLAME_MAX_STEPS + 1)]);
        assert_eq!(field, "gait.speed_m_s");
    }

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
