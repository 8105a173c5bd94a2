//! OpenCV DNN back-end: loads the configured model and reads its boxes.

use crate::graph_cache::ssd_text_graph;
use crate::params::{DetectorParams, Framework, OutputKind};
use crate::text_graph::OUTPUT_LAYER;
use crate::{DetectorError, Found};
use opencv::core::{Mat, Scalar, Size, Vector, CV_32F};
use opencv::dnn::{self, Net};
use opencv::prelude::*;
use shared_types::BoxPx;
use std::path::Path;

/// A loaded network and the names of the outputs to read.
pub struct DnnDetector {
    net: Net,
    outputs: Vector<String>,
    blob: Mat,
    results: Vector<Mat>,
}

fn path_str(p: &Path) -> Result<&str, DetectorError> {
    p.to_str().ok_or_else(|| DetectorError::Model {
        path: p.display().to_string(),
        reason: "path is not UTF-8".into(),
    })
}

impl DnnDetector {
    /// Loads the model files named by `params` (which must exist).
    pub fn new(params: &DetectorParams) -> Result<Self, DetectorError> {
        let m = &params.model;
        let weights = params.weights_path();
        let config = params.config_path();
        let model_err = |reason: String| DetectorError::Model {
            path: weights.display().to_string(),
            reason,
        };
        let need_config = |what: &str| {
            config
                .as_deref()
                .ok_or_else(|| model_err(format!("needs detector.params.model.config ({what})")))
        };
        let w = path_str(&weights)?;
        let mut net = match m.framework {
            Framework::Tensorflow => match &config {
                Some(c) => dnn::read_net_from_tensorflow(w, path_str(c)?),
                None => {
                    let text = ssd_text_graph(&weights, &m.ssd, m.input_width, m.input_height)?;
                    let model = std::fs::read(&weights).map_err(|e| model_err(e.to_string()))?;
                    dnn::read_net_from_tensorflow_buffer(
                        &Vector::from_slice(&model),
                        &Vector::from_slice(text.as_bytes()),
                    )
                }
            },
            Framework::Caffe => {
                dnn::read_net_from_caffe(path_str(need_config("the .prototxt")?)?, w)
            }
            Framework::Onnx => dnn::read_net_from_onnx(w),
            Framework::Darknet => {
                dnn::read_net_from_darknet(path_str(need_config("the .cfg")?)?, w)
            }
        }
        .map_err(|e| model_err(e.message))?;
        if net.empty()? {
            return Err(model_err("OpenCV read an empty network".into()));
        }
        net.set_preferable_backend(dnn::DNN_BACKEND_OPENCV)?;
        net.set_preferable_target(dnn::DNN_TARGET_CPU)?;
        let outputs = match m.output {
            // The generated graph has other dangling nodes (OpenCV lists them); read its head.
            OutputKind::Ssd if config.is_none() && m.framework == Framework::Tensorflow => {
                Vector::<String>::from_iter([OUTPUT_LAYER])
            }
            _ => net.get_unconnected_out_layers_names()?,
        };
        Ok(Self {
            net,
            outputs,
            blob: Mat::default(),
            results: Vector::new(),
        })
    }

    /// Raw detections of the mapped classes on `image` (before threshold and NMS).
    pub fn detect(
        &mut self,
        image: &Mat,
        params: &DetectorParams,
    ) -> Result<Vec<Found>, DetectorError> {
        let m = &params.model;
        self.blob = dnn::blob_from_image(
            image,
            m.scale,
            Size::new(m.input_width, m.input_height),
            Scalar::new(m.mean[0], m.mean[1], m.mean[2], 0.0),
            m.swap_rb,
            false,
            CV_32F,
        )?;
        self.net.set_input(&self.blob, "", 1.0, Scalar::default())?;
        self.net.forward(&mut self.results, &self.outputs)?;
        let (w, h) = (image.cols() as f32, image.rows() as f32);
        let mut out = Vec::new();
        for result in self.results.iter() {
            let data = result.data_typed::<f32>()?;
            match m.output {
                OutputKind::Ssd => {
                    for row in data.chunks_exact(7) {
                        let (class, score) = (row[1], row[2]);
                        if class.is_nan() || class < 0.0 || score < params.score_threshold {
                            continue;
                        }
                        let Some(kind) = params.kind_of(class as u32) else {
                            continue;
                        };
                        let (x0, y0, x1, y1) = (row[3] * w, row[4] * h, row[5] * w, row[6] * h);
                        out.push(Found {
                            bbox: BoxPx {
                                x: x0,
                                y: y0,
                                w: x1 - x0,
                                h: y1 - y0,
                            },
                            score,
                            kind,
                        });
                    }
                }
                OutputKind::Yolo => {
                    let cols = result.cols().max(0) as usize;
                    if cols <= 5 {
                        continue;
                    }
                    for row in data.chunks_exact(cols) {
                        let (class, score) =
                            row[5..]
                                .iter()
                                .enumerate()
                                .fold(
                                    (0, f32::MIN),
                                    |best, (i, &s)| if s > best.1 { (i, s) } else { best },
                                );
                        if score < params.score_threshold {
                            continue;
                        }
                        let Some(kind) = params.kind_of(class as u32) else {
                            continue;
                        };
                        let (bw, bh) = (row[2] * w, row[3] * h);
                        out.push(Found {
                            bbox: BoxPx {
                                x: row[0] * w - bw / 2.0,
                                y: row[1] * h - bh / 2.0,
                                w: bw,
                                h: bh,
                            },
                            score,
                            kind,
                        });
                    }
                }
            }
        }
        Ok(out)
    }
}
