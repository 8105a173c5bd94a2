//! Every process refuses a bad configuration at start-up with exit code 2 and a message that
//! names the file and the key.

use std::process::Command;
use system_tests::*;

fn run(exe: &str, args: &[&str]) -> (i32, String) {
    let out = Command::new(bin(exe)).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn typo_in_a_key_is_rejected_naming_file_and_key() {
    let cfg = TestConfig::new(
        "typo",
        "[camera]\noutputs = [\"frames\"]\nrate_hzz = 30.0\n",
    );
    for exe in ["cinepilot-camera", "cinepilot-probe"] {
        let (code, err) = run(exe, &["--config", cfg.path.to_str().unwrap()]);
        assert_eq!(code, 2, "{exe}: {err}");
        assert!(
            err.contains(cfg.path.to_str().unwrap()),
            "{exe} names the file: {err}"
        );
        assert!(
            err.contains("camera.rate_hzz"),
            "{exe} names the key: {err}"
        );
    }
    let (code, err) = run("cinepilot", &["up", "--config", cfg.path.to_str().unwrap()]);
    assert_eq!(code, 2, "launcher: {err}");
    assert!(
        err.contains("camera.rate_hzz"),
        "launcher names the key: {err}"
    );
}

#[test]
fn negative_rate_is_rejected_naming_the_key() {
    let cfg = TestConfig::new(
        "negrate",
        "[camera]\noutputs = [\"frames\"]\nrate_hz = -30.0\n",
    );
    let (code, err) = run(
        "cinepilot-camera",
        &["--config", cfg.path.to_str().unwrap()],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("camera.rate_hz") && err.contains("-30"),
        "{err}"
    );
}

#[test]
fn missing_config_file_is_rejected_naming_it() {
    let (code, err) = run(
        "cinepilot-camera",
        &["--config", "/nonexistent/cinepilot.toml"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/cinepilot.toml"), "{err}");
}

#[test]
fn missing_video_file_is_a_clear_start_up_error() {
    let cfg = TestConfig::new(
        "novideo",
        "[camera.params.source]\nkind = \"file\"\npath = \"/nonexistent/clip.avi\"\n",
    );
    let (code, err) = run(
        "cinepilot-camera",
        &["--config", cfg.path.to_str().unwrap()],
    );
    assert_eq!(code, 2, "a start-up failure a restart cannot fix: {err}");
    assert!(
        err.contains("/nonexistent/clip.avi") && err.contains("no such file"),
        "{err}"
    );
}

#[test]
fn bad_process_params_stop_the_launcher_and_the_process_naming_the_key() {
    let cfg = TestConfig::new("params", "[forecaster.params.filter]\ngate_chi2 = -3.0\n");
    let (code, err) = run("cinepilot", &["up", "--config", cfg.path.to_str().unwrap()]);
    assert_eq!(code, 2, "launcher: {err}");
    assert!(
        err.contains("forecaster.params.filter.gate_chi2"),
        "launcher names the key: {err}"
    );
    let (code, err) = run(
        "cinepilot-forecaster",
        &["--config", cfg.path.to_str().unwrap()],
    );
    assert_eq!(code, 2, "forecaster: {err}");
    assert!(
        err.contains("forecaster.params.filter.gate_chi2"),
        "forecaster names the key: {err}"
    );
}
