//! Reading and validating the system configuration, with errors that name the file and key.

use crate::layer::Layered;
use crate::schema::{Common, SystemConfig};
use std::fmt;
use std::path::{Path, PathBuf};

/// A configuration that cannot be used: which file, which key, what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: PathBuf,
    /// Dotted key path (`camera.rate_hz`), when the error is about one key.
    pub key: Option<String>,
    /// 1-based line in the file, when known.
    pub line: Option<usize>,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "config file '{}'", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ", line {line}")?;
        }
        if let Some(key) = &self.key {
            write!(f, ": key '{key}'")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Reads, parses and validates the configuration file at `path` and the files it includes.
pub fn load(path: &Path) -> Result<SystemConfig, ConfigError> {
    Layered::from_file(path)?.config()
}

/// Parses and validates configuration text; `origin` names it in errors (its includes: see
/// [`Layered::from_text`]).
pub fn load_str(text: &str, origin: &Path) -> Result<SystemConfig, ConfigError> {
    Layered::from_text(text, origin)?.config()
}

/// An error about `key`, placed in the layer that set it (or the first layer's file).
fn at(layers: &Layered, key: Option<String>, message: String) -> ConfigError {
    let origin = key.as_deref().and_then(|k| layers.origins().of(k));
    ConfigError {
        file: origin.map_or_else(|| layers.source().to_path_buf(), |o| o.file.clone()),
        line: origin.and_then(|o| o.line),
        key,
        message,
    }
}

/// The merged layers typed and validated.
pub(crate) fn typed(layers: &Layered) -> Result<SystemConfig, ConfigError> {
    let value = toml::Value::Table(layers.table().clone());
    let mut cfg: SystemConfig = serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        let message = e.into_inner().message().to_string();
        let key = with_unknown_field(key, &message);
        at(
            layers,
            (!key.is_empty() && key != ".").then_some(key),
            message,
        )
    })?;
    cfg.source = layers.source().to_path_buf();
    cfg.origins = layers.origins().clone();
    validate(&cfg).map_err(|(key, message)| at(layers, Some(key), message))?;
    cfg.graph().check().map_err(|e| {
        let element = match e.key.rsplit_once('.') {
            Some((_, "outputs")) => layers
                .get(&e.key)
                .and_then(toml::Value::as_array)
                .and_then(|a| a.iter().position(|t| t.as_str() == Some(e.topic.as_str())))
                .map(|i| format!("{}[{i}]", e.key)),
            _ => None,
        };
        let mut err = at(layers, Some(element.unwrap_or(e.key.clone())), e.message);
        err.key = Some(e.key);
        err
    })?;
    Ok(cfg)
}

/// serde names an unknown field in its message, not in the path: put it in the key.
fn with_unknown_field(key: String, message: &str) -> String {
    let Some(field) = message
        .strip_prefix("unknown field `")
        .and_then(|rest| rest.split('`').next())
    else {
        return key;
    };
    if key == field || key.ends_with(&format!(".{field}")) {
        key
    } else if key == "." || key.is_empty() {
        field.to_string()
    } else {
        format!("{key}.{field}")
    }
}

/// Deserialises `section.params` into the owning process's type.
pub(crate) fn typed_params<P: serde::de::DeserializeOwned>(
    cfg: &SystemConfig,
    section: &str,
    table: &toml::Table,
) -> Result<P, ConfigError> {
    serde_path_to_error::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
        let path = e.path().to_string();
        let message = e.inner().to_string().trim().to_string();
        let mut key = format!("{section}.params");
        if !path.is_empty() && path != "." {
            key = format!("{key}.{path}");
        }
        cfg.error(with_unknown_field(key, &message), message)
    })
}

impl SystemConfig {
    /// An error about `key`, naming the file and line of the layer that set it.
    pub fn error(&self, key: String, message: String) -> ConfigError {
        let origin = self.origins.of(&key);
        ConfigError {
            file: origin.map_or_else(|| self.source.clone(), |o| o.file.clone()),
            line: origin.and_then(|o| o.line),
            key: Some(key),
            message,
        }
    }
}

type Bad = (String, String);

fn validate(cfg: &SystemConfig) -> Result<(), Bad> {
    let d = &cfg.system.domain;
    if d.is_empty()
        || d.len() > 64
        || !d
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
    {
        return Err((
            "system.domain".into(),
            format!("'{d}' must be 1..64 characters of letters, digits, '_', '-' or '.'"),
        ));
    }
    positive("system.stats_period_ms", cfg.system.stats_period_ms)?;
    if let Some(w) = cfg.system.watchdog_ms {
        if !(w.is_finite() && w >= 2.0 * cfg.system.stats_period_ms && w <= 3_600_000.0) {
            return Err((
                "system.watchdog_ms".into(),
                format!(
                    "{w} must lie between twice system.stats_period_ms ({} ms: the loop pings once \
                     per stats period) and one hour",
                    2.0 * cfg.system.stats_period_ms
                ),
            ));
        }
    }
    let l = &cfg.launcher;
    if l.restart_initial_ms == 0 || l.restart_max_ms < l.restart_initial_ms {
        return Err((
            "launcher.restart_max_ms".into(),
            "needs 0 < restart_initial_ms <= restart_max_ms".into(),
        ));
    }
    let f = &cfg.frames;
    if !(16..=8192).contains(&f.width) || !(16..=8192).contains(&f.height) {
        return Err((
            "frames.width".into(),
            format!("{}x{} is outside 16..8192 px", f.width, f.height),
        ));
    }
    if shared_types::PixelFormat::parse(&f.pixel_format).is_none() {
        return Err((
            "frames.pixel_format".into(),
            format!("'{}' is not one of bgr8, mono8", f.pixel_format),
        ));
    }
    let o = cfg.system.origin;
    if !(o.lat_deg.abs() <= 90.0 && o.lon_deg.abs() <= 180.0 && o.alt_m.abs() < 20_000.0) {
        return Err((
            "system.origin".into(),
            format!("{o:?} is not a position on Earth"),
        ));
    }
    for (name, common) in cfg.processes() {
        process(name, &common)?;
    }
    Ok(())
}

fn positive(key: &str, v: f64) -> Result<(), Bad> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((key.into(), format!("must be a positive number, got {v}")))
    }
}

fn process(name: &str, p: &Common<'_>) -> Result<(), Bad> {
    if let Some(r) = p.rate_hz {
        positive(&format!("{name}.rate_hz"), r)?;
        if r > 10_000.0 {
            return Err((format!("{name}.rate_hz"), format!("{r} Hz is above 10 kHz")));
        }
    }
    if let Some(d) = p.cycle_deadline_ms {
        positive(&format!("{name}.cycle_deadline_ms"), d)?;
    }
    if p.rt.priority > 99 {
        return Err((
            format!("{name}.rt.priority"),
            format!(
                "{} is outside 0..=99 (0 = normal scheduling)",
                p.rt.priority
            ),
        ));
    }
    if !(-20..=19).contains(&p.rt.nice) {
        return Err((
            format!("{name}.rt.nice"),
            format!("{} is outside -20..=19", p.rt.nice),
        ));
    }
    if p.rt.nice != 0 && p.rt.priority > 0 {
        return Err((
            format!("{name}.rt.nice"),
            format!(
                "has no effect under SCHED_FIFO (rt.priority = {}): set one of the two",
                p.rt.priority
            ),
        ));
    }
    for (topic, input) in p.inputs {
        let key = format!("{name}.inputs.{topic}");
        let Some(spec) = shared_types::topics::by_name(topic) else {
            let known: Vec<_> = shared_types::ALL_TOPICS.iter().map(|t| t.name).collect();
            return Err((key, format!("unknown topic; known: {}", known.join(", "))));
        };
        if let Some(d) = input.deadline_ms {
            positive(&format!("{key}.deadline_ms"), d)?;
        }
        if input.queue == 0 || input.queue > spec.max_queue {
            return Err((
                format!("{key}.queue"),
                format!(
                    "{} is outside 1..={} for this topic",
                    input.queue, spec.max_queue
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[system]
domain = "cinepilot_test"

[camera]
rate_hz = 30.0
outputs = ["frames"]

[probe]
[probe.inputs.frames]
deadline_ms = 200
"#;

    fn parse(text: &str) -> Result<SystemConfig, ConfigError> {
        load_str(text, Path::new("test.toml"))
    }

    #[test]
    fn shipped_profiles_load() {
        for (name, text) in [("sim", crate::SIM_PROFILE), ("drone", crate::DRONE_PROFILE)] {
            let cfg = load_str(text, Path::new(name)).unwrap_or_else(|e| panic!("{e}"));
            assert!(cfg.camera.enabled, "{name}: camera runs");
        }
    }

    #[test]
    fn minimal_config_gets_defaults() {
        let cfg = parse(GOOD).unwrap();
        assert_eq!(cfg.frames.width, 640);
        assert_eq!(cfg.probe.inputs["frames"].queue, 1);
        assert!(cfg.camera.enabled);
    }

    #[test]
    fn typo_in_key_is_named_with_its_path() {
        let e = parse(&GOOD.replace("rate_hz", "rate_hzz")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.rate_hzz"), "{e}");
        assert!(e.to_string().contains("test.toml"), "{e}");
        assert_eq!(e.line, Some(6), "{e}");
    }

    #[test]
    fn negative_rate_is_rejected_naming_the_key() {
        let e = parse(&GOOD.replace("30.0", "-5.0")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.rate_hz"), "{e}");
        assert!(e.message.contains("-5"), "{e}");
    }

    #[test]
    fn watchdog_defaults_to_three_stats_periods_and_refuses_one_shorter_than_two() {
        use std::time::Duration;
        assert_eq!(parse(GOOD).unwrap().watchdog(), Duration::from_secs(3));
        let slow = GOOD.replace(
            "domain = \"cinepilot_test\"",
            "domain = \"cinepilot_test\"\nstats_period_ms = 2000.0",
        );
        assert_eq!(parse(&slow).unwrap().watchdog(), Duration::from_secs(6));
        let set = GOOD.replace(
            "domain = \"cinepilot_test\"",
            "domain = \"cinepilot_test\"\nwatchdog_ms = 1500.0\nstats_period_ms = 500.0",
        );
        assert_eq!(parse(&set).unwrap().watchdog(), Duration::from_millis(1500));
        let e = parse(&set.replace("1500.0", "900.0")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("system.watchdog_ms"), "{e}");
        assert!(e.message.contains("twice"), "{e}");
    }

    #[test]
    fn unknown_input_topic_is_rejected() {
        let e = parse(&GOOD.replace("inputs.frames", "inputs.framez")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("probe.inputs.framez"), "{e}");
    }

    #[test]
    fn wrong_type_names_key_and_line() {
        let e = parse(&GOOD.replace("deadline_ms = 200", "deadline_ms = \"soon\"")).unwrap_err();
        assert_eq!(
            e.key.as_deref(),
            Some("probe.inputs.frames.deadline_ms"),
            "{e}"
        );
        assert_eq!(e.line, Some(11), "{e}");
    }

    #[test]
    fn process_params_are_typed_by_the_process_with_keys_named() {
        #[derive(Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Filter {
            gate: f64,
        }
        #[derive(Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Params {
            filter: Filter,
        }
        let cfg = parse(&format!("{GOOD}\n[forecaster.params.filter]\ngate = 2.0\n")).unwrap();
        let p: Params = cfg.params("forecaster", &cfg.forecaster.params).unwrap();
        assert_eq!(p.filter.gate, 2.0);
        let cfg = parse(&format!("{GOOD}\n[forecaster.params.filter]\ngait = 2.0\n")).unwrap();
        let e = cfg
            .params::<Params>("forecaster", &cfg.forecaster.params)
            .unwrap_err();
        assert_eq!(
            e.key.as_deref(),
            Some("forecaster.params.filter.gait"),
            "{e}"
        );
        assert!(e.to_string().contains("test.toml"), "{e}");
    }

    #[test]
    fn camera_params_are_left_for_the_camera_library_to_type() {
        let cfg = parse(&format!(
            "{GOOD}\n[camera.params.source]\nkind = \"sim\"\nrate_hz = 30.0\n"
        ))
        .unwrap();
        assert_eq!(cfg.camera.params["source"]["kind"].as_str(), Some("sim"));
    }

    #[test]
    fn missing_file_is_named() {
        let e = load(Path::new("/nonexistent/cinepilot.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/cinepilot.toml"), "{e}");
    }

    #[test]
    fn bad_domain_and_priority_are_rejected() {
        let e = parse(&GOOD.replace("cinepilot_test", "has space")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("system.domain"));
        let e = parse(&format!("{GOOD}\n[camera.rt]\npriority = 120\n")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.rt.priority"), "{e}");
    }

    #[test]
    fn nice_out_of_range_or_beside_a_real_time_priority_is_rejected() {
        let e = parse(&format!("{GOOD}\n[camera.rt]\nnice = 25\n")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.rt.nice"), "{e}");
        let e = parse(&format!("{GOOD}\n[camera.rt]\npriority = 60\nnice = 5\n")).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("camera.rt.nice"), "{e}");
        assert!(e.to_string().contains("SCHED_FIFO"), "{e}");
        let cfg = parse(&format!("{GOOD}\n[camera.rt]\nnice = 5\n")).unwrap();
        assert_eq!(cfg.camera.rt.nice, 5);
    }
}
