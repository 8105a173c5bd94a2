//! The SSD text graph we generate, loaded by OpenCV's DNN with the frozen graph.

mod common;

use detector::params::default_model_path;
use detector::text_graph::{generate_ssd_text_graph, SsdGraphParams, OUTPUT_LAYER};
use opencv::core::{Scalar, Size, Vector, CV_32F};
use opencv::dnn;
use opencv::prelude::*;

#[test]
fn generated_text_graph_loads_with_the_frozen_graph_and_detects_people() {
    let pb = default_model_path();
    assert!(pb.is_file(), "{} missing: run .ci/setup", pb.display());
    let ssd = SsdGraphParams::default();
    let text = generate_ssd_text_graph(&pb, &ssd, 300, 300).unwrap();
    assert_eq!(
        text,
        generate_ssd_text_graph(&pb, &ssd, 300, 300).unwrap(),
        "the generator is deterministic"
    );
    assert_eq!(text.matches("op: \"PriorBox\"").count(), 6);
    let dir = std::env::temp_dir().join(format!("cinepilot-tg-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pbtxt = dir.join("ssdlite.pbtxt");
    std::fs::write(&pbtxt, &text).unwrap();
    let mut net =
        dnn::read_net_from_tensorflow(pb.to_str().unwrap(), pbtxt.to_str().unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let frame = &common::vtest_frames(1, 1)[0];
    let blob = dnn::blob_from_image(
        frame,
        1.0 / 127.5,
        Size::new(300, 300),
        Scalar::all(127.5),
        true,
        false,
        CV_32F,
    )
    .unwrap();
    net.set_input(&blob, "", 1.0, Scalar::default()).unwrap();
    let mut outs = Vector::<Mat>::new();
    net.forward(&mut outs, &Vector::<String>::from_iter([OUTPUT_LAYER]))
        .unwrap();
    let data = outs.get(0).unwrap();
    let rows: Vec<&[f32]> = data.data_typed::<f32>().unwrap().chunks_exact(7).collect();
    let people: Vec<_> = rows.iter().filter(|r| r[1] == 1.0 && r[2] > 0.5).collect();
    assert!(!people.is_empty(), "no person above 0.5 on vtest frame 0");
    for r in people {
        assert!(r[3] < r[5] && r[4] < r[6], "x1<x2, y1<y2: {r:?}");
        assert!(
            r[3] >= -0.05 && r[6] <= 1.05,
            "normalised coordinates: {r:?}"
        );
    }
}
