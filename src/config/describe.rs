//! The configuration reference: the effective configuration as commented TOML (`iziman config`),
//! each field with its description (the schema's own doc comments, through `schemars`), its range
//! ([`super::fields::BOUNDS`], the table the validation checks) and whether the value is a default;
//! and the values a file sets that the chosen model never reads.

use serde_json::Value as Json;

use crate::config::fields;
use crate::config::schema::{ConfigFile, StabilityModel};
use crate::search::pso::PsoVariant;

/// The JSON Schema of the configuration file (draft 2020-12), descriptions included.
pub fn json_schema() -> Json {
    serde_json::to_value(schemars::schema_for!(ConfigFile)).unwrap_or(Json::Null)
}

/// `effective` (every default filled in, [`super::effective`]) as TOML with a comment above every
/// field. `given` is the table the user wrote (file and overrides): fields it leaves out are
/// marked `(default)`. The text loads back as the same configuration.
pub fn describe(effective: &ConfigFile, given: &toml::Table) -> String {
    let schema = json_schema();
    let table = match toml::Table::try_from(effective) {
        Ok(t) => t,
        Err(e) => return format!("# cannot write the configuration as TOML: {e}\n"),
    };
    let mut out = String::from(
        "# The effective iziman configuration: every field with the value the run uses, its range and\n\
         # what it does. Fields marked (default) were not in the file; this text loads as the same\n\
         # configuration (iziman run THIS_FILE gives the same walk).\n",
    );
    let root = Node { schema: &schema, at: &schema };
    let unread = unread(effective);
    emit_table(&mut out, &root, &table, &[], "", &Emit { given, unread: &unread });
    out
}

/// A place in the schema: the root (for `$ref`s) and the node at hand.
#[derive(Clone, Copy)]
struct Node<'a> {
    schema: &'a Json,
    at: &'a Json,
}

impl<'a> Node<'a> {
    /// Follows a `$ref` to its definition.
    fn resolved(self) -> Self {
        match self.at.get("$ref").and_then(Json::as_str).and_then(|r| r.strip_prefix("#/$defs/")) {
            Some(name) => Node { schema: self.schema, at: &self.schema["$defs"][name] },
            None => self,
        }
    }

    /// The property `key` of this object (or of the items of this array).
    fn property(self, key: &str) -> Option<Self> {
        let here = self.resolved();
        let obj = if here.at.get("items").is_some() { Node { at: &here.at["items"], ..here }.resolved() } else { here };
        // A map (`[servo]`, `[launch.joints]`): every key has the schema of its values.
        obj.at
            .get("properties")
            .and_then(|p| p.get(key))
            .or_else(|| obj.at.get("additionalProperties").filter(|a| a.is_object()))
            .map(|at| Node { schema: self.schema, at })
    }

    fn description(self) -> Option<&'a str> {
        self.at.get("description").and_then(Json::as_str).or_else(|| self.resolved().at.get("description")?.as_str())
    }
}

/// Writes `table` (at `path` of the file; `prefix` is the dotted name its keys have in
/// [`fields::BOUNDS`], `controller` for the items of `[[controller]]`).
struct Emit<'a> {
    given: &'a toml::Table,
    unread: &'a [(String, String)],
}

fn emit_table(out: &mut String, node: &Node, table: &toml::Table, path: &[&str], prefix: &str, e: &Emit) {
    let (given, unread) = (e.given, e.unread);
    let is_sub = |v: &toml::Value| {
        matches!(v, toml::Value::Table(_))
            || matches!(v, toml::Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_table()))
    };
    // Scalars and arrays first (TOML puts a table's own keys before its sub-tables).
    for (key, value) in table.iter().filter(|(_, v)| !is_sub(v)) {
        let mut full: Vec<&str> = path.to_vec();
        full.push(key);
        let child = node.property(key);
        comment(out, child.and_then(Node::description));
        let dotted = if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") };
        if let Some(b) = fields::bound(&dotted) {
            out.push_str(&format!("# range: {}\n", b.text()));
        } else if let Some(names) = child.map(choices).filter(|c| !c.is_empty()) {
            out.push_str(&format!("# one of: {}\n", names.join(", ")));
        }
        let default = if lookup(given, &full).is_none() { "  # (default)" } else { "" };
        match unread.iter().find(|(k, _)| *k == dotted) {
            // Written as a comment: the model never reads it (and a run would warn).
            Some((_, why)) => out.push_str(&format!("# {} = {value}  # no effect {why}\n\n", quoted_key(key))),
            None => out.push_str(&format!("{} = {value}{default}\n\n", quoted_key(key))),
        }
    }
    for (key, value) in table.iter().filter(|(_, v)| is_sub(v)) {
        let mut full: Vec<&str> = path.to_vec();
        full.push(key);
        let child = node.property(key);
        let header = full.iter().map(|k| quoted_key(k)).collect::<Vec<_>>().join(".");
        match value {
            toml::Value::Table(t) => {
                out.push_str(&format!("[{header}]\n"));
                comment(out, child.and_then(Node::description));
                out.push('\n');
                let here = child.unwrap_or(Node { schema: node.schema, at: &Json::Null });
                let prefix = if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") };
                emit_table(out, &here, t, &full, &prefix, e);
            }
            toml::Value::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    out.push_str(&format!("[[{header}]]\n"));
                    comment(out, child.and_then(Node::description));
                    out.push('\n');
                    let here = child.unwrap_or(Node { schema: node.schema, at: &Json::Null });
                    let given_item = given_array_item(given, &full, i);
                    if let Some(t) = item.as_table() {
                        emit_table(out, &here, t, &[], key, &Emit { given: &given_item, unread });
                    }
                }
            }
            _ => {}
        }
    }
}

/// The `i`-th table of the array at `path` in the user's table (empty when absent).
fn given_array_item(given: &toml::Table, path: &[&str], i: usize) -> toml::Table {
    lookup(given, path).and_then(|v| v.as_array()?.get(i)?.as_table().cloned()).unwrap_or_default()
}

/// The values an enumeration accepts (`"static"`, …), from `enum` or from `oneOf` constants.
fn choices(node: Node) -> Vec<String> {
    let n = node.resolved().at;
    if let Some(e) = n.get("enum").and_then(Json::as_array) {
        return e.iter().map(Json::to_string).collect();
    }
    n.get("oneOf")
        .and_then(Json::as_array)
        .map(|alts| alts.iter().filter_map(|a| a.get("const").map(Json::to_string)).collect())
        .unwrap_or_default()
}

fn lookup<'a>(t: &'a toml::Table, path: &[&str]) -> Option<&'a toml::Value> {
    let (first, rest) = path.split_first()?;
    let v = t.get(*first)?;
    if rest.is_empty() { Some(v) } else { lookup(v.as_table()?, rest) }
}

fn quoted_key(key: &str) -> String {
    if !key.is_empty() && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        key.to_string()
    } else {
        toml::Value::String(key.to_string()).to_string()
    }
}

fn comment(out: &mut String, text: Option<&str>) {
    for line in text.unwrap_or("").lines() {
        out.push_str(if line.trim().is_empty() { "#\n" } else { "# " });
        if !line.trim().is_empty() {
            out.push_str(line.trim_end());
            out.push('\n');
        }
    }
}

/// The fields the user set (`given`) that the configuration's model never reads, each as a
/// sentence naming the field and why.
pub fn no_effect(given: &toml::Table, effective: &ConfigFile) -> Vec<String> {
    unread(effective)
        .into_iter()
        .filter(|(key, _)| lookup(given, &key.split('.').collect::<Vec<_>>()).is_some())
        .map(|(key, why)| format!("{key} has no effect {why}"))
        .collect()
}

/// The fields the model of `file` never reads, with why (`under stability.model = "static": …`).
fn unread(file: &ConfigFile) -> Vec<(String, String)> {
    let model = file.stability.model;
    let model_name = match model {
        StabilityModel::Static => "static",
        StabilityModel::Zmp => "zmp",
        StabilityModel::Planned => "planned",
    };
    let mut out = Vec::new();
    if model != StabilityModel::Planned {
        for key in ["speed_m_s", "froude", "double_support_share", "max_joint_accel_deg_s2", "max_com_accel_m_s2"]
            .into_iter()
            .chain(["max_touchdown_speed_m_s", "imitation", "toe_off_share", "steepest_in_swing"])
        {
            out.push((
                format!("gait.{key}"),
                format!(
                    "under stability.model = \"{model_name}\": only the planned rule plans a timing and its limits"
                ),
            ));
        }
    }
    if model == StabilityModel::Planned && file.gait.imitation == 0.0 {
        for key in ["toe_off_share", "steepest_in_swing"] {
            out.push((format!("gait.{key}"), "with gait.imitation = 0: only rolling feet push off".into()));
        }
    }
    // The gravity is read under every rule: a static walk's postures do not depend on it, but its
    // ZMP columns, its exported models and its replay do.
    let (unused, variant) = match file.swarm.variant {
        PsoVariant::Constriction => ("inertia", "constriction"),
        PsoVariant::Inertia => ("chi", "inertia"),
    };
    out.push((format!("swarm.{unused}"), format!("with swarm.variant = \"{variant}\"")));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn given(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    /// Every field of the schema has a description, and the text is TOML with one comment per field.
    #[test]
    fn every_field_is_described_and_the_text_loads() {
        let text = "[walker]\nheight_m = 1.75\nmass_kg = 70\n[gait]\nsteps = 3\n";
        let file: ConfigFile = toml::from_str(text).unwrap();
        let eff = crate::config::effective(&file).unwrap();
        let out = describe(&eff, &given(text));
        let back: ConfigFile = toml::from_str(&out).unwrap();
        assert_eq!(back, eff);
        for line in out.lines().filter(|l| l.contains(" = ") && !l.starts_with('#')) {
            let key = line.split(" = ").next().unwrap();
            assert!(out.contains(&format!("\n{key} = ")), "{key}");
        }
        // A field set in the file is not marked; a left-out one is.
        assert!(out.contains("\nsteps = 3\n"), "{out}");
        assert!(out.contains("\nparticles = 20  # (default)\n"), "{out}");
        assert!(out.contains("# range: from 0.05 to 5 m\nheight_m = 1.75\n"), "{out}");
        assert!(out.contains("# one of: \"static\", \"zmp\", \"planned\"\nmodel = \"planned\"  # (default)"), "{out}");
        // Each key line follows a description.
        let lines: Vec<&str> = out.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if !l.starts_with('#') && !l.starts_with('[') && l.contains(" = ") {
                assert!(lines[i - 1].starts_with('#'), "no description above {l}");
            }
        }
    }

    #[test]
    fn values_without_effect_are_named() {
        let text = "[walker]\nheight_m = 0.4\nmass_kg = 1.7\n[stability]\nmodel = \"static\"\ngravity_m_s2 = 9.7\n[gait]\nspeed_m_s = 0.3\n[swarm]\ninertia = 0.5\n";
        let file: ConfigFile = toml::from_str(text).unwrap();
        let w = no_effect(&given(text), &file);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].starts_with("gait.speed_m_s has no effect under stability.model = \"static\""));
        assert!(w[1].starts_with("swarm.inertia"));
        let plain = "[walker]\nheight_m = 0.4\nmass_kg = 1.7\n";
        assert!(no_effect(&given(plain), &toml::from_str(plain).unwrap()).is_empty());
    }
}
