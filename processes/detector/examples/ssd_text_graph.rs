//! Writes the text graph the detector generates for a TensorFlow SSD frozen graph, to look at
//! or to use with other OpenCV programs:
//! `cargo run -p cinepilot-detector --example ssd_text_graph -- [FROZEN_GRAPH.pb] [OUT.pbtxt]`
//! (defaults: the SSDLite person model, `ssdlite_mobilenet_v2_person.pbtxt`).

use detector::params::default_model_path;
use detector::text_graph::{generate_ssd_text_graph, SsdGraphParams};
use std::path::PathBuf;

fn main() {
    let mut args = std::env::args().skip(1);
    let pb = args.next().map_or_else(default_model_path, PathBuf::from);
    let out = args
        .next()
        .unwrap_or_else(|| "ssdlite_mobilenet_v2_person.pbtxt".into());
    match generate_ssd_text_graph(&pb, &SsdGraphParams::default(), 300, 300) {
        Ok(text) => {
            std::fs::write(&out, text).unwrap_or_else(|e| panic!("cannot write '{out}': {e}"));
            eprintln!("wrote {out}");
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
