//! The keys `graspd ctl set` may change while the daemon runs, checked by the
//! configuration's own rules: the value is written into a copy of the running
//! configuration, which is then parsed (types, `deny_unknown_fields`) and validated
//! exactly as a file would be. Only keys the 1 kHz loop takes live
//! ([`crate::control::LoopSettings`]) are accepted.

use super::{Config, ConfigError, validate};

/// The live-settable keys.
pub const LIVE_KEYS: &[&str] = &[
    "control.impedance.translational_stiffness",
    "control.impedance.rotational_stiffness",
    "control.impedance.translational_damping",
    "control.impedance.rotational_damping",
    "control.impedance.nullspace_stiffness",
    "control.safety.joint_limit_margin",
    "control.safety.velocity_limit_fraction",
    "control.safety.max_consecutive_misses",
    "control.safety.warn_command_success_rate",
    "control.safety.min_command_success_rate",
];

/// Where a live change is refused.
const SOURCE: &str = "<graspd ctl set>";

fn not_live(key: &str) -> ConfigError {
    ConfigError::Invalid {
        file: SOURCE.into(),
        line: 0,
        key: key.into(),
        message: format!(
            "cannot be changed while running; live keys: {}",
            LIVE_KEYS.join(", ")
        ),
    }
}

fn invalid(key: &str, message: String) -> ConfigError {
    ConfigError::Invalid {
        file: SOURCE.into(),
        line: 0,
        key: key.into(),
        message,
    }
}

impl Config {
    /// The value of a live key, as TOML.
    pub fn live_value(&self, key: &str) -> Result<toml::Value, ConfigError> {
        if !LIVE_KEYS.contains(&key) {
            return Err(not_live(key));
        }
        let mut v = toml::Value::try_from(self).map_err(|e| invalid(key, e.to_string()))?;
        for part in key.split('.') {
            v = v
                .get(part)
                .cloned()
                .ok_or_else(|| invalid(key, "not in the configuration".into()))?;
        }
        Ok(v)
    }

    /// A copy with the live key `key` set to `value`, parsed and validated like a file.
    pub fn with_live_value(&self, key: &str, value: toml::Value) -> Result<Config, ConfigError> {
        if !LIVE_KEYS.contains(&key) {
            return Err(not_live(key));
        }
        let mut root = toml::Value::try_from(self).map_err(|e| invalid(key, e.to_string()))?;
        let mut parts: Vec<&str> = key.split('.').collect();
        let leaf = parts.pop().unwrap_or(key);
        let mut table = &mut root;
        for part in parts {
            table = table
                .get_mut(part)
                .ok_or_else(|| invalid(key, "not in the configuration".into()))?;
        }
        let slot = table
            .get_mut(leaf)
            .ok_or_else(|| invalid(key, "not in the configuration".into()))?;
        *slot = value;
        let config: Config = root
            .try_into()
            .map_err(|e: toml::de::Error| invalid(key, e.message().to_string()))?;
        validate::validate(&config).map_err(|p| invalid(&p.key, p.message))?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_key_is_set_and_validated_by_the_config_rules() {
        let c = Config::embedded_sim().expect("sim config");
        let key = "control.impedance.translational_stiffness";
        let set = c
            .with_live_value(key, toml::Value::Integer(400))
            .expect("400 N/m is allowed");
        assert_eq!(set.control.impedance.translational_stiffness, 400.0);
        assert_eq!(set.live_value(key).expect("get"), toml::Value::Float(400.0));
        // The same rule a config file gets: at most 3000 N/m, > 0.
        let e = c
            .with_live_value(key, toml::Value::Float(5000.0))
            .expect_err("over the limit");
        assert!(e.to_string().contains("allowed: 0 to 3000"), "{e}");
        let e = c
            .with_live_value(key, toml::Value::String("stiff".into()))
            .expect_err("not a number");
        assert!(e.to_string().contains(key), "{e}");
        let e = c
            .with_live_value(
                "control.safety.max_consecutive_misses",
                toml::Value::Integer(0),
            )
            .expect_err("0 misses");
        assert!(e.to_string().contains("at least 1"), "{e}");
    }

    #[test]
    fn other_keys_are_refused() {
        let c = Config::embedded_sim().expect("sim config");
        let e = c
            .with_live_value("robot.backend", toml::Value::String("franka".into()))
            .expect_err("not live");
        assert!(
            e.to_string().contains("cannot be changed while running"),
            "{e}"
        );
        assert!(c.live_value("sim.seed").is_err());
    }
}
