//! The text graph (`.pbtxt`) OpenCV's DNN needs to run a TensorFlow object-detection SSD.
//!
//! A frozen SSD graph computes its anchors, decodes its boxes and runs NMS with TensorFlow ops
//! OpenCV does not import (loops, tensor arrays). The text graph keeps the convolutional part of
//! the frozen graph as it is (weights stay in the `.pb`, looked up by node name) and replaces the
//! rest by OpenCV's own layers:
//!
//! - the pre-processor goes (the caller feeds a resized, normalised blob to `image_tensor`);
//! - `Identity` nodes are bypassed, constants are left to the binary graph;
//! - each box predictor `i` gets a `PriorBox` layer with the anchors TensorFlow's
//!   `ssd_anchor_generator` makes for that layer (scales linear from `min_scale` to `max_scale`,
//!   one box per aspect ratio plus an interpolated one), and its box and class outputs are
//!   flattened and concatenated;
//! - classes go through a sigmoid (TensorFlow's score converter) and a `DetectionOutput` layer
//!   decodes the boxes against the priors (centre-size coding, variances 0.1/0.2 = TensorFlow's
//!   scale factors 10/5, y-x order) and runs NMS.
//!
//! [`rewrite_ssd`] does the rewriting on the text form that `cv::dnn::writeTextGraph` prints;
//! [`generate_ssd_text_graph`] runs both steps on a frozen graph file.

use serde::Deserialize;
use std::fmt::Write as _;
use std::path::Path;

/// Architecture of the SSD, as in the model's `pipeline.config` (`ssd_anchor_generator`,
/// `num_classes`), plus the decoding settings of the `DetectionOutput` layer.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SsdGraphParams {
    /// Object classes, without the background (1 for the person-only SSDLite).
    pub num_classes: u32,
    pub min_scale: f64,
    pub max_scale: f64,
    pub aspect_ratios: Vec<f64>,
    /// The lowest layer has 3 boxes only: (0.1, 1), (min_scale, 2), (min_scale, 1/2).
    pub reduce_boxes_in_lowest_layer: bool,
    /// Aspect ratio of the extra box at scale sqrt(s_k * s_k+1) (0: none).
    pub interpolated_scale_aspect_ratio: f64,
    /// Box coder variances (1 / TensorFlow's scale factors), x, y, w, h.
    pub variance: [f64; 4],
    /// IoU of the layer's own NMS.
    pub nms_threshold: f64,
    /// Boxes the layer keeps.
    pub top_k: u32,
    /// Lowest score the layer passes on (the detector's own threshold applies after).
    pub confidence_threshold: f64,
}

impl Default for SsdGraphParams {
    fn default() -> Self {
        Self {
            num_classes: 1,
            min_scale: 0.2,
            max_scale: 0.95,
            aspect_ratios: vec![1.0, 2.0, 0.5, 3.0, 0.3333],
            reduce_boxes_in_lowest_layer: true,
            interpolated_scale_aspect_ratio: 1.0,
            variance: [0.1, 0.1, 0.2, 0.2],
            nms_threshold: 0.6,
            top_k: 100,
            confidence_threshold: 0.01,
        }
    }
}

impl SsdGraphParams {
    /// Checks ranges; the error is (key, why).
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        if !(1..=1000).contains(&self.num_classes) {
            return Err(("num_classes", "must be 1..=1000"));
        }
        if !(0.0 < self.min_scale && self.min_scale <= self.max_scale && self.max_scale <= 1.5) {
            return Err(("min_scale", "need 0 < min_scale <= max_scale <= 1.5"));
        }
        if self.aspect_ratios.is_empty()
            || self.aspect_ratios.iter().any(|&a| a.is_nan() || a <= 0.0)
        {
            return Err(("aspect_ratios", "need at least one, all > 0"));
        }
        if self.interpolated_scale_aspect_ratio.is_nan()
            || self.interpolated_scale_aspect_ratio < 0.0
        {
            return Err(("interpolated_scale_aspect_ratio", "must be >= 0"));
        }
        if self.variance.iter().any(|&v| v.is_nan() || v <= 0.0) {
            return Err(("variance", "must be > 0"));
        }
        if !(0.0..=1.0).contains(&self.nms_threshold) {
            return Err(("nms_threshold", "must be within 0..1"));
        }
        if !(0.0..=1.0).contains(&self.confidence_threshold) {
            return Err(("confidence_threshold", "must be within 0..1"));
        }
        if self.top_k == 0 {
            return Err(("top_k", "must be > 0"));
        }
        Ok(())
    }

    /// Anchor (width, height) of each box of layer `layer` of `layers`, in [0..1] of the image.
    pub fn anchors(&self, layer: usize, layers: usize) -> Vec<(f64, f64)> {
        let scale = |k: usize| {
            if layers == 1 {
                self.min_scale
            } else if k < layers {
                self.min_scale + (self.max_scale - self.min_scale) * k as f64 / (layers - 1) as f64
            } else {
                1.0
            }
        };
        let box_of = |s: f64, ar: f64| (s * ar.sqrt(), s / ar.sqrt());
        if layer == 0 && self.reduce_boxes_in_lowest_layer {
            return vec![
                box_of(0.1, 1.0),
                box_of(scale(0), 2.0),
                box_of(scale(0), 0.5),
            ];
        }
        let s = scale(layer);
        let mut boxes: Vec<_> = self.aspect_ratios.iter().map(|&ar| box_of(s, ar)).collect();
        if self.interpolated_scale_aspect_ratio > 0.0 {
            boxes.push(box_of(
                (s * scale(layer + 1)).sqrt(),
                self.interpolated_scale_aspect_ratio,
            ));
        }
        boxes
    }
}

/// Why a text graph could not be made, naming the file or node.
#[derive(Debug, thiserror::Error)]
pub enum TextGraphError {
    #[error("frozen graph '{path}': {reason}")]
    Graph { path: String, reason: String },
    #[error("text graph: line {line}: {reason}")]
    Parse { line: usize, reason: String },
    #[error("text graph: {0}")]
    Structure(String),
}

/// The name of the output layer of the generated graph.
pub const OUTPUT_LAYER: &str = "detection_out";
/// The name of the input placeholder of the generated graph.
pub const INPUT_LAYER: &str = "image_tensor";

/// Reads the frozen graph (via `cv::dnn::writeTextGraph`) and rewrites it for OpenCV.
pub fn generate_ssd_text_graph(
    frozen_graph: &Path,
    ssd: &SsdGraphParams,
    width: i32,
    height: i32,
) -> Result<String, TextGraphError> {
    let graph_err = |reason: String| TextGraphError::Graph {
        path: frozen_graph.display().to_string(),
        reason,
    };
    if !frozen_graph.is_file() {
        return Err(graph_err("no such file".into()));
    }
    let tmp = std::env::temp_dir().join(format!(
        "cinepilot-text-graph-{}-{}.pbtxt",
        std::process::id(),
        shared_types::monotonic_ns()
    ));
    let model = frozen_graph
        .to_str()
        .ok_or_else(|| graph_err("path is not UTF-8".into()))?;
    let out = tmp.to_str().expect("temp path is UTF-8");
    let written = opencv::dnn::write_text_graph(model, out);
    let raw = written
        .map_err(|e| graph_err(e.message.clone()))
        .and_then(|()| std::fs::read_to_string(&tmp).map_err(|e| graph_err(e.to_string())));
    let _ = std::fs::remove_file(&tmp);
    rewrite_ssd(&raw?, ssd, width, height)
}

// ---------------------------------------------------------------------------------------------
// Protobuf text format: just enough to read what `TextFormat::PrintToString` writes.

/// A field value: a scalar token as written (`"SAME"`, `3`, `DT_FLOAT`, `true`) or a message.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Scalar(String),
    Message(Vec<(String, Value)>),
}

fn unquote(s: &str) -> String {
    s.trim_matches('"').to_string()
}

struct Parser<'a> {
    src: &'a [u8],
    pos: usize,
}

impl Parser<'_> {
    fn line(&self) -> usize {
        1 + self.src[..self.pos].iter().filter(|&&b| b == b'\n').count()
    }
    fn err(&self, reason: impl Into<String>) -> TextGraphError {
        TextGraphError::Parse {
            line: self.line(),
            reason: reason.into(),
        }
    }
    fn skip_ws(&mut self) {
        while let Some(&b) = self.src.get(self.pos) {
            if b == b'#' {
                while self.src.get(self.pos).is_some_and(|&b| b != b'\n') {
                    self.pos += 1;
                }
            } else if b.is_ascii_whitespace() {
                self.pos += 1;
            } else {
                break;
            }
        }
    }
    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.src.get(self.pos).copied()
    }
    fn word(&mut self) -> Result<String, TextGraphError> {
        self.skip_ws();
        let start = self.pos;
        while self
            .src
            .get(self.pos)
            .is_some_and(|&b| b.is_ascii_alphanumeric() || b"_-+.".contains(&b))
        {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(self.err("expected a field name or value"));
        }
        Ok(String::from_utf8_lossy(&self.src[start..self.pos]).into_owned())
    }
    fn string(&mut self) -> Result<String, TextGraphError> {
        let start = self.pos;
        self.pos += 1;
        loop {
            match self.src.get(self.pos) {
                None => return Err(self.err("unterminated string")),
                Some(b'\\') => self.pos += 2,
                Some(b'"') => {
                    self.pos += 1;
                    break;
                }
                Some(_) => self.pos += 1,
            }
        }
        Ok(String::from_utf8_lossy(&self.src[start..self.pos]).into_owned())
    }
    /// Fields until `}` (nested) or the end of the input (top level).
    fn fields(&mut self, nested: bool) -> Result<Vec<(String, Value)>, TextGraphError> {
        let mut out = Vec::new();
        loop {
            match self.peek() {
                None if nested => return Err(self.err("missing '}'")),
                None => return Ok(out),
                Some(b'}') if nested => {
                    self.pos += 1;
                    return Ok(out);
                }
                Some(_) => {}
            }
            let key = self.word()?;
            if self.peek() == Some(b':') {
                self.pos += 1;
            }
            let value = match self.peek() {
                Some(b'{') => {
                    self.pos += 1;
                    Value::Message(self.fields(true)?)
                }
                Some(b'"') => Value::Scalar(self.string()?),
                _ => Value::Scalar(self.word()?),
            };
            out.push((key, value));
        }
    }
}

fn parse(text: &str) -> Result<Vec<(String, Value)>, TextGraphError> {
    Parser {
        src: text.as_bytes(),
        pos: 0,
    }
    .fields(false)
}

fn print_fields(out: &mut String, fields: &[(String, Value)], depth: usize) {
    for (key, value) in fields {
        let pad = "  ".repeat(depth);
        match value {
            Value::Scalar(s) => {
                let _ = writeln!(out, "{pad}{key}: {s}");
            }
            Value::Message(m) => {
                let _ = writeln!(out, "{pad}{key} {{");
                print_fields(out, m, depth + 1);
                let _ = writeln!(out, "{pad}}}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Graph nodes.

struct Node {
    name: String,
    op: String,
    inputs: Vec<String>,
    /// `attr` (and any other) fields, verbatim.
    rest: Vec<(String, Value)>,
}

impl Node {
    fn new(name: &str, op: &str, inputs: &[&str]) -> Self {
        Self {
            name: name.into(),
            op: op.into(),
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            rest: Vec::new(),
        }
    }
    fn from_fields(fields: Vec<(String, Value)>) -> Result<Self, TextGraphError> {
        let mut node = Self::new("", "", &[]);
        for (k, v) in fields {
            match (k.as_str(), v) {
                ("name", Value::Scalar(s)) => node.name = unquote(&s),
                ("op", Value::Scalar(s)) => node.op = unquote(&s),
                ("input", Value::Scalar(s)) => node.inputs.push(unquote(&s)),
                ("device", _) => {}
                (_, v) => node.rest.push((k, v)),
            }
        }
        if node.name.is_empty() {
            return Err(TextGraphError::Structure("a node without a name".into()));
        }
        Ok(node)
    }
    fn attr(mut self, key: &str, value: Value) -> Self {
        self.rest.push((
            "attr".into(),
            Value::Message(vec![
                ("key".into(), Value::Scalar(format!("\"{key}\""))),
                ("value".into(), value),
            ]),
        ));
        self
    }
    fn print(&self, out: &mut String) {
        let mut fields = vec![
            (
                "name".to_string(),
                Value::Scalar(format!("\"{}\"", self.name)),
            ),
            ("op".to_string(), Value::Scalar(format!("\"{}\"", self.op))),
        ];
        for i in &self.inputs {
            fields.push(("input".into(), Value::Scalar(format!("\"{i}\""))));
        }
        fields.extend(self.rest.iter().cloned());
        print_fields(out, &[("node".into(), Value::Message(fields))], 0);
    }
}

fn scalar(key: &str, v: impl std::fmt::Display) -> Value {
    Value::Message(vec![(key.into(), Value::Scalar(v.to_string()))])
}

fn float_list(values: &[f64]) -> Value {
    let mut tensor = vec![
        ("dtype".into(), Value::Scalar("DT_FLOAT".into())),
        (
            "tensor_shape".into(),
            Value::Message(vec![(
                "dim".into(),
                Value::Message(vec![(
                    "size".into(),
                    Value::Scalar(values.len().to_string()),
                )]),
            )]),
        ),
    ];
    for v in values {
        tensor.push(("float_val".into(), Value::Scalar(format!("{}", *v as f32))));
    }
    Value::Message(vec![("tensor".into(), Value::Message(tensor))])
}

fn int_const(name: &str, v: i32) -> Node {
    Node::new(name, "Const", &[])
        .attr("dtype", scalar("type", "DT_INT32"))
        .attr(
            "value",
            Value::Message(vec![(
                "tensor".into(),
                Value::Message(vec![
                    ("dtype".into(), Value::Scalar("DT_INT32".into())),
                    ("tensor_shape".into(), Value::Message(vec![])),
                    ("int_val".into(), Value::Scalar(v.to_string())),
                ]),
            )]),
        )
}

/// Ops of the convolutional body that OpenCV imports as they are.
const KEPT_OPS: &[&str] = &[
    "Conv2D",
    "DepthwiseConv2dNative",
    "BiasAdd",
    "Add",
    "AddV2",
    "Mul",
    "Sub",
    "Relu",
    "Relu6",
    "FusedBatchNorm",
    "FusedBatchNormV3",
    "MaxPool",
    "AvgPool",
    "Pad",
    "ConcatV2",
];

/// The name a node's output is consumed under (`x:0` is `x`).
fn base_name(input: &str) -> &str {
    match input.strip_suffix(":0") {
        Some(b) => b,
        None => input,
    }
}

/// Rewrites the text form of a frozen TensorFlow SSD graph into one OpenCV's DNN runs (see the
/// module documentation). `width` x `height` is the network input size.
pub fn rewrite_ssd(
    raw: &str,
    ssd: &SsdGraphParams,
    width: i32,
    height: i32,
) -> Result<String, TextGraphError> {
    let mut nodes = Vec::new();
    for (key, value) in parse(raw)? {
        if let ("node", Value::Message(fields)) = (key.as_str(), value) {
            nodes.push(Node::from_fields(fields)?);
        }
    }
    let by_name: std::collections::HashMap<&str, &Node> =
        nodes.iter().map(|n| (n.name.as_str(), n)).collect();
    // Where an Identity chain ends.
    let resolve = |name: &str| -> String {
        let mut cur = base_name(name).to_string();
        for _ in 0..nodes.len() {
            match by_name.get(cur.as_str()) {
                Some(n) if n.op == "Identity" && !n.inputs.is_empty() => {
                    cur = base_name(&n.inputs[0]).to_string()
                }
                _ => break,
            }
        }
        cur
    };
    let body = |n: &Node| {
        (n.name.starts_with("FeatureExtractor/") || n.name.starts_with("BoxPredictor_"))
            && KEPT_OPS.contains(&n.op.as_str())
    };
    let layers = (0..)
        .take_while(|i| {
            by_name.contains_key(format!("BoxPredictor_{i}/ClassPredictor/BiasAdd").as_str())
        })
        .count();
    if layers == 0 {
        return Err(TextGraphError::Structure(
            "no 'BoxPredictor_0/ClassPredictor/BiasAdd': not a TensorFlow object-detection SSD"
                .into(),
        ));
    }

    let mut out_nodes: Vec<Node> =
        vec![Node::new(INPUT_LAYER, "Placeholder", &[]).attr("dtype", scalar("type", "DT_FLOAT"))];
    let mut first_input_bound = false;
    for n in nodes.iter().filter(|n| body(n)) {
        let mut inputs = Vec::with_capacity(n.inputs.len());
        for input in n.inputs.iter().filter(|i| !i.starts_with('^')) {
            let src = resolve(input);
            match by_name.get(src.split(':').next().unwrap_or("")) {
                Some(s) if s.op == "Const" || body(s) => inputs.push(src),
                // The pre-processor's output: the network input now.
                Some(s) if s.name.starts_with("Preprocessor/") => {
                    first_input_bound = true;
                    inputs.push(INPUT_LAYER.to_string());
                }
                _ => {
                    return Err(TextGraphError::Structure(format!(
                        "node '{}' reads '{src}', which the rewrite does not keep",
                        n.name
                    )))
                }
            }
        }
        out_nodes.push(Node {
            name: n.name.clone(),
            op: n.op.clone(),
            inputs,
            rest: n.rest.clone(),
        });
    }
    if !first_input_bound {
        return Err(TextGraphError::Structure(
            "no node of the feature extractor reads the pre-processor's output".into(),
        ));
    }

    // The head: flattened predictions, priors, sigmoid, DetectionOutput.
    let axis = "concat/axis_flatten";
    out_nodes.push(int_const(axis, -1));
    let mut priors = Vec::new();
    for kind in ["BoxEncodingPredictor", "ClassPredictor"] {
        let mut flat = Vec::new();
        for i in 0..layers {
            let name = format!("BoxPredictor_{i}/{kind}/Flatten");
            let src = format!("BoxPredictor_{i}/{kind}/BiasAdd");
            out_nodes.push(Node::new(&name, "Flatten", &[&src]));
            flat.push(name);
        }
        let mut inputs: Vec<&str> = flat.iter().map(String::as_str).collect();
        inputs.push(axis);
        out_nodes.push(Node::new(&format!("{kind}/concat"), "ConcatV2", &inputs));
    }
    out_nodes.push(Node::new(
        "ClassPredictor/concat/sigmoid",
        "Sigmoid",
        &["ClassPredictor/concat"],
    ));
    for i in 0..layers {
        let anchors = ssd.anchors(i, layers);
        let widths: Vec<f64> = anchors.iter().map(|a| a.0 * width as f64).collect();
        let heights: Vec<f64> = anchors.iter().map(|a| a.1 * height as f64).collect();
        let name = format!("PriorBox_{i}");
        let feature = format!("BoxPredictor_{i}/BoxEncodingPredictor/BiasAdd");
        out_nodes.push(
            Node::new(&name, "PriorBox", &[&feature, INPUT_LAYER])
                .attr("flip", scalar("b", false))
                .attr("clip", scalar("b", false))
                .attr("offset", scalar("f", 0.5))
                .attr("width", float_list(&widths))
                .attr("height", float_list(&heights))
                .attr("variance", float_list(&ssd.variance)),
        );
        priors.push(name);
    }
    let mut inputs: Vec<&str> = priors.iter().map(String::as_str).collect();
    inputs.push(axis);
    out_nodes.push(Node::new("PriorBox/concat", "ConcatV2", &inputs));
    out_nodes.push(
        Node::new(
            OUTPUT_LAYER,
            "DetectionOutput",
            &[
                "BoxEncodingPredictor/concat",
                "ClassPredictor/concat/sigmoid",
                "PriorBox/concat",
            ],
        )
        .attr("num_classes", scalar("i", ssd.num_classes + 1))
        .attr("share_location", scalar("b", true))
        .attr("background_label_id", scalar("i", 0))
        .attr("nms_threshold", scalar("f", ssd.nms_threshold))
        .attr("top_k", scalar("i", ssd.top_k))
        .attr("keep_top_k", scalar("i", ssd.top_k))
        .attr("code_type", scalar("s", "\"CENTER_SIZE\""))
        .attr(
            "confidence_threshold",
            scalar("f", ssd.confidence_threshold),
        )
        .attr("loc_pred_transposed", scalar("b", true)),
    );

    let mut text = String::from(
        "# Generated by cinepilot-detector (text_graph.rs) from the frozen graph; do not edit.\n",
    );
    for n in &out_nodes {
        n.print(&mut text);
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchors_follow_the_tensorflow_ssd_anchor_generator() {
        let p = SsdGraphParams::default();
        let l0 = p.anchors(0, 6);
        assert_eq!(l0.len(), 3);
        assert!((l0[0].0 - 0.1).abs() < 1e-12 && (l0[0].1 - 0.1).abs() < 1e-12);
        assert!((l0[1].0 - 0.2 * 2f64.sqrt()).abs() < 1e-12);
        let l1 = p.anchors(1, 6);
        assert_eq!(l1.len(), 6);
        assert!((l1[0].0 - 0.35).abs() < 1e-12);
        let l5 = p.anchors(5, 6);
        assert!((l5[5].0 - (0.95f64 * 1.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn text_format_round_trips_nested_messages_and_strings() {
        let raw = "node {\n  name: \"a{b\"\n  op: \"Conv2D\"\n  attr {\n    key: \"padding\"\n    value {\n      s: \"SAME\"\n    }\n  }\n}\nversions {\n  producer: 26\n}\n";
        let fields = parse(raw).unwrap();
        let mut out = String::new();
        print_fields(&mut out, &fields, 0);
        assert_eq!(out, raw);
        assert!(parse("node {\n  name: \"x\"\n").is_err());
    }

    #[test]
    fn rewrite_refuses_a_graph_without_box_predictors() {
        let raw = "node {\n  name: \"x\"\n  op: \"Placeholder\"\n}\n";
        let e = rewrite_ssd(raw, &SsdGraphParams::default(), 300, 300).unwrap_err();
        assert!(e.to_string().contains("BoxPredictor_0"), "{e}");
    }
}
