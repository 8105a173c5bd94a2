//! HOG back-end: OpenCV's HOG descriptor with its default people SVM (Dalal-Triggs, 64x128
//! window). Needs no model file; finds upright people only.

use crate::params::HogParams;
use crate::{DetectorError, Found};
use opencv::core::{Mat, Rect, Size, Vector};
use opencv::imgproc;
use opencv::objdetect::HOGDescriptor;
use opencv::prelude::*;
use shared_types::{ActorKind, BoxPx};

pub struct HogDetector {
    hog: HOGDescriptor,
    params: HogParams,
    small: Mat,
}

impl HogDetector {
    pub fn new(params: &HogParams) -> Result<Self, DetectorError> {
        let mut hog = HOGDescriptor::default()?;
        hog.set_svm_detector(HOGDescriptor::get_default_people_detector()?);
        Ok(Self {
            hog,
            params: params.clone(),
            small: Mat::default(),
        })
    }

    /// People on `image`, scored by squashing the SVM margin into 0..1.
    pub fn detect(&mut self, image: &Mat) -> Result<Vec<Found>, DetectorError> {
        let k = self.params.downscale;
        let input = if k > 1.0 {
            let size = Size::new(
                (image.cols() as f64 / k).round() as i32,
                (image.rows() as f64 / k).round() as i32,
            );
            imgproc::resize(image, &mut self.small, size, 0.0, 0.0, imgproc::INTER_AREA)?;
            &self.small
        } else {
            image
        };
        let mut rects = Vector::<Rect>::new();
        let mut weights = Vector::<f64>::new();
        let stride = self.params.win_stride;
        self.hog.detect_multi_scale_weights(
            input,
            &mut rects,
            &mut weights,
            self.params.hit_threshold,
            Size::new(stride, stride),
            Size::new(8, 8),
            self.params.scale,
            2.0,
            false,
        )?;
        let k = k as f32;
        Ok(rects
            .iter()
            .zip(weights.iter())
            .map(|(r, margin)| Found {
                bbox: BoxPx {
                    x: r.x as f32 * k,
                    y: r.y as f32 * k,
                    w: r.width as f32 * k,
                    h: r.height as f32 * k,
                },
                // Margin 0 (the SVM's boundary) -> 0.5, margin 1 -> 0.73.
                score: (1.0 / (1.0 + (-margin).exp())) as f32,
                kind: ActorKind::Person,
            })
            .collect())
    }
}
