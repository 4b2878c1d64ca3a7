//! The run configuration: the TOML schema (serde, `deny_unknown_fields`) and its validation into
//! the resolved parameters the engine uses ([`RunConfig`]).
//!
//! Every length a user may leave out defaults to a fraction of the walker's height, so one file
//! scales from a 0.40 m Bioloid to a 1.75 m human. Validation names the field, the value and what
//! was expected; nothing here does I/O except [`load`].

use std::path::Path;

mod error;
mod resolve;
mod run;
mod schema;

pub use error::ConfigError;
pub use resolve::resolve;
pub use run::{Arbitration, ControllerSpec, MAX_CONTROLLERS, RunConfig, SwarmParams};
pub use schema::{
    ArbitrationConfig, ConfigFile, ControllerConfig, GaitConfig, JointLimitsDeg, LaunchConfig, Pinning,
    StabilityConfig, StabilityModel, SwarmConfig, WalkerConfig,
};

/// Reads and validates a configuration file.
pub fn load(path: &Path) -> Result<RunConfig, ConfigError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: shown.clone(), source })?;
    parse(&text, &shown)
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
}
