//! One way for every process to type and check its own `params` table: the process's type
//! implements [`Params`] (serde for the shape, [`Params::validate`] for what serde cannot say),
//! and [`SystemConfig::checked_params`] turns either failure into a [`ConfigError`] that names
//! the file and the key (`planner.params.max_state_age_ms`). The harness's runner and the
//! launcher's pre-flight check both go through it, so a bad value reads the same from both.

use crate::{ConfigError, SystemConfig};
use serde::de::DeserializeOwned;

/// A value of a process's params that cannot work: the key below `<process>.params` and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("key '{key}': {why}")]
pub struct ParamError {
    /// Dotted key below `<process>.params` (`filter.gate_chi2`).
    pub key: String,
    pub why: String,
}

impl ParamError {
    pub fn new(key: impl Into<String>, why: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            why: why.into(),
        }
    }

    /// `Err` naming `key` unless `v` is a finite number within `lo..=hi`.
    pub fn check_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ParamError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(ParamError::new(key, format!("{v} is outside {lo}..={hi}")))
        }
    }
}

/// A process's own settings, as its library types them.
pub trait Params: DeserializeOwned {
    /// Checks what serde cannot (ranges, consistency between keys); the default accepts all.
    fn validate(&self) -> Result<(), ParamError> {
        Ok(())
    }
}

impl SystemConfig {
    /// The params of process `name` as `P`, parsed and validated; errors name the file and
    /// the key (`forecaster.params.filter.gate_chi2`).
    pub fn checked_params<P: Params>(&self, name: &str) -> Result<P, ConfigError> {
        let table = self.params_table(name).ok_or_else(|| ConfigError {
            file: self.source.clone(),
            key: Some(name.to_string()),
            line: None,
            message: "no such process section".into(),
        })?;
        let params: P = self.params(name, &table)?;
        params.validate().map_err(|e| self.param_error(name, e))?;
        Ok(params)
    }

    /// `e` as a configuration error of this file, its key put below `name.params`.
    pub fn param_error(&self, name: &str, e: ParamError) -> ConfigError {
        self.error(format!("{name}.params.{}", e.key), e.why)
    }
}

impl Params for crate::ProbeParams {}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Speed {
        max_m_s: f64,
    }

    impl Params for Speed {
        fn validate(&self) -> Result<(), ParamError> {
            if self.max_m_s > 0.0 {
                Ok(())
            } else {
                Err(ParamError::new("max_m_s", "must be > 0"))
            }
        }
    }

    fn cfg(params: &str) -> SystemConfig {
        let text = format!("[system]\ndomain = \"p\"\n[planner]\nparams = {{ {params} }}\n");
        crate::load_str(&text, std::path::Path::new("p.toml")).unwrap()
    }

    #[test]
    fn a_bad_value_names_the_file_and_the_key_below_params() {
        let e = cfg("max_m_s = -1.0")
            .checked_params::<Speed>("planner")
            .unwrap_err();
        assert_eq!(e.key.as_deref(), Some("planner.params.max_m_s"));
        assert_eq!(
            e.to_string(),
            "config file 'p.toml', line 4: key 'planner.params.max_m_s': must be > 0"
        );
    }

    #[test]
    fn a_wrong_shape_names_the_key_and_a_good_table_parses() {
        let e = cfg("max_mps = 1.0")
            .checked_params::<Speed>("planner")
            .unwrap_err();
        assert!(e.key.unwrap().starts_with("planner.params"));
        let ok: Speed = cfg("max_m_s = 2.0").checked_params("planner").unwrap();
        assert_eq!(ok.max_m_s, 2.0);
    }
}
