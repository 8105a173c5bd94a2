//! The Foxglove channels of one recording or live view, on one `foxglove::Context`: whatever
//! sinks the context has (an MCAP file, the WebSocket server, both) get the same channels.
//!
//! - a raw channel per topic, `/cinepilot/<topic>`, JSON with a JSON schema (`json.rs`): what
//!   replay reads back and what Foxglove plots (`/cinepilot/stats.series[0].p99_us`);
//! - the views of `views.rs`: `/camera/image` (JPEG, `foxglove.CompressedImage`, at
//!   `jpeg_hz`; frames have no raw channel, the JPEG is their record), `/camera/depth` (a depth
//!   camera's images, `foxglove.RawImage` `16UC1`, at `jpeg_hz`), `/camera/detections`,
//!   `/camera/track`, `/scene/trajectory`, `/scene/forecast`, `/scene/vehicle`,
//!   `/scene/truth`, `/tf`.
//!
//! Log time is the message's capture time, `stamp.t_origin_ns` (the measurement it derives
//! from), moved from CLOCK_MONOTONIC to Unix time by the offset between the two clocks taken
//! when the channels are made; where a publisher's origins step back (two publishers on
//! `stats`), the time is held at the channel's last one, so it is monotonic per channel.

use crate::json::{schema_of, AnyMessage};
use crate::views;
use foxglove::messages::{
    CompressedImage, FrameTransform, ImageAnnotations, RawImage, SceneUpdate,
};
use foxglove::{Channel, Context, Encode, PartialMetadata, RawChannel, Schema};
use opencv::core::Vector;
use opencv::prelude::*;
use shared_types::{monotonic_ns, DepthFrameHeader, FrameHeader};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The raw channel's topic of a bus topic.
pub fn raw_topic(topic: &str) -> String {
    format!("/cinepilot/{topic}")
}

/// The bus topic of a raw channel's topic, if it is one.
pub fn bus_topic(channel: &str) -> Option<&str> {
    channel.strip_prefix("/cinepilot/")
}

/// How the views are made.
#[derive(Debug, Clone, Copy)]
pub struct ViewOptions {
    /// [Hz] camera images written as JPEG (0: none).
    pub jpeg_hz: f64,
    /// JPEG quality, 0..=100.
    pub jpeg_quality: i32,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            jpeg_hz: 10.0,
            jpeg_quality: 80,
        }
    }
}

/// CLOCK_MONOTONIC -> Unix time, by the offset measured once.
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    unix_minus_mono_ns: i64,
}

impl Clock {
    pub fn now() -> Self {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i64)
            .unwrap_or(0);
        Self {
            unix_minus_mono_ns: unix - monotonic_ns() as i64,
        }
    }
    pub fn unix_ns(&self, mono_ns: u64) -> u64 {
        (mono_ns as i64)
            .saturating_add(self.unix_minus_mono_ns)
            .max(0) as u64
    }
}

/// What one channel carried.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    pub messages: u64,
    /// Messages whose log time was held at the channel's last (their origin stepped back).
    pub held: u64,
    last_log_ns: u64,
}

/// A typed Foxglove channel with its tally.
struct View<T: Encode> {
    channel: Channel<T>,
    tally: Tally,
}

impl<T: Encode> View<T> {
    fn new(ctx: &Arc<Context>, topic: &str) -> Self {
        Self {
            channel: ctx.channel_builder(topic).build(),
            tally: Tally::default(),
        }
    }
    fn log(&mut self, unix_ns: u64, make: impl FnOnce(u64) -> T) {
        let t = next_log_time(&mut self.tally, unix_ns);
        self.channel
            .log_with_meta(&make(t), PartialMetadata::with_log_time(t));
    }
}

fn next_log_time(tally: &mut Tally, unix_ns: u64) -> u64 {
    let t = if unix_ns < tally.last_log_ns {
        tally.held += 1;
        tally.last_log_ns
    } else {
        unix_ns
    };
    tally.last_log_ns = t;
    tally.messages += 1;
    t
}

/// Whether an image captured at `t` is due at `hz` after the one written at `last`.
fn image_due(hz: f64, last: Option<u64>, t: u64) -> bool {
    let period_ns = (1e9 / hz) as u64;
    // A frame at most 5 % early still counts, so 30 Hz frames give 10 Hz, not 7.5 Hz.
    last.is_none_or(|last| t.saturating_sub(last) >= period_ns - period_ns / 20)
}

/// Every channel of a recording or a live view.
pub struct Channels {
    clock: Clock,
    options: ViewOptions,
    raw: BTreeMap<&'static str, (Arc<RawChannel>, Tally)>,
    image: Option<View<CompressedImage>>,
    depth: Option<View<RawImage>>,
    detections: Option<View<ImageAnnotations>>,
    track: Option<View<ImageAnnotations>>,
    trajectory: Option<View<SceneUpdate>>,
    forecast: Option<View<SceneUpdate>>,
    vehicle: Option<View<SceneUpdate>>,
    tf: Option<View<FrameTransform>>,
    truth: Option<View<SceneUpdate>>,
    /// [ns, monotonic] capture time of the last frame written as JPEG.
    last_jpeg_ns: Option<u64>,
    /// [ns, monotonic] capture time of the last depth frame written.
    last_depth_ns: Option<u64>,
    pub jpeg_failed: u64,
}

impl Channels {
    /// Advertises the channels of `topics` (short names) on `ctx` at once, so every topic is
    /// a channel with a schema even if nothing is published on it.
    pub fn new(ctx: &Arc<Context>, topics: &[&'static str], options: ViewOptions) -> Self {
        fn view<T: Encode>(
            ctx: &Arc<Context>,
            topics: &[&str],
            source: &str,
            topic: &str,
        ) -> Option<View<T>> {
            topics.contains(&source).then(|| View::new(ctx, topic))
        }
        let mut raw = BTreeMap::new();
        for &topic in topics {
            let Some(schema) = schema_of(topic) else {
                continue;
            };
            let schema = Schema::new(
                format!("cinepilot.{topic}"),
                "jsonschema",
                schema.to_string().into_bytes(),
            );
            match ctx
                .channel_builder(raw_topic(topic))
                .message_encoding("json")
                .schema(schema)
                .build_raw()
            {
                Ok(ch) => {
                    raw.insert(topic, (ch, Tally::default()));
                }
                Err(e) => tracing::warn!(topic, "cannot make its channel: {e}"),
            }
        }
        Self {
            clock: Clock::now(),
            options,
            raw,
            image: (options.jpeg_hz > 0.0)
                .then(|| view(ctx, topics, "frames", "/camera/image"))
                .flatten(),
            depth: (options.jpeg_hz > 0.0)
                .then(|| view(ctx, topics, "depth_frames", "/camera/depth"))
                .flatten(),
            detections: view(ctx, topics, "detections", "/camera/detections"),
            track: view(ctx, topics, "track", "/camera/track"),
            trajectory: view(ctx, topics, "trajectory", "/scene/trajectory"),
            forecast: view(ctx, topics, "actor_forecast", "/scene/forecast"),
            vehicle: view(ctx, topics, "vehicle_state", "/scene/vehicle"),
            tf: view(ctx, topics, "vehicle_state", "/tf"),
            truth: view(ctx, topics, "sim_truth", "/scene/truth"),
            last_jpeg_ns: None,
            last_depth_ns: None,
            jpeg_failed: 0,
        }
    }

    /// Logs a message on its raw channel and on its views.
    pub fn on_message(&mut self, m: &AnyMessage) {
        let unix_ns = self.clock.unix_ns(m.stamp().t_origin_ns);
        if let Some((ch, tally)) = self.raw.get_mut(m.topic()).filter(|(ch, _)| ch.has_sinks()) {
            let t = next_log_time(tally, unix_ns);
            let bytes = serde_json::to_vec(&m.to_json()).unwrap_or_default();
            ch.log_with_meta(&bytes, PartialMetadata::with_log_time(t));
        }
        match m {
            AnyMessage::Detections(d) => log_view(&mut self.detections, unix_ns, |t| {
                views::detection_boxes(d, t)
            }),
            AnyMessage::Track(t) => {
                log_view(&mut self.track, unix_ns, |ts| views::track_box(t, ts))
            }
            AnyMessage::Trajectory(t) => log_view(&mut self.trajectory, unix_ns, |ts| {
                views::trajectory_scene(t, ts)
            }),
            AnyMessage::ActorForecast(f) => log_view(&mut self.forecast, unix_ns, |ts| {
                views::forecast_scene(f, ts)
            }),
            AnyMessage::VehicleState(s) => {
                log_view(&mut self.vehicle, unix_ns, |ts| views::vehicle_scene(s, ts));
                log_view(&mut self.tf, unix_ns, |ts| views::vehicle_transform(s, ts));
            }
            AnyMessage::SimTruth(t) => {
                log_view(&mut self.truth, unix_ns, |ts| views::truth_scene(t, ts))
            }
            _ => {}
        }
    }

    /// Writes a depth frame as a 16-bit raw image (`16UC1`, the sensor's counts; the unit is
    /// in `depth_frames`' header) at `jpeg_hz` like the camera's images.
    pub fn on_depth_frame(&mut self, header: &DepthFrameHeader, depth: &[u8]) {
        let t = header.stamp.t_origin_ns;
        if !image_due(self.options.jpeg_hz, self.last_depth_ns, t) {
            return;
        }
        let Some(view) = self.depth.as_mut().filter(|v| v.channel.has_sinks()) else {
            return;
        };
        self.last_depth_ns = Some(t);
        view.log(self.clock.unix_ns(t), |ts| RawImage {
            timestamp: Some(views::timestamp(ts)),
            frame_id: views::DEPTH_FRAME.into(),
            width: header.width,
            height: header.height,
            encoding: "16UC1".into(),
            step: header.stride,
            data: depth.to_vec().into(),
        });
    }

    /// Writes a frame as JPEG if `jpeg_hz` allows one now (by capture time).
    pub fn on_frame(&mut self, header: &FrameHeader, pixels: &[u8]) {
        // Nobody records or watches: no encoding.
        let Some(view) = self.image.as_mut().filter(|v| v.channel.has_sinks()) else {
            return;
        };
        let t = header.stamp.t_origin_ns;
        if !image_due(self.options.jpeg_hz, self.last_jpeg_ns, t) {
            return;
        }
        match jpeg(header, pixels, self.options.jpeg_quality) {
            Ok(data) => {
                self.last_jpeg_ns = Some(t);
                view.log(self.clock.unix_ns(t), |ts| CompressedImage {
                    timestamp: Some(views::timestamp(ts)),
                    frame_id: views::CAMERA_FRAME.into(),
                    data: data.into(),
                    format: "jpeg".into(),
                });
            }
            Err(e) => {
                self.jpeg_failed += 1;
                if self.jpeg_failed.is_power_of_two() {
                    tracing::warn!(failed = self.jpeg_failed, "frame not encoded as JPEG: {e}");
                }
            }
        }
    }

    /// Messages per channel (its Foxglove topic), with how many had their log time held.
    pub fn tallies(&self) -> BTreeMap<String, Tally> {
        let mut out: BTreeMap<String, Tally> = self
            .raw
            .iter()
            .map(|(t, (_, tally))| (raw_topic(t), *tally))
            .collect();
        out.extend(
            [
                tally_of(&self.image),
                tally_of(&self.detections),
                tally_of(&self.track),
                tally_of(&self.trajectory),
                tally_of(&self.forecast),
                tally_of(&self.vehicle),
                tally_of(&self.tf),
                tally_of(&self.truth),
            ]
            .into_iter()
            .flatten(),
        );
        out
    }
}

fn log_view<T: Encode>(v: &mut Option<View<T>>, unix_ns: u64, make: impl FnOnce(u64) -> T) {
    if let Some(v) = v {
        v.log(unix_ns, make);
    }
}

fn tally_of<T: Encode>(v: &Option<View<T>>) -> Option<(String, Tally)> {
    v.as_ref().map(|v| (v.channel.topic().to_string(), v.tally))
}

/// The frame's pixels as a JPEG file's bytes.
pub fn jpeg(header: &FrameHeader, pixels: &[u8], quality: i32) -> Result<Vec<u8>, String> {
    let m = frame_codec::FrameView::from_slice(header, pixels).map_err(|e| e.to_string())?;
    let mut out = Vector::<u8>::new();
    let params = Vector::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, quality]);
    let ok =
        opencv::imgcodecs::imencode(".jpg", &*m, &mut out, &params).map_err(|e| e.to_string())?;
    if !ok || out.is_empty() {
        return Err("OpenCV wrote no JPEG".into());
    }
    Ok(out.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_times_never_step_back_on_a_channel_and_holds_are_counted() {
        let mut t = Tally::default();
        let times: Vec<u64> = [10, 20, 15, 30]
            .iter()
            .map(|&x| next_log_time(&mut t, x))
            .collect();
        assert_eq!(times, [10, 20, 20, 30]);
        assert_eq!((t.messages, t.held), (4, 1));
        let c = Clock::now();
        let mono = monotonic_ns();
        let unix = c.unix_ns(mono);
        assert!(unix > 1_600_000_000_000_000_000, "Unix time, not boot time");
        assert_eq!(c.unix_ns(mono + 5) - unix, 5);
    }

    #[test]
    fn raw_channels_are_named_for_their_topic_and_back() {
        assert_eq!(raw_topic("stats"), "/cinepilot/stats");
        assert_eq!(bus_topic("/cinepilot/stats"), Some("stats"));
        assert_eq!(bus_topic("/camera/image"), None);
    }

    #[test]
    fn a_frame_becomes_a_jpeg() {
        let h = FrameHeader {
            width: 8,
            height: 4,
            stride: 24,
            pixel_format: shared_types::PixelFormat::Bgr8 as u32,
            ..Default::default()
        };
        let data = jpeg(&h, &[128u8; 96], 80).unwrap();
        assert_eq!(&data[..2], &[0xff, 0xd8]);
        assert!(jpeg(&h, &[0u8; 10], 80).is_err(), "too few pixels");
    }
}
