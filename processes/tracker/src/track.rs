//! Following one target: KCF on every frame, confirmed and corrected by detections.
//!
//! KCF is fast and smooth but drifts, ignores scale and fails on occlusion; the detector is
//! slow but absolute. Each frame KCF moves the box; when a detection of the target's class
//! overlaps the box (IoU, or centre distance for small boxes) it confirms the track, and if the
//! box has drifted from it (IoU below `reinit_iou`) KCF restarts on the detection. Without
//! confirmation the track goes COASTING after `coast_after_s` and LOST after `lost_after_s`; a
//! KCF failure holds the box as COASTING for `failed_lost_after_s`. A lost track is re-acquired
//! from the detection of the right class nearest to where the forecast puts the actor in the
//! frame (when the caller gives it, [`TargetTracker::set_cue`]), else to the desired screen
//! position. With the forecast in view, a box that is far from it (in its standard deviations)
//! or of a height the actor could not have there is not taken. A track starts only when
//! `acquire_detections` detector outputs in a row agree on it, so a detection seen once (a
//! false positive on a wall while the actor is hidden) does not become the target.
//!
//! KCF runs on the frame scaled towards `track_width` pixels wide (its cost grows with the
//! search window, 2.5 times the box), but not below the scale that keeps the target
//! `min_track_box_px` high: KCF loses small pedestrians. The scale is chosen when KCF starts
//! and kept until it restarts.

use crate::params::TrackerParams;
use opencv::core::{Mat, Ptr, Rect, Size};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::tracking::{TrackerKCF, TrackerKCF_Params};
use shared_types::{track_status, ActorInView, ActorKind, BoxPx, Detection};

/// What to film: the actor's class and where on screen it should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub kind: ActorKind,
    /// [0..1] desired screen position (0 = left / top).
    pub sp_x: f64,
    pub sp_y: f64,
}

/// The track after one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackState {
    /// One of [`track_status`].
    pub status: u8,
    /// [px] the box on the frame (zero when LOST).
    pub bbox: BoxPx,
    /// [0..1 of the image] box centre - desired position (0 when LOST).
    pub err_x: f64,
    pub err_y: f64,
    /// The box is measured on this frame (KCF succeeded or a detection set it); false while a
    /// KCF failure holds the last box.
    pub measured: bool,
}

/// Where the forecast puts the actor in a frame, to re-acquire it by (from `actor_in_view`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cue {
    /// [px] the forecast actor's centre, when it projects into the frame.
    pub at_px: Option<(f32, f32)>,
    /// [px] one standard deviation of the forecast's position, on the image.
    pub sigma_px: f32,
    /// [px] the height the actor's box would have at the forecast; 0 when not known.
    pub height_px: f32,
    /// The forecast range's relative standard deviation.
    pub range_rel_std: f32,
}

impl Cue {
    pub fn of(v: &ActorInView) -> Self {
        Self {
            at_px: (v.in_image == 1).then_some((v.x_px, v.y_px)),
            sigma_px: v.sigma_px,
            height_px: v.height_px,
            range_rel_std: v.sigma_rad.min(1.5).tan() as f32,
        }
    }

    /// Whether box `b` could be the forecast actor: near where the forecast puts it (within
    /// `sigmas` standard deviations plus the actor's height) and of a height within `ratio`
    /// (widened by the range's uncertainty) of the forecast's. `sigmas` 0 admits every box.
    pub fn admits(&self, b: &BoxPx, sigmas: f32, ratio: f32) -> bool {
        if sigmas <= 0.0 {
            return true;
        }
        if let Some((x, y)) = self.at_px {
            let (cx, cy) = centre(b);
            let reach = sigmas * self.sigma_px + self.height_px.max(b.h);
            if (cx - x).hypot(cy - y) > reach {
                return false;
            }
        }
        if self.height_px > 0.0 {
            let r = ratio * (1.0 + sigmas * self.range_rel_std);
            let k = b.h / self.height_px;
            if !(k >= 1.0 / r && k <= r) {
                return false;
            }
        }
        true
    }
}

/// Counters for the stats and the logs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerCounters {
    pub acquisitions: u64,
    pub reinits: u64,
    pub kcf_failures: u64,
    pub losses: u64,
    /// Detections dropped as degenerate (NaN, empty, tiny).
    pub bad_detections: u64,
    /// Detections not taken to re-acquire: too far from the forecast or of the wrong size.
    pub gated: u64,
    /// Boxes a new track might have started from, which the next detector outputs did not
    /// confirm (or not yet).
    pub unconfirmed: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum TrackerError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

pub struct TargetTracker {
    params: TrackerParams,
    kcf: Option<Ptr<TrackerKCF>>,
    /// [px] current box on the full frame, if there is a track.
    bbox: Option<BoxPx>,
    last_confirm_ns: u64,
    failed_since_ns: Option<u64>,
    /// Scale of the image KCF was started on (full frame -> tracking image).
    kcf_scale: f64,
    /// The last box of a lost track and when it was lost, to re-acquire the same actor.
    last_seen: Option<(BoxPx, u64)>,
    /// Where the forecast puts the actor in the next frame, to re-acquire it by.
    cue: Option<Cue>,
    /// A box a new track may start from: when it was seen and by how many detector outputs in
    /// a row.
    tentative: Option<(BoxPx, u64, u32)>,
    counters: TrackerCounters,
}

fn centre(b: &BoxPx) -> (f32, f32) {
    (b.x + b.w / 2.0, b.y + b.h / 2.0)
}

impl TargetTracker {
    pub fn new(params: TrackerParams) -> Self {
        Self {
            params,
            kcf: None,
            bbox: None,
            last_confirm_ns: 0,
            failed_since_ns: None,
            kcf_scale: 1.0,
            last_seen: None,
            cue: None,
            tentative: None,
            counters: TrackerCounters::default(),
        }
    }

    /// Where the forecast puts the actor in the next frame, or `None`: a lost track is
    /// re-acquired from the detection nearest to it that it admits.
    pub fn set_cue(&mut self, cue: Option<Cue>) {
        self.cue = cue;
    }

    pub fn counters(&self) -> TrackerCounters {
        self.counters
    }

    fn usable(&self, b: &BoxPx, w: f32, h: f32) -> bool {
        let m = self.params.min_box_px;
        [b.x, b.y, b.w, b.h].iter().all(|v| v.is_finite())
            && b.w >= m
            && b.h >= m
            && b.x < w
            && b.y < h
            && b.x + b.w > 0.0
            && b.y + b.h > 0.0
    }

    /// Scale from the full frame to the image KCF runs on for a target box `b`: down to
    /// `track_width`, but never so far that the box gets lower than `min_track_box_px`.
    fn scale_for(&self, image: &Mat, b: &BoxPx) -> f64 {
        let w = self.params.track_width;
        if w == 0 || w as i32 >= image.cols() {
            return 1.0;
        }
        let floor = w as f64 / image.cols() as f64;
        let keep_box = self.params.min_track_box_px as f64 / b.h.max(1.0) as f64;
        floor.max(keep_box).min(1.0)
    }

    fn start_kcf(&mut self, image: &Mat, b: &BoxPx) -> Result<bool, TrackerError> {
        let scale = self.scale_for(image, b);
        let scaled = scaled(image, scale)?;
        let track_image = scaled.as_ref().unwrap_or(image);
        let (iw, ih) = (track_image.cols(), track_image.rows());
        let x0 = ((b.x as f64 * scale).round() as i32).clamp(0, iw - 2);
        let y0 = ((b.y as f64 * scale).round() as i32).clamp(0, ih - 2);
        let x1 = (((b.x + b.w) as f64 * scale).round() as i32).clamp(x0 + 2, iw);
        let y1 = (((b.y + b.h) as f64 * scale).round() as i32).clamp(y0 + 2, ih);
        let mut kcf_params = TrackerKCF_Params::default()?;
        kcf_params.detect_thresh = self.params.kcf_detect_thresh;
        let mut kcf = TrackerKCF::create(kcf_params)?;
        match kcf.init(track_image, Rect::new(x0, y0, x1 - x0, y1 - y0)) {
            Ok(()) => {
                self.kcf = Some(kcf);
                self.kcf_scale = scale;
                Ok(true)
            }
            Err(e) => {
                tracing::debug!("KCF refused to start on {b:?}: {e}");
                self.kcf = None;
                Ok(false)
            }
        }
    }

    /// Advances the track by one frame (`image`, 8-bit BGR, captured at `t_ns`), using
    /// `detections` if the detector delivered some since the last frame (boxes in this frame's
    /// pixels; they may be a few frames old).
    pub fn step(
        &mut self,
        image: &Mat,
        t_ns: u64,
        detections: Option<&[Detection]>,
        target: &Target,
    ) -> Result<TrackState, TrackerError> {
        let (w, h) = (image.cols() as f32, image.rows() as f32);
        let mut measured = false;

        // 1. KCF moves the box.
        let scale = self.kcf_scale;
        if let Some(kcf) = self.kcf.as_mut() {
            let scaled = scaled(image, scale)?;
            let mut r = Rect::default();
            let ok = kcf
                .update(scaled.as_ref().unwrap_or(image), &mut r)
                .unwrap_or(false);
            let b = BoxPx {
                x: (r.x as f64 / scale) as f32,
                y: (r.y as f64 / scale) as f32,
                w: (r.width as f64 / scale) as f32,
                h: (r.height as f64 / scale) as f32,
            };
            if ok && self.usable(&b, w, h) {
                self.bbox = Some(b);
                self.failed_since_ns = None;
                measured = true;
            } else {
                self.counters.kcf_failures += 1;
                self.kcf = None;
                self.failed_since_ns.get_or_insert(t_ns);
            }
        }

        // 2. Detections confirm, correct or (re-)acquire.
        if let Some(dets) = detections {
            let mut candidates = Vec::with_capacity(dets.len());
            for d in dets {
                if !self.usable(&d.bbox, w, h) {
                    self.counters.bad_detections += 1;
                } else if d.class == target.kind as u8 && d.score >= self.params.min_score {
                    candidates.push(d.bbox);
                }
            }
            match self.bbox {
                Some(current) => {
                    if let Some((d, overlap)) = self.best_match(&current, &candidates) {
                        self.last_confirm_ns = t_ns;
                        if self.kcf.is_none() || overlap < self.params.reinit_iou {
                            if self.start_kcf(image, d)? {
                                self.counters.reinits += 1;
                                self.failed_since_ns = None;
                            }
                            self.bbox = Some(*d);
                            measured = true;
                        }
                    }
                }
                None => {
                    if let Some(cue) = self.cue {
                        let before = candidates.len();
                        let (k, r) = (self.params.gate_sigmas, self.params.gate_height_ratio);
                        candidates.retain(|d| cue.admits(d, k, r));
                        self.counters.gated += (before - candidates.len()) as u64;
                    }
                    // The box a new track is starting from, seen again ...
                    let gap_ns = (self.params.acquire_gap_s * 1e9) as u64;
                    let tentative = self
                        .tentative
                        .filter(|&(_, t, _)| t_ns.saturating_sub(t) <= gap_ns);
                    let continuing = tentative.and_then(|(b, _, n)| {
                        self.best_match(&b, &candidates).map(|(d, _)| (d, n + 1))
                    });
                    // ... else the same actor again if it reappears near where it was lost ...
                    let recent = self.last_seen.filter(|&(_, t)| {
                        t_ns.saturating_sub(t) as f64 * 1e-9 <= self.params.lost_after_s
                    });
                    let same = recent.and_then(|(last, _)| {
                        let (lx, ly) = centre(&last);
                        let reach = 2.0 * self.params.confirm_centre_dist * last.w.hypot(last.h);
                        candidates
                            .iter()
                            .map(|d| (d, (centre(d).0 - lx).hypot(centre(d).1 - ly)))
                            .filter(|&(_, dist)| dist <= reach)
                            .min_by(|a, b| a.1.total_cmp(&b.1))
                            .map(|(d, _)| d)
                    });
                    // ... else the one nearest where the forecast puts it ...
                    let hinted = self.cue.and_then(|c| c.at_px).and_then(|(hx, hy)| {
                        candidates.iter().min_by(|a, b| {
                            let dist = |d: &BoxPx| (centre(d).0 - hx).hypot(centre(d).1 - hy);
                            dist(a).total_cmp(&dist(b))
                        })
                    });
                    // ... else the one nearest the desired screen position.
                    let fresh = same.or(hinted).or_else(|| {
                        candidates.iter().min_by(|a, b| {
                            let dist = |d: &BoxPx| {
                                let (x, y) = centre(d);
                                (x / w - target.sp_x as f32).hypot(y / h - target.sp_y as f32)
                            };
                            dist(a).total_cmp(&dist(b))
                        })
                    });
                    // A box not seen again in time, or not in this output, starts no track.
                    let expired = self.tentative.is_some() && tentative.is_none();
                    let replaced = tentative.is_some() && continuing.is_none() && fresh.is_some();
                    if expired || replaced {
                        self.counters.unconfirmed += 1;
                        self.tentative = None;
                    }
                    let chosen = continuing.or(fresh.map(|d| (d, 1)));
                    if let Some((d, n)) = chosen {
                        if n < self.params.acquire_detections {
                            self.tentative = Some((*d, t_ns, n));
                        } else if self.start_kcf(image, d)? {
                            self.tentative = None;
                            self.counters.acquisitions += 1;
                            self.bbox = Some(*d);
                            self.last_confirm_ns = t_ns;
                            self.failed_since_ns = None;
                            measured = true;
                        }
                    }
                }
            }
        }

        // 3. Status.
        let Some(b) = self.bbox else {
            return Ok(lost());
        };
        let age_s = t_ns.saturating_sub(self.last_confirm_ns) as f64 * 1e-9;
        let failed_s = self
            .failed_since_ns
            .map(|t| t_ns.saturating_sub(t) as f64 * 1e-9);
        if age_s > self.params.lost_after_s
            || failed_s.is_some_and(|s| s > self.params.failed_lost_after_s)
        {
            self.drop_track();
            return Ok(lost());
        }
        let status = if age_s > self.params.coast_after_s || failed_s.is_some() {
            track_status::COASTING
        } else {
            track_status::TRACKING
        };
        let (cx, cy) = centre(&b);
        Ok(TrackState {
            status,
            bbox: b,
            err_x: cx as f64 / w as f64 - target.sp_x,
            err_y: cy as f64 / h as f64 - target.sp_y,
            measured,
        })
    }

    /// The candidate that confirms box `b` (IoU at least `confirm_iou`, or its centre within
    /// `confirm_centre_dist` of `b`'s diagonals), the most overlapping first, then the nearest;
    /// with its IoU.
    fn best_match<'c>(&self, b: &BoxPx, candidates: &'c [BoxPx]) -> Option<(&'c BoxPx, f32)> {
        let (cx, cy) = centre(b);
        let diag = b.w.hypot(b.h);
        candidates
            .iter()
            .map(|d| {
                let (dx, dy) = centre(d);
                (d, b.iou(d), (dx - cx).hypot(dy - cy) / diag)
            })
            .filter(|&(_, o, dist)| {
                o >= self.params.confirm_iou || dist <= self.params.confirm_centre_dist
            })
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.2.total_cmp(&a.2)))
            .map(|(d, o, _)| (d, o))
    }

    /// Forgets the target (the shot changed class, or the track was lost).
    pub fn drop_track(&mut self) {
        if let Some(b) = self.bbox {
            self.counters.losses += 1;
            self.last_seen = Some((
                b,
                self.last_confirm_ns.max(self.failed_since_ns.unwrap_or(0)),
            ));
        }
        self.kcf = None;
        self.bbox = None;
        self.failed_since_ns = None;
        self.tentative = None;
    }
}

/// `image` scaled by `scale` (< 1), or `None` at scale 1.
fn scaled(image: &Mat, scale: f64) -> Result<Option<Mat>, TrackerError> {
    if scale >= 1.0 {
        return Ok(None);
    }
    let size = Size::new(
        (image.cols() as f64 * scale).round() as i32,
        (image.rows() as f64 * scale).round() as i32,
    );
    let mut out = Mat::default();
    imgproc::resize(image, &mut out, size, 0.0, 0.0, imgproc::INTER_LINEAR)?;
    Ok(Some(out))
}

fn lost() -> TrackState {
    TrackState {
        status: track_status::LOST,
        bbox: BoxPx::default(),
        err_x: 0.0,
        err_y: 0.0,
        measured: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC3};

    fn bx(x: f32, y: f32, w: f32, h: f32) -> BoxPx {
        BoxPx { x, y, w, h }
    }

    fn det(b: BoxPx, kind: ActorKind) -> Detection {
        Detection {
            bbox: b,
            score: 0.9,
            class: kind as u8,
            _pad: [0; 3],
        }
    }

    /// A grey 640x480 image with a textured block at `b`.
    fn scene(b: BoxPx) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(480, 640, CV_8UC3, Scalar::all(90.0)).unwrap();
        for y in 0..b.h as i32 {
            for x in 0..b.w as i32 {
                let v = if ((x / 6 + y / 6) as u32).is_multiple_of(2) {
                    250
                } else {
                    10
                };
                let px = m
                    .at_2d_mut::<opencv::core::Vec3b>(b.y as i32 + y, b.x as i32 + x)
                    .unwrap();
                *px = opencv::core::Vec3b::from([v, v / 2, 255 - v]);
            }
        }
        m
    }

    const PERSON: Target = Target {
        kind: ActorKind::Person,
        sp_x: 0.5,
        sp_y: 0.5,
    };

    const FRAME_NS: u64 = 33_000_000;

    /// Two frames with the same detections (a track needs two detector outputs to start);
    /// the state after the second.
    fn acquire(t: &mut TargetTracker, img: &Mat, t_ns: u64, dets: &[Detection]) -> TrackState {
        let first = t.step(img, t_ns, Some(dets), &PERSON).unwrap();
        assert_eq!(
            first.status,
            track_status::LOST,
            "one output starts no track"
        );
        t.step(img, t_ns + FRAME_NS, Some(dets), &PERSON).unwrap()
    }

    #[test]
    fn acquires_the_target_class_nearest_the_desired_position_and_follows_it() {
        let mut t = TargetTracker::new(TrackerParams::default());
        let b = bx(300.0, 200.0, 60.0, 120.0);
        let dets = [
            det(bx(20.0, 20.0, 60.0, 120.0), ActorKind::Person),
            det(b, ActorKind::Person),
            det(bx(310.0, 210.0, 60.0, 120.0), ActorKind::Car),
        ];
        let s = acquire(&mut t, &scene(b), 0, &dets);
        assert_eq!(s.status, track_status::TRACKING);
        assert_eq!(s.bbox, b);
        // The block moves 4 px a frame to the right; KCF follows without detections.
        let mut last = s;
        for k in 1..=10u64 {
            let moved = bx(300.0 + 4.0 * k as f32, 200.0, 60.0, 120.0);
            last = t
                .step(&scene(moved), (k + 1) * FRAME_NS, None, &PERSON)
                .unwrap();
            assert!(last.measured);
        }
        assert!(
            last.bbox.iou(&bx(340.0, 200.0, 60.0, 120.0)) > 0.6,
            "{last:?}"
        );
        assert!(last.err_x > 0.0, "right of the centre");
    }

    #[test]
    fn without_detections_the_track_coasts_then_is_lost_and_is_reacquired() {
        let p = TrackerParams::default();
        let mut t = TargetTracker::new(p.clone());
        let b = bx(300.0, 200.0, 60.0, 120.0);
        let img = scene(b);
        acquire(&mut t, &img, 0, &[det(b, ActorKind::Person)]);
        let at = |s: f64| (s * 1e9) as u64;
        let s = t
            .step(&img, at(p.coast_after_s + 0.1), None, &PERSON)
            .unwrap();
        assert_eq!(s.status, track_status::COASTING);
        let s = t
            .step(&img, at(p.lost_after_s + 0.1), None, &PERSON)
            .unwrap();
        assert_eq!(s.status, track_status::LOST);
        let s = acquire(
            &mut t,
            &img,
            at(p.lost_after_s + 0.2),
            &[det(b, ActorKind::Person)],
        );
        assert_eq!(s.status, track_status::TRACKING);
        assert_eq!(t.counters().acquisitions, 2);
        assert_eq!(t.counters().losses, 1);
    }

    #[test]
    fn a_lost_actor_is_reacquired_where_the_forecast_puts_it_not_nearest_the_centre() {
        let mut t = TargetTracker::new(TrackerParams::default());
        // A bystander at the centre, the actor (by the forecast) near the left edge.
        let (bystander, actor) = (bx(290.0, 180.0, 60.0, 120.0), bx(40.0, 200.0, 60.0, 120.0));
        let dets = [
            det(bystander, ActorKind::Person),
            det(actor, ActorKind::Person),
        ];
        t.set_cue(Some(cue_at(75.0, 255.0)));
        let s = acquire(&mut t, &scene(actor), 0, &dets);
        assert_eq!(s.status, track_status::TRACKING);
        assert!(s.bbox.x < 100.0, "took the bystander: {:?}", s.bbox);
        assert_eq!(
            t.counters().gated,
            2,
            "the bystander, far from the forecast, twice"
        );
        let mut unhinted = TargetTracker::new(TrackerParams::default());
        let s = acquire(&mut unhinted, &scene(actor), 0, &dets);
        assert!(
            s.bbox.x > 200.0,
            "without a forecast, the one nearest the centre"
        );
    }

    /// A confident forecast of a 120 px tall actor centred at (x, y).
    fn cue_at(x: f32, y: f32) -> Cue {
        Cue {
            at_px: Some((x, y)),
            sigma_px: 15.0,
            height_px: 120.0,
            range_rel_std: 0.05,
        }
    }

    #[test]
    fn a_detection_seen_once_does_not_become_the_target() {
        // A false positive in one detector output (the actor hidden), then outputs without it.
        let p = TrackerParams::default();
        let mut t = TargetTracker::new(p.clone());
        let ghost = bx(300.0, 200.0, 60.0, 120.0);
        let img = scene(ghost);
        let s = t
            .step(&img, 0, Some(&[det(ghost, ActorKind::Person)]), &PERSON)
            .unwrap();
        assert_eq!(s.status, track_status::LOST);
        for k in 1..30u64 {
            let s = t.step(&img, k * FRAME_NS, Some(&[]), &PERSON).unwrap();
            assert_eq!(s.status, track_status::LOST, "frame {k}");
        }
        assert_eq!(t.counters().acquisitions, 0);
        assert_eq!(t.counters().unconfirmed, 1);
        // A second sighting long after the first starts nothing either: it is a first again.
        let s = t
            .step(
                &img,
                40 * FRAME_NS,
                Some(&[det(ghost, ActorKind::Person)]),
                &PERSON,
            )
            .unwrap();
        assert_eq!(s.status, track_status::LOST);
    }

    #[test]
    fn boxes_far_from_a_confident_forecast_or_of_a_height_it_rules_out_are_not_reacquired() {
        let mut t = TargetTracker::new(TrackerParams::default());
        t.set_cue(Some(cue_at(100.0, 260.0)));
        let far = bx(400.0, 200.0, 60.0, 120.0);
        let tiny = bx(95.0, 250.0, 12.0, 24.0);
        let huge = bx(20.0, 100.0, 160.0, 330.0);
        let dets = [
            det(far, ActorKind::Person),
            det(tiny, ActorKind::Person),
            det(huge, ActorKind::Person),
        ];
        for k in 0..5u64 {
            let s = t
                .step(&scene(far), k * FRAME_NS, Some(&dets), &PERSON)
                .unwrap();
            assert_eq!(s.status, track_status::LOST, "frame {k}: {s:?}");
        }
        assert_eq!(t.counters().gated, 15);
        // The actor itself, where and as tall as forecast, is taken.
        let actor = bx(70.0, 200.0, 60.0, 118.0);
        let s = acquire(
            &mut t,
            &scene(actor),
            10 * FRAME_NS,
            &[det(actor, ActorKind::Person)],
        );
        assert_eq!(s.status, track_status::TRACKING);
    }

    #[test]
    fn an_uncertain_forecast_admits_boxes_further_away_and_no_gate_admits_all() {
        let b = bx(400.0, 200.0, 60.0, 120.0);
        let confident = cue_at(100.0, 260.0);
        assert!(!confident.admits(&b, 3.0, 2.0));
        let unsure = Cue {
            sigma_px: 120.0,
            ..confident
        };
        assert!(unsure.admits(&b, 3.0, 2.0));
        assert!(confident.admits(&b, 0.0, 2.0), "gate_sigmas = 0: no gate");
        // Out of the image: no position to gate by, the height still counts.
        let off = Cue {
            at_px: None,
            ..confident
        };
        assert!(off.admits(&b, 3.0, 2.0));
        assert!(!off.admits(&bx(400.0, 200.0, 10.0, 20.0), 3.0, 2.0));
        // Unknown height (0): position only.
        let no_height = Cue {
            height_px: 0.0,
            ..confident
        };
        assert!(no_height.admits(&bx(95.0, 250.0, 12.0, 24.0), 3.0, 2.0));
    }

    #[test]
    fn nan_and_degenerate_detections_are_dropped_and_counted() {
        let mut t = TargetTracker::new(TrackerParams::default());
        let img = scene(bx(300.0, 200.0, 60.0, 120.0));
        let dets = [
            det(bx(f32::NAN, 200.0, 60.0, 120.0), ActorKind::Person),
            det(bx(300.0, 200.0, 0.0, 120.0), ActorKind::Person),
            det(bx(300.0, 200.0, 60.0, f32::INFINITY), ActorKind::Person),
        ];
        let s = t.step(&img, 0, Some(&dets), &PERSON).unwrap();
        assert_eq!(s.status, track_status::LOST);
        assert_eq!(t.counters().bad_detections, 3);
    }
}
