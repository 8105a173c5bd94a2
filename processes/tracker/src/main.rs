//! cinepilot-tracker: KCF on every frame, re-initialised from `detections`, aimed by the
//! `shot`; publishes `track` and `gimbal_cmd` per frame, stamped with the frame's capture time.
//! With `actor_in_view` read, a lost track makes the gimbal search around the forecast.

use frame_codec::FrameReader;
use harness::{
    Control, Counter, Cycle, Event, Exit, FrameSubscriber, Input, Port, Publisher, Schedule, Setup,
    Stage, StartError, Throttle,
};
use shared_types::{
    track_status, ActorInView, ActorKind, Detection, Detections, GimbalCmd, Shot, Track,
};
use tracker::search::search_command;
use tracker::{gimbal_command, Cue, GimbalPd, Search, Target, TargetTracker, TrackerParams};

fn main() {
    harness::run::<TrackerStage>("tracker");
}

struct TrackerStage {
    frames: Port<FrameSubscriber>,
    detections: Input<Detections>,
    shots: Option<Input<Shot>>,
    cues: Option<Input<ActorInView>>,
    track_pub: Publisher<Track>,
    gimbal_pub: Publisher<GimbalCmd>,
    tracker: TargetTracker,
    pd: GimbalPd,
    search: Search,
    target: Target,
    /// The newest detections not yet given to the tracker.
    pending: Option<Vec<Detection>>,
    last_status: u8,
    detector_silent: bool,
    reader: FrameReader,
    failures: Counter,
    failures_log: Throttle,
    /// Box errors the gimbal PD ignored because they were not finite.
    pd_ignored: Counter,
}

impl Stage for TrackerStage {
    type Params = TrackerParams;
    const SCHEDULE: Schedule = Schedule::OnData;

    fn new(params: TrackerParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        if params.threads > 0 {
            opencv::core::set_num_threads(params.threads).map_err(|e| {
                StartError::Startup(format!("tracker.params.threads = {}: {e}", params.threads))
            })?;
        }
        Ok(Self {
            frames: ctx.subscribe_frames()?,
            detections: ctx.subscribe()?,
            shots: ctx.subscribe_optional()?,
            cues: ctx.subscribe_optional()?,
            track_pub: ctx.publish()?,
            gimbal_pub: ctx.publish()?,
            target: Target {
                kind: params.kind().expect("validated"),
                sp_x: params.sp_x,
                sp_y: params.sp_y,
            },
            pd: GimbalPd::new(params.pd.clone()),
            search: Search::new(params.search.clone()),
            tracker: TargetTracker::new(params),
            pending: None,
            last_status: u8::MAX,
            detector_silent: false,
            reader: FrameReader::new("track"),
            failures: ctx.counter("failures"),
            failures_log: Throttle::default(),
            pd_ignored: ctx.counter("pd_ignored"),
        })
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if self.frames.has_data(event) {
            self.on_frame(cycle);
        } else if self.detections.has_data(event) {
            let pending = &mut self.pending;
            self.detections.take_each(|d| {
                *pending = Some(d.items[..d.n as usize].to_vec());
            });
            if self.detector_silent && self.pending.is_some() {
                self.detector_silent = false;
                tracing::info!("re-detections again");
            }
        } else if let Some(cues) = self.cues.as_ref().filter(|c| c.has_data(event)) {
            let search = &mut self.search;
            cues.take_each(|c| search.on_cue(c));
        } else if self.shots.as_ref().is_some_and(|s| s.has_data(event)) {
            self.on_shot();
        } else if self.frames.missed(event) {
            tracing::debug!("no frames within the deadline");
        } else if self.detections.missed(event) && !self.detector_silent {
            self.detector_silent = true;
            tracing::warn!("no re-detections within the deadline; tracking on KCF alone");
        }
        Control::Continue
    }

    fn stop(&mut self, exit: Exit) {
        tracing::info!(?exit, "tracker stopped");
    }
}

impl TrackerStage {
    fn on_frame(&mut self, cycle: &mut Cycle<'_>) {
        let rec = &mut *cycle.recorder;
        let Some(frame) = self.reader.take_latest(&self.frames, rec) else {
            return;
        };
        let header = *frame.header();
        let t_frame = header.stamp.t_origin_ns;
        self.tracker
            .set_cue(self.search.fresh_cue(t_frame).map(Cue::of));
        let (tracker, pending, target) = (&mut self.tracker, &self.pending, &self.target);
        let state = self.reader.process(rec, frame, |image| {
            tracker.step(image, t_frame, pending.as_deref(), target)
        });
        let state = match state {
            Ok(s) => s,
            Err(e) => {
                self.failures.incr();
                if let Some(since_last) = self.failures_log.hit() {
                    let failures = self.failures.get();
                    tracing::warn!(failures, since_last, "tracking failed: {e}");
                }
                return;
            }
        };
        self.pending = None;
        if state.status != self.last_status {
            tracing::info!(status = state.status, counters = ?self.tracker.counters(), "track status");
            self.last_status = state.status;
        }
        let (yaw, pitch, hold) = if state.status == track_status::LOST {
            if !self.search.active() {
                self.pd.reset();
            }
            let was = self.search.counters.searches;
            let cmd = search_command(&mut self.pd, &mut self.search, &self.target, t_frame);
            if self.search.counters.searches != was {
                tracing::info!("track lost: searching around the forecast");
            }
            cmd
        } else {
            if self.search.active() {
                // The scan's error history is not the box's.
                self.search.end();
                self.pd.reset();
                tracing::info!(counters = ?self.search.counters, "search over");
            }
            gimbal_command(&mut self.pd, &state, t_frame)
        };
        self.pd_ignored.set(self.pd.ignored());
        let sent = self
            .track_pub
            .send_with(t_frame, |m| {
                m.frame_seq = header.stamp.seq;
                m.bbox = state.bbox;
                m.err_x = state.err_x as f32;
                m.err_y = state.err_y as f32;
                m.status = state.status;
            })
            .and_then(|()| {
                self.gimbal_pub.send_with(t_frame, |m| {
                    m.yaw_rate_rad_s = yaw;
                    m.pitch_rate_rad_s = pitch;
                    m.hold = hold as u8;
                })
            });
        if let Err(e) = sent {
            tracing::warn!("cannot publish track / gimbal command: {e}");
        }
    }

    fn on_shot(&mut self) {
        let Some(shot) = self.shots.as_ref().and_then(|s| s.take_latest()) else {
            return;
        };
        let kind = ActorKind::from_u8(shot.actor_kind).unwrap_or(self.target.kind);
        if kind != self.target.kind {
            self.tracker.drop_track();
            self.pd.reset();
        }
        self.target = Target {
            kind,
            sp_x: shot.sp_x,
            sp_y: shot.sp_y,
        };
        tracing::info!(?kind, sp_x = shot.sp_x, sp_y = shot.sp_y, "new shot");
    }
}
