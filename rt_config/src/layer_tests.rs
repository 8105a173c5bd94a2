//! Tests of the layering: includes, overlays, appends, removals and the origin of errors.

use super::*;
use crate::SystemConfig;

const BASE: &str = r#"
[system]
domain = "layer_test"

# The camera publishes frames; the probe reads them.
[camera]
rate_hz = 30.0
outputs = ["frames"]

[probe]
inputs.frames = { deadline_ms = 200.0 }
"#;

/// Writes `files` (name, text) into a fresh directory.
fn files(list: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in list {
        let path = dir.path().join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }
    dir
}

fn base_with(overlay: &str) -> Result<SystemConfig, ConfigError> {
    let dir = files(&[("base.toml", BASE), ("over.toml", overlay)]);
    let mut l = Layered::from_file(&dir.path().join("base.toml"))?;
    l.add_file(&dir.path().join("over.toml"))?;
    l.config()
}

#[test]
fn an_overlay_replaces_scalars_and_lists_and_merges_tables() {
    let cfg = base_with("[camera]\nrate_hz = 15.0\n[probe.inputs.frames]\nqueue = 2\n").unwrap();
    assert_eq!(cfg.camera.rate_hz, Some(15.0));
    assert_eq!(cfg.camera.outputs, vec!["frames".to_string()], "kept");
    let frames = &cfg.probe.inputs["frames"];
    assert_eq!((frames.queue, frames.deadline_ms), (2, Some(200.0)));
    let cfg = base_with("[camera]\noutputs = []\n[probe]\nenabled = false\n").unwrap();
    assert!(
        cfg.camera.outputs.is_empty(),
        "a list replaces the list below"
    );
}

#[test]
fn an_unknown_key_in_an_overlay_names_the_overlay_s_file_and_line() {
    let e = base_with("# a comment\n[camera]\nrate_hzz = 15.0\n").unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(e.line, Some(3), "{e}");
    assert_eq!(e.key.as_deref(), Some("camera.rate_hzz"), "{e}");
}

#[test]
fn a_bad_value_in_an_overlay_names_the_overlay_not_the_base() {
    let e = base_with("\n[camera]\nrate_hz = -1.0\n").unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("camera.rate_hz"), Some(3)),
        "{e}"
    );
    // A key the base set keeps naming the base.
    let e = base_with("[camera]\ncycle_deadline_ms = 10.0\n[system]\ndomain = \"bad domain\"\n")
        .unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(e.line, Some(4), "{e}");
}

#[test]
fn a_graph_error_added_by_an_overlay_names_the_overlay_s_line() {
    let e = base_with("\n\n[probe.inputs.trajectory]\ndeadline_ms = 100.0\n").unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(e.key.as_deref(), Some("probe.inputs.trajectory"), "{e}");
    assert_eq!(e.line, Some(3), "{e}");
    // A bad topic appended to a list: the appended element's line.
    let e =
        base_with("[probe]\n\n[append.probe]\noutputs = [\"track\", \"framez\"]\n").unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(e.line, Some(4), "{e}");
}

#[test]
fn append_adds_to_a_list_once_and_creates_a_missing_one() {
    let over = "[append.camera]\noutputs = [\"frames\", \"sim_truth\"]\n\
                [append.external]\noutputs = [\"shot_request\"]\n";
    let cfg = base_with(over).unwrap();
    assert_eq!(cfg.camera.outputs, vec!["frames", "sim_truth"]);
    assert_eq!(cfg.external.outputs, vec!["shot_request"]);
    let e = base_with("[append.camera]\nrate_hz = [1.0]\n").unwrap_err();
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("camera.rate_hz"), Some(2)),
        "{e}"
    );
    assert!(e.message.contains("not a list"), "{e}");
}

#[test]
fn remove_deletes_a_key_and_a_missing_one_is_an_error_at_its_line() {
    let cfg = base_with("remove = [\"probe.inputs.frames\", \"camera.rate_hz\"]\n").unwrap();
    assert!(cfg.probe.inputs.is_empty() && cfg.camera.rate_hz.is_none());
    let e = base_with("remove = [\n  \"camera.rate_hz\",\n  \"camera.rate\",\n]\n").unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(
        (e.key.as_deref(), e.line),
        (Some("camera.rate"), Some(3)),
        "{e}"
    );
}

#[test]
fn replace_swaps_a_whole_table_instead_of_merging() {
    let over = "replace = [\"probe.inputs\"]\n[probe.inputs.track]\nqueue = 2\n\
                [camera]\noutputs = [\"frames\", \"track\"]\n";
    let cfg = base_with(over).unwrap();
    assert_eq!(cfg.probe.inputs.keys().collect::<Vec<_>>(), ["track"]);
    let e = base_with("replace = [\"camera.params\"]\n").unwrap_err();
    assert!(e.message.contains("no value"), "{e}");
    assert_eq!(e.line, Some(1), "{e}");
}

#[test]
fn includes_are_relative_to_the_including_file_and_overlaid_by_it() {
    let dir = files(&[
        ("conf/wiring/base.toml", BASE),
        (
            "conf/site.toml",
            "include = [\"wiring/base.toml\"]\n[camera]\nrate_hz = 10.0\n",
        ),
    ]);
    let cfg = crate::load(&dir.path().join("conf/site.toml")).unwrap();
    assert_eq!(cfg.camera.rate_hz, Some(10.0));
    assert_eq!(cfg.system.domain, "layer_test");
    let at = cfg.origins.of("camera.outputs").unwrap();
    assert!(at.file.ends_with("wiring/base.toml"), "{at:?}");
    assert_eq!(at.line, Some(8));
}

#[test]
fn a_missing_include_and_a_cycle_name_the_file_and_line() {
    let dir = files(&[
        ("a.toml", "# a\ninclude = [\"b.toml\"]\n"),
        ("b.toml", "\n\ninclude = [\"a.toml\"]\n"),
        (
            "c.toml",
            "include = [\n  \"base.toml\",\n  \"gone.toml\",\n]\n",
        ),
        ("base.toml", BASE),
    ]);
    let e = crate::load(&dir.path().join("a.toml")).unwrap_err();
    assert!(e.file.ends_with("b.toml"), "{e}");
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.message.contains("cycle"), "{e}");
    let e = crate::load(&dir.path().join("c.toml")).unwrap_err();
    assert!(e.file.ends_with("c.toml"), "{e}");
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.message.contains("gone.toml"), "{e}");
}

#[test]
fn a_process_s_params_error_names_the_overlay_that_set_it() {
    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Rate {
        hz: f64,
    }
    impl crate::Params for Rate {}
    let e = base_with("\n[forecaster.params]\nhz = \"fast\"\n")
        .unwrap()
        .checked_params::<Rate>("forecaster")
        .unwrap_err();
    assert!(e.file.ends_with("over.toml"), "{e}");
    assert_eq!(e.line, Some(3), "{e}");
}

#[test]
fn a_program_s_typed_overlay_is_named_by_its_origin() {
    #[derive(serde::Serialize)]
    struct Camera {
        rate_hz: f64,
    }
    #[derive(serde::Serialize)]
    struct Flight {
        camera: Camera,
    }
    let dir = files(&[("base.toml", BASE)]);
    let mut l = Layered::from_file(&dir.path().join("base.toml")).unwrap();
    let flight = Flight {
        camera: Camera { rate_hz: -3.0 },
    };
    l.apply(&Overlay::from_serialize("scenario.toml", &flight).unwrap())
        .unwrap();
    let e = l.config().unwrap_err();
    assert_eq!(e.file, Path::new("scenario.toml"), "{e}");
    assert_eq!(e.key.as_deref(), Some("camera.rate_hz"), "{e}");
}

#[test]
fn every_embedded_profile_with_every_declared_variant_is_a_valid_graph() {
    assert!(
        crate::variant_names().len() >= 4,
        "{:?}",
        crate::variant_names()
    );
    for profile in crate::PROFILE_NAMES {
        Layered::profile(profile).unwrap().config().unwrap();
        for variant in crate::variant_names() {
            let mut l = Layered::profile(profile).unwrap();
            match l.add_variant(variant) {
                // The drone has no simulated LiDAR to learn a map from: refused by its line.
                Err(e) if (*profile, variant) == ("drone", "online-map") => {
                    assert_eq!(
                        (e.key.as_deref(), e.line),
                        (Some("requires"), Some(8)),
                        "{e}"
                    )
                }
                Err(e) => panic!("{profile} + {variant}: {e}"),
                Ok(()) => {
                    l.config()
                        .unwrap_or_else(|e| panic!("{profile} + {variant}: {e}"));
                }
            }
        }
    }
    let e = Layered::profile("sim")
        .unwrap()
        .add_variant("nope")
        .unwrap_err();
    assert!(e.message.contains("online-map"), "{e}");
}
