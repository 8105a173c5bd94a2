//! The simulator's camera view as a frame source: renders the latest ground truth
//! ([`SimTruth`]) it was given, paced at `rate_hz`.
//!
//! The frame's capture time is the truth's `stamp.t_origin_ns`, the moment of the simulated state
//! the image shows, as a real camera stamps the exposure: end-to-end latency downstream then
//! includes the simulator-to-camera hop and the render. A frame rendered from a truth older than
//! two frame periods counts as late ([`FrameSource::late`]); the process keeps publishing it, so
//! a stalled simulator shows as frames with old stamps, not as silence.

mod objects;
pub mod render;
pub mod sprites;
mod terrain_raster;

pub use render::{ActorInView, Palette, Renderer, Scene};
pub use sprites::SpriteSet;

use crate::params::SimViewParams;
use crate::{Captured, FrameSource, SourceError};
use shared_types::SimTruth;
use std::path::Path;
use std::sync::Arc;

/// Loads the scene of `params.map` (primitives and height map; paths relative to
/// `config_file`). Errors name the file or the map field.
pub fn load_scene(params: &SimViewParams, config_file: &Path) -> Result<Scene, SourceError> {
    let Some(map) = &params.map else {
        return Ok(Scene::default());
    };
    let err = |reason: String| SourceError::Open {
        source_name: format!("sim view map in {}", config_file.display()),
        reason,
    };
    let primitives = map
        .primitives(config_file)
        .map_err(|e| err(e.to_string()))?;
    let terrain = match &map.height_map {
        None => None,
        Some(hm) => {
            let base = config_file.parent().unwrap_or(Path::new("."));
            Some(hm.load(base).map_err(|e| err(e.to_string()))?)
        }
    };
    Ok(Scene {
        primitives,
        terrain,
    })
}

/// The rendered view, paced like a camera.
pub struct SimSource {
    name: String,
    renderer: Renderer,
    period_ns: u64,
    truth: Option<SimTruth>,
    start_ns: Option<u64>,
    emitted: u64,
    dropped: u64,
    late: u64,
}

impl SimSource {
    /// A `width` x `height` view of the scene in `params`; `config_file` anchors relative paths.
    pub fn open(
        params: &SimViewParams,
        width: u32,
        height: u32,
        config_file: &Path,
        sprites: Arc<SpriteSet>,
    ) -> Result<Self, SourceError> {
        let scene = load_scene(params, config_file)?;
        let palette = Palette {
            sky_zenith_rgb: params.sky_zenith_rgb,
            sky_horizon_rgb: params.sky_horizon_rgb,
            ground_rgb: params.ground_rgb,
        };
        let renderer = Renderer::new(
            width,
            height,
            params.intrinsics(width, height),
            palette,
            scene,
            sprites,
        )
        .map_err(|e| SourceError::Open {
            source_name: "sim view".into(),
            reason: e.to_string(),
        })?;
        Ok(Self {
            name: "sim view".into(),
            renderer,
            period_ns: (1e9 / params.rate_hz) as u64,
            truth: None,
            start_ns: None,
            emitted: 0,
            dropped: 0,
            late: 0,
        })
    }

    fn due_ns(&self, k: u64) -> u64 {
        self.start_ns.unwrap_or(0) + k * self.period_ns
    }

    /// The renderer, for what the last frame showed.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }
}

impl FrameSource for SimSource {
    fn name(&self) -> &str {
        &self.name
    }

    /// Due once a truth has arrived and the next frame time is within half a period, so that
    /// a loop ticking at the same rate with jitter does not miss frames.
    fn due(&mut self, now_ns: u64) -> bool {
        if self.truth.is_none() {
            return false;
        }
        self.start_ns.get_or_insert(now_ns);
        now_ns + self.period_ns / 2 >= self.due_ns(self.emitted)
    }

    fn capture(&mut self, now_ns: u64) -> Result<Captured<'_>, SourceError> {
        let Some(truth) = self.truth else {
            return Err(SourceError::Read {
                source_name: self.name.clone(),
                reason: "no sim_truth received yet".into(),
            });
        };
        self.start_ns.get_or_insert(now_ns);
        while self.due_ns(self.emitted + 1) + self.period_ns / 2 <= now_ns {
            self.emitted += 1;
            self.dropped += 1;
        }
        if truth.stamp.t_origin_ns + 2 * self.period_ns < now_ns {
            self.late += 1;
        }
        let index = self.emitted;
        self.emitted += 1;
        let image = self
            .renderer
            .render(&truth)
            .map_err(|e| SourceError::Read {
                source_name: self.name.clone(),
                reason: e.to_string(),
            })?;
        Ok(Captured {
            image,
            t_capture_ns: truth.stamp.t_origin_ns,
            source_index: index,
        })
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }

    fn late(&self) -> u64 {
        self.late
    }

    fn wants_truth(&self) -> bool {
        true
    }

    fn set_truth(&mut self, truth: &SimTruth) {
        self.truth = Some(*truth);
    }
}
