//! The detector: boxes of people, cars, bicycles and motorcycles on one frame.
//!
//! Two back-ends behind [`Detector`]: OpenCV's DNN module running a model from the config
//! (TensorFlow, Caffe, ONNX or Darknet; by default the SSDLite MobileNetV2 person model with a
//! text graph this crate generates, see [`text_graph`]), and OpenCV's HOG people detector, which
//! needs no files and is the fallback when the model's files are missing. Free of IPC: the
//! process (`main.rs`) feeds it frames from shared memory.

pub mod dnn;
pub mod graph_cache;
pub mod hog;
pub mod params;
pub mod text_graph;

pub use params::{BackendKind, DetectorParams, Framework, OutputKind};

use opencv::core::{Mat, Rect, Vector};
use opencv::prelude::*;
use shared_types::{ActorKind, BoxPx, Detection, MAX_DETECTIONS};

/// One detected object, in the pixels of the frame it was found on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    pub bbox: BoxPx,
    /// [0..1]
    pub score: f32,
    pub kind: ActorKind,
}

impl Found {
    /// The bus form of this detection.
    pub fn to_detection(&self) -> Detection {
        Detection {
            bbox: self.bbox,
            score: self.score.clamp(0.0, 1.0),
            class: self.kind as u8,
            _pad: [0; 3],
        }
    }
}

/// Why the detector could not be built or could not run, naming the file or the step.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    #[error("model file '{path}' does not exist (detector.params.require_model is true)")]
    ModelMissing { path: String },
    #[error("model '{path}': {reason}")]
    Model { path: String, reason: String },
    #[error(transparent)]
    TextGraph(#[from] text_graph::TextGraphError),
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

enum Backend {
    Dnn(Box<dnn::DnnDetector>),
    Hog(hog::HogDetector),
}

/// A ready detector; [`Detector::detect`] runs it on one BGR image.
pub struct Detector {
    backend: Backend,
    params: DetectorParams,
    fallback: Option<String>,
}

impl Detector {
    /// Builds the configured detector. A missing model file falls back to HOG with one warning
    /// naming the path (see [`Detector::fallback_reason`]), unless `require_model` is set, which
    /// makes it [`DetectorError::ModelMissing`]. Sets OpenCV's thread count to `threads`.
    pub fn new(params: &DetectorParams) -> Result<Self, DetectorError> {
        opencv::core::set_num_threads(params.threads)?;
        let hog = |fallback| -> Result<Self, DetectorError> {
            Ok(Self {
                backend: Backend::Hog(hog::HogDetector::new(&params.hog)?),
                params: params.clone(),
                fallback,
            })
        };
        if params.backend == BackendKind::Hog {
            return hog(None);
        }
        let missing = std::iter::once(params.weights_path())
            .chain(params.config_path())
            .find(|p| !p.is_file());
        if let Some(path) = missing {
            let path = path.display().to_string();
            if params.require_model {
                return Err(DetectorError::ModelMissing { path });
            }
            let reason = format!(
                "model file '{path}' does not exist; falling back to the HOG people detector \
                 (set detector.params.require_model = true to refuse to start instead)"
            );
            tracing::warn!("{reason}");
            return hog(Some(reason));
        }
        Ok(Self {
            backend: Backend::Dnn(Box::new(dnn::DnnDetector::new(params)?)),
            params: params.clone(),
            fallback: None,
        })
    }

    /// `"dnn"` or `"hog"`: the back-end actually in use.
    pub fn backend_name(&self) -> &'static str {
        match self.backend {
            Backend::Dnn(_) => "dnn",
            Backend::Hog(_) => "hog",
        }
    }

    /// Why the detector runs HOG instead of the configured model, if it does.
    pub fn fallback_reason(&self) -> Option<&str> {
        self.fallback.as_deref()
    }

    /// Objects on `image` (8-bit BGR), best first, after the score threshold, the minimum size
    /// and per-class NMS; at most [`MAX_DETECTIONS`].
    pub fn detect(&mut self, image: &Mat) -> Result<Vec<Found>, DetectorError> {
        if image.empty() {
            return Ok(Vec::new());
        }
        let raw = match &mut self.backend {
            Backend::Dnn(d) => d.detect(image, &self.params)?,
            Backend::Hog(h) => h.detect(image)?,
        };
        let p = &self.params;
        let (w, h) = (image.cols() as f32, image.rows() as f32);
        let candidates: Vec<Found> = raw
            .into_iter()
            .filter(|f| f.score >= p.score_threshold && f.score.is_finite())
            .filter_map(|f| {
                Some(Found {
                    bbox: clip(f.bbox, w, h)?,
                    ..f
                })
            })
            .filter(|f| f.bbox.w >= p.min_box_px && f.bbox.h >= p.min_box_px)
            .collect();
        nms(candidates, p.nms_threshold)
    }
}

/// The box cut to the image; `None` if nothing of it is inside or it is not finite.
fn clip(b: BoxPx, w: f32, h: f32) -> Option<BoxPx> {
    if ![b.x, b.y, b.w, b.h].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (x0, y0) = (b.x.max(0.0), b.y.max(0.0));
    let (x1, y1) = ((b.x + b.w).min(w), (b.y + b.h).min(h));
    (x1 > x0 && y1 > y0).then_some(BoxPx {
        x: x0,
        y: y0,
        w: x1 - x0,
        h: y1 - y0,
    })
}

/// Per-class non-maximum suppression (OpenCV's `NMSBoxes`), best first.
fn nms(candidates: Vec<Found>, iou: f32) -> Result<Vec<Found>, DetectorError> {
    let mut out = Vec::new();
    for kind in [
        ActorKind::Person,
        ActorKind::Car,
        ActorKind::Bicycle,
        ActorKind::Motorcycle,
    ] {
        let of_kind: Vec<&Found> = candidates.iter().filter(|f| f.kind == kind).collect();
        if of_kind.is_empty() {
            continue;
        }
        let boxes: Vector<Rect> = of_kind
            .iter()
            .map(|f| {
                Rect::new(
                    f.bbox.x.round() as i32,
                    f.bbox.y.round() as i32,
                    f.bbox.w.round().max(1.0) as i32,
                    f.bbox.h.round().max(1.0) as i32,
                )
            })
            .collect();
        let scores: Vector<f32> = of_kind.iter().map(|f| f.score).collect();
        let mut keep = Vector::<i32>::new();
        opencv::dnn::nms_boxes(&boxes, &scores, 0.0, iou, &mut keep, 1.0, 0)?;
        out.extend(keep.iter().map(|i| *of_kind[i as usize]));
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out.truncate(MAX_DETECTIONS);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn found(x: f32, score: f32, kind: ActorKind) -> Found {
        Found {
            bbox: BoxPx {
                x,
                y: 10.0,
                w: 50.0,
                h: 100.0,
            },
            score,
            kind,
        }
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes_of_one_class_only() {
        let out = nms(
            vec![
                found(10.0, 0.6, ActorKind::Person),
                found(12.0, 0.9, ActorKind::Person),
                found(11.0, 0.5, ActorKind::Car),
                found(300.0, 0.7, ActorKind::Person),
            ],
            0.45,
        )
        .unwrap();
        let scores: Vec<f32> = out.iter().map(|f| f.score).collect();
        assert_eq!(scores, vec![0.9, 0.7, 0.5]);
    }

    #[test]
    fn boxes_are_clipped_to_the_image_and_nan_boxes_dropped() {
        let b = clip(
            BoxPx {
                x: -10.0,
                y: 5.0,
                w: 30.0,
                h: 1000.0,
            },
            640.0,
            480.0,
        )
        .unwrap();
        assert_eq!((b.x, b.w, b.h), (0.0, 20.0, 475.0));
        let nan = BoxPx { x: f32::NAN, ..b };
        assert!(clip(nan, 640.0, 480.0).is_none());
        let outside = BoxPx { x: 700.0, ..b };
        assert!(clip(outside, 640.0, 480.0).is_none());
    }
}
