//! The camera process's own settings, `[camera.params]` of the system configuration.
//!
//! They live here rather than in `rt_config` because the simulated view reads the planner's
//! [`MapSpec`], and `rt_config` depends on no process crate.

use serde::Deserialize;
use std::path::PathBuf;
use world::MapSpec;

/// OpenCV's sample pedestrian footage, from Debian's `opencv-doc`.
pub use rt_config::VTEST_AVI;

/// `[camera.params]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraParams {
    pub source: CameraSource,
    /// How an image of another aspect ratio than `[frames]` fills the frame: `letterbox`
    /// (default: all of it, black bars), `crop` (the centre, filling the frame) or `stretch`.
    #[serde(default)]
    pub fit: frame_codec::Fit,
}

/// Where the camera's frames come from: `[camera.params.source] kind = ...`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum CameraSource {
    /// A video file read with OpenCV, paced in real time.
    File {
        path: PathBuf,
        /// Start again at the end instead of stopping.
        #[serde(default = "yes", rename = "loop")]
        looping: bool,
        /// [Hz] pacing; absent: the file's own frame rate.
        fps: Option<f64>,
    },
    /// A V4L2 device (`/dev/videoN`) through OpenCV's `CAP_V4L2` back end.
    V4l2(V4l2Params),
    /// A GStreamer pipeline ending in `appsink`, through OpenCV's `CAP_GSTREAMER` back end.
    Gstreamer {
        /// e.g. `videotestsrc ! videoconvert ! appsink`.
        pipeline: String,
    },
    /// The simulator's rendered view of its ground truth.
    Sim(Box<SimViewParams>),
}

impl Default for CameraSource {
    fn default() -> Self {
        Self::File {
            path: PathBuf::from(VTEST_AVI),
            looping: true,
            fps: None,
        }
    }
}

fn yes() -> bool {
    true
}

/// A V4L2 device and the mode asked of it (the driver may pick the nearest it supports; the
/// mode it picked is logged).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct V4l2Params {
    /// `/dev/videoN`.
    pub device: PathBuf,
    /// [px] requested capture width; absent: the driver's default.
    pub width: Option<u32>,
    /// [px] requested capture height.
    pub height: Option<u32>,
    /// [Hz] requested frame rate.
    pub fps: Option<f64>,
    /// Four characters, e.g. `MJPG` or `YUYV`.
    pub fourcc: Option<String>,
}

/// The simulated camera: a pinhole at the drone's true position with the camera's true attitude.
/// The image size is the system's `[frames]` size.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimViewParams {
    /// [Hz] frames rendered per second.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// [deg] vertical field of view (square pixels, principal point at the centre). The
    /// planner's framing assumes 60. Ignored when `intrinsics` is given.
    #[serde(default = "default_vfov")]
    pub vertical_fov_deg: f64,
    /// Explicit pinhole intrinsics in pixels of the `[frames]` image.
    #[serde(default)]
    pub intrinsics: Option<Intrinsics>,
    /// The world: obstacles (`primitives`) and terrain (`height_map`), in the planner's format;
    /// relative paths are resolved from the config file. Absent: flat, empty ground.
    #[serde(default)]
    pub map: Option<MapSpec>,
    /// [R, G, B] sky colour at the zenith.
    #[serde(default = "default_sky_zenith")]
    pub sky_zenith_rgb: [u8; 3],
    /// [R, G, B] sky colour at the horizon.
    #[serde(default = "default_sky_horizon")]
    pub sky_horizon_rgb: [u8; 3],
    /// [R, G, B] mean ground colour (the texture varies around it).
    #[serde(default = "default_ground")]
    pub ground_rgb: [u8; 3],
    /// The video people are cut out of for the actor's imagery.
    #[serde(default = "default_actor_video")]
    pub actor_video: PathBuf,
}

/// Pinhole intrinsics [px].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

fn default_rate() -> f64 {
    30.0
}
fn default_vfov() -> f64 {
    60.0
}
fn default_sky_zenith() -> [u8; 3] {
    [70, 120, 200]
}
fn default_sky_horizon() -> [u8; 3] {
    [190, 210, 230]
}
fn default_ground() -> [u8; 3] {
    [105, 125, 75]
}
fn default_actor_video() -> PathBuf {
    PathBuf::from(VTEST_AVI)
}

impl SimViewParams {
    /// The intrinsics for a `width` x `height` image.
    pub fn intrinsics(&self, width: u32, height: u32) -> Intrinsics {
        self.intrinsics.unwrap_or_else(|| {
            let fy = 0.5 * height as f64 / (0.5 * self.vertical_fov_deg.to_radians()).tan();
            Intrinsics {
                fx: fy,
                fy,
                cx: 0.5 * width as f64,
                cy: 0.5 * height as f64,
            }
        })
    }
}

impl CameraParams {
    /// Checks values serde cannot: the key (under `camera.params`) and why.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |key: &str, why: String| Err((format!("source.{key}"), why));
        match &self.source {
            CameraSource::File { fps, .. } => {
                if let Some(f) = fps {
                    if !(f.is_finite() && *f > 0.0) {
                        return bad("fps", format!("must be a positive rate, got {f}"));
                    }
                }
            }
            CameraSource::V4l2(v) => {
                if let Some(f) = v.fps {
                    if !(f.is_finite() && f > 0.0) {
                        return bad("fps", format!("must be a positive rate, got {f}"));
                    }
                }
                if let Some(c) = &v.fourcc {
                    if c.chars().count() != 4 || !c.is_ascii() {
                        return bad("fourcc", format!("'{c}' is not four ASCII characters"));
                    }
                }
                for (key, v) in [("width", v.width), ("height", v.height)] {
                    if v == Some(0) {
                        return bad(key, "must be positive".into());
                    }
                }
            }
            CameraSource::Gstreamer { pipeline } => {
                if pipeline.trim().is_empty() {
                    return bad("pipeline", "is empty".into());
                }
            }
            CameraSource::Sim(s) => {
                if !(s.rate_hz.is_finite() && s.rate_hz > 0.0 && s.rate_hz <= 1000.0) {
                    return bad(
                        "rate_hz",
                        format!("must be in (0, 1000] Hz, got {}", s.rate_hz),
                    );
                }
                if !(s.vertical_fov_deg > 1.0 && s.vertical_fov_deg < 170.0) {
                    return bad(
                        "vertical_fov_deg",
                        format!("must be in (1, 170) degrees, got {}", s.vertical_fov_deg),
                    );
                }
                if let Some(k) = s.intrinsics {
                    if ![k.fx, k.fy].iter().all(|v| v.is_finite() && *v > 0.0)
                        || ![k.cx, k.cy].iter().all(|v| v.is_finite())
                    {
                        return bad("intrinsics", format!("{k:?} needs finite fx, fy > 0"));
                    }
                }
                if let Some(map) = &s.map {
                    if let Err(e) = map.primitives(std::path::Path::new("map")) {
                        return bad("map", e.to_string());
                    }
                }
            }
        }
        Ok(())
    }
}

/// The process's params check, through the one trait every process uses.
impl rt_config::Params for CameraParams {
    fn validate(&self) -> Result<(), rt_config::ParamError> {
        CameraParams::validate(self).map_err(|(key, why)| rt_config::ParamError::new(key, why))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<CameraParams, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn file_source_keeps_its_syntax() {
        let p = parse("[source]\nkind = \"file\"\npath = \"/x.avi\"\nloop = false\n").unwrap();
        match p.source {
            CameraSource::File { path, looping, fps } => {
                assert_eq!(path, PathBuf::from("/x.avi"));
                assert!(!looping);
                assert_eq!(fps, None);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn sim_source_gets_defaults_and_a_map() {
        let p = parse(
            "[source]\nkind = \"sim\"\n[source.map]\nbounds = { min = [-10, -10, 0], max = [10, 10, 5] }\nvoxel_size_m = 0.5\nprimitives = [{ type = \"sphere\", center = [1, 2, 3], radius = 1.0 }]\n",
        )
        .unwrap();
        let CameraSource::Sim(s) = &p.source else {
            panic!("{:?}", p.source)
        };
        assert_eq!(s.rate_hz, 30.0);
        let k = s.intrinsics(640, 480);
        assert!((k.fy - 415.69).abs() < 0.01, "{k:?}");
        assert_eq!((k.cx, k.cy), (320.0, 240.0));
        assert_eq!(s.map.as_ref().unwrap().primitives.len(), 1);
        p.validate().unwrap();
    }

    #[test]
    fn v4l2_and_gstreamer_sources_parse_and_validate() {
        let p = parse("[source]\nkind = \"v4l2\"\ndevice = \"/dev/video0\"\nwidth = 640\nheight = 480\nfps = 30\nfourcc = \"MJPG\"\n").unwrap();
        p.validate().unwrap();
        let p = parse("[source]\nkind = \"v4l2\"\ndevice = \"/dev/video0\"\nfourcc = \"MJPEG\"\n")
            .unwrap();
        assert_eq!(p.validate().unwrap_err().0, "source.fourcc");
        let p = parse("[source]\nkind = \"gstreamer\"\npipeline = \" \"\n").unwrap();
        assert_eq!(p.validate().unwrap_err().0, "source.pipeline");
    }

    #[test]
    fn unknown_kind_and_keys_are_rejected() {
        assert!(parse("[source]\nkind = \"webcam\"\n").is_err());
        assert!(parse("[source]\nkind = \"sim\"\nfov = 60\n").is_err());
    }

    #[test]
    fn bad_sim_values_name_the_key() {
        let p = parse("[source]\nkind = \"sim\"\nrate_hz = 0\n").unwrap();
        assert_eq!(p.validate().unwrap_err().0, "source.rate_hz");
        let p = parse(
            "[source]\nkind = \"sim\"\n[source.map]\nbounds = { min = [0, 0, 0], max = [1, 1, 1] }\nvoxel_size_m = 0.5\nprimitives = [{ type = \"sphere\", center = [1, 2, 3], radius = -1.0 }]\n",
        )
        .unwrap();
        let (key, why) = p.validate().unwrap_err();
        assert_eq!(key, "source.map");
        assert!(why.contains("radius"), "{why}");
    }
}
