//! A missing model file: HOG with one clear warning, or a clear error if the model is required.

use detector::{Detector, DetectorError, DetectorParams};
use std::io::Write;
use std::sync::{Arc, Mutex};

#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl Write for Captured {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

const MISSING: &str = "/nonexistent/cinepilot/no_such_model.pb";

#[test]
fn missing_model_falls_back_to_hog_with_one_warning_naming_the_path() {
    let params: DetectorParams =
        toml::from_str(&format!("[model]\nweights = '{MISSING}'")).unwrap();
    let log = Captured::default();
    let writer = log.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .finish();
    let det = tracing::subscriber::with_default(subscriber, || Detector::new(&params)).unwrap();
    assert_eq!(det.backend_name(), "hog");
    let text = String::from_utf8(log.0.lock().unwrap().clone()).unwrap();
    let warnings: Vec<&str> = text.lines().filter(|l| l.contains("WARN")).collect();
    assert_eq!(warnings.len(), 1, "exactly one warning: {text}");
    assert!(
        warnings[0].contains(MISSING) && warnings[0].contains("HOG"),
        "{}",
        warnings[0]
    );
    assert!(det.fallback_reason().unwrap().contains(MISSING));
}

#[test]
fn missing_model_with_require_model_is_an_error_naming_the_file() {
    let params: DetectorParams = toml::from_str(&format!(
        "require_model = true\n[model]\nweights = '{MISSING}'"
    ))
    .unwrap();
    let err = Detector::new(&params).err().expect("must refuse");
    assert!(matches!(err, DetectorError::ModelMissing { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains(MISSING) && msg.contains("require_model"),
        "{msg}"
    );
}

#[test]
fn missing_text_graph_is_reported_like_a_missing_model() {
    let params: DetectorParams =
        toml::from_str("require_model = true\n[model]\nconfig = '/nonexistent/graph.pbtxt'")
            .unwrap();
    let msg = Detector::new(&params)
        .err()
        .expect("must refuse")
        .to_string();
    assert!(msg.contains("/nonexistent/graph.pbtxt"), "{msg}");
}
