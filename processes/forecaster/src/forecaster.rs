//! The actor forecaster: filters the actor's GPS fixes and vision sightings, alone or
//! together, and predicts its next seconds.
//!
//! Both are position measurements of the same filter, each with its own gate and counters: a
//! GPS fix with the covariance its reported accuracy gives, a vision sighting with the one its
//! localisation computed. They arrive with different delays, so a measurement older than the
//! track (which the other source moved on) by up to `max_lag_s` is carried forward to the
//! track's time with the estimated velocity, its covariance grown by the velocity's and the
//! process noise's over the lag; an older one is dropped as too late. A source's run of
//! rejections re-initialises the filter only while the other source is not being accepted:
//! when GPS agrees with the track and vision does not, vision is what is wrong (another person
//! tracked), not the track.
//!
//! Fix handling, in order: malformed fixes (NaN, infinite, negative accuracy) are refused with
//! an error; the first fix initialises the filter at rest; a fix not newer than the last one is
//! dropped as a duplicate or as out of order; a gap longer than `max_gap_s` resets the filter at
//! the new fix, since a prediction across it would be meaningless; otherwise the filter predicts
//! to the fix time and gates the fix on the squared Mahalanobis distance of its innovation.
//! A rejected fix still advances the prediction (it is treated as a missing fix, so the
//! covariance and with it the gate widen). After `reinit_after_rejections` consecutive
//! rejections the filter re-initialises at the newest fix, with the mean velocity of the
//! rejected run: a persistent disagreement is the actor, not noise. Every outcome is counted.
//!
//! The GPS's bias (metres, wandering over a minute) is a state of the filter while vision makes
//! it observable (`[gps_bias]`): from the first accepted sighting on, a fix measures position
//! plus bias, so the fixes add their relative information and their bias is learnt; a restart
//! keeps it. Before any sighting, and `3 * tau_s` after the last, the bias is not estimated
//! and GPS alone is the plain filter: alone, its bias cannot be told from the actor's position,
//! so the estimate follows the fixes (bias included) and the bias is left at its prior, zero.
//! The reported position covariance then adds the bias's stationary variance: the filter
//! knows where the fixes are, not how far they are from the actor.

use nalgebra::{Matrix3, Vector3};

use crate::config::{FilterConfig, ForecastConfig, ForecasterConfig, GpsBiasConfig, MotionModel};
use crate::kalman::{Dynamics, KinematicKf, Observation};

/// One position fix of the actor, already in the local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// Measurement time [s], monotonic.
    pub t_s: f64,
    /// Position [m], local ENU.
    pub pos_enu_m: Vector3<f64>,
    /// Reported horizontal std dev [m]; 0 = not reported.
    pub h_std_m: f64,
    /// Reported vertical std dev [m]; 0 = not reported.
    pub v_std_m: f64,
}

/// Why a fix was refused before reaching the filter.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum InvalidFix {
    #[error("fix time is not finite: {0}")]
    NonFiniteTime(f64),
    #[error("fix position is not finite: {0:?}")]
    NonFinitePosition([f64; 3]),
    #[error("fix accuracy must be finite and >= 0: h {h_std_m} m, v {v_std_m} m")]
    BadAccuracy { h_std_m: f64, v_std_m: f64 },
    #[error("sighting covariance is not a finite, symmetric, positive definite 3x3 matrix")]
    BadCovariance,
}

/// Where a measurement comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The actor's GPS module.
    Gps = 0,
    /// The camera: the tracker's box localised (the localiser's `localise`).
    Vision = 1,
}

/// One vision sighting of the actor, in the local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionFix {
    /// The frame's capture time [s], monotonic.
    pub t_s: f64,
    /// Position [m], local ENU, in the same convention as the GPS fixes.
    pub pos_enu_m: Vector3<f64>,
    /// [m²] its covariance.
    pub cov_m2: Matrix3<f64>,
}

impl VisionFix {
    fn validate(&self) -> Result<(), InvalidFix> {
        if !self.t_s.is_finite() {
            return Err(InvalidFix::NonFiniteTime(self.t_s));
        }
        if !self.pos_enu_m.iter().all(|c| c.is_finite()) {
            return Err(InvalidFix::NonFinitePosition(self.pos_enu_m.into()));
        }
        let c = &self.cov_m2;
        let symmetric = (c - c.transpose()).abs().max() <= 1e-9 * c.abs().max().max(1.0);
        if !(c.iter().all(|v| v.is_finite()) && symmetric && nalgebra::Cholesky::new(*c).is_some())
        {
            return Err(InvalidFix::BadCovariance);
        }
        Ok(())
    }
}

/// A position measurement of either source.
#[derive(Debug, Clone, Copy)]
struct Measurement {
    t_s: f64,
    z: Vector3<f64>,
    r: Matrix3<f64>,
    source: Source,
}

/// What the filter did with a valid fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixOutcome {
    /// First fix: the filter starts here, at rest.
    Initialised,
    /// Predicted to the fix and updated with it.
    Updated,
    /// Outside the gate: predicted to the fix time, not updated.
    RejectedOutlier,
    /// Too many consecutive rejections: re-initialised at this fix.
    ReinitialisedAfterOutliers,
    /// Longer gap than `max_gap_s` since the previous fix: re-initialised at this fix.
    ResetAfterGap,
    /// Same time stamp as the previous fix: ignored.
    DroppedDuplicate,
    /// Older than the previous fix: ignored.
    DroppedOutOfOrder,
    /// Older than the track by up to `max_lag_s`: carried forward and used.
    UpdatedLate,
    /// Older than the track by more than `max_lag_s`: ignored.
    DroppedTooLate,
}

impl FixOutcome {
    /// Whether the estimate now refers to this fix's time, so a new forecast is due.
    pub fn advanced(self) -> bool {
        !matches!(
            self,
            Self::DroppedDuplicate | Self::DroppedOutOfOrder | Self::DroppedTooLate
        )
    }
}

/// How many fixes took each path, for the process's health summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FixCounters {
    pub initialised: u64,
    pub updated: u64,
    pub rejected_outliers: u64,
    pub reinitialised_after_outliers: u64,
    pub reset_after_gap: u64,
    pub dropped_duplicates: u64,
    pub dropped_out_of_order: u64,
    pub invalid: u64,
    /// Older than the track (the other source moved it on), used carried forward.
    pub updated_late: u64,
    pub dropped_too_late: u64,
}

/// The filtered actor state at the time of the last fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorEstimate {
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_m_s: Vector3<f64>,
    /// Zero for the constant-velocity model.
    pub acc_enu_m_s2: Vector3<f64>,
    pub pos_cov_m2: Matrix3<f64>,
    pub vel_cov_m2ps2: Matrix3<f64>,
    /// [m] the GPS's estimated bias (a fix is the position plus this); zero while it is not
    /// estimated.
    pub gps_bias_enu_m: Vector3<f64>,
    /// [m²] its covariance; while it is not estimated, its prior (zero with
    /// `gps_bias.estimate = false`: the GPS taken as unbiased).
    pub gps_bias_cov_m2: Matrix3<f64>,
}

/// One predicted actor state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForecastSample {
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_m_s: Vector3<f64>,
    /// Full 3x3 position covariance [m²].
    pub pos_cov_m2: Matrix3<f64>,
}

impl Default for ForecastSample {
    fn default() -> Self {
        Self {
            t_s: 0.0,
            pos_enu_m: Vector3::zeros(),
            vel_enu_m_s: Vector3::zeros(),
            pos_cov_m2: Matrix3::zeros(),
        }
    }
}

// Boxing the larger variant would put the filter on the heap; one filter per process makes
// the 500-byte difference irrelevant.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum Chain {
    /// [p, v, b] per axis.
    Cv(KinematicKf<9>),
    /// [p, v, a, b] per axis.
    Ca(KinematicKf<12>),
}

/// Runs `$body` with `$kf` bound to whichever filter the chain holds.
macro_rules! with_kf {
    ($chain:expr, $kf:ident => $body:expr) => {
        match $chain {
            Chain::Cv($kf) => $body,
            Chain::Ca($kf) => $body,
        }
    };
}

#[derive(Debug, Clone, Copy)]
struct Track {
    t_s: f64,
    chain: Chain,
    /// Per source: its consecutive rejections, and the time and position of the first of the
    /// current run.
    consecutive_rejections: [u32; 2],
    first_rejected: [Option<(f64, Vector3<f64>)>; 2],
    /// Per source: the time of its last measurement, and of its last accepted one.
    last_t: [Option<f64>; 2],
    last_accepted_t: [Option<f64>; 2],
    /// While the GPS's bias is estimated: the time of the last accepted sighting (or of the
    /// one that started the estimate).
    bias_seen_t: Option<f64>,
}

/// Filters actor fixes and produces forecasts. Holds no heap memory.
#[derive(Debug, Clone)]
pub struct Forecaster {
    filter: FilterConfig,
    forecast: ForecastConfig,
    gps_bias: GpsBiasConfig,
    track: Option<Track>,
    /// Per source (GPS, vision).
    counters: [FixCounters; 2],
}

impl Fix {
    fn validate(&self) -> Result<(), InvalidFix> {
        if !self.t_s.is_finite() {
            return Err(InvalidFix::NonFiniteTime(self.t_s));
        }
        if !self.pos_enu_m.iter().all(|c| c.is_finite()) {
            return Err(InvalidFix::NonFinitePosition(self.pos_enu_m.into()));
        }
        let ok = |s: f64| s.is_finite() && s >= 0.0;
        if !(ok(self.h_std_m) && ok(self.v_std_m)) {
            return Err(InvalidFix::BadAccuracy {
                h_std_m: self.h_std_m,
                v_std_m: self.v_std_m,
            });
        }
        Ok(())
    }
}

impl Forecaster {
    /// A forecaster with no track yet. Call [`ForecasterConfig::validate`] first.
    pub fn new(config: &ForecasterConfig) -> Self {
        Self {
            filter: config.filter.clone(),
            forecast: config.forecast.clone(),
            gps_bias: config.gps_bias.clone(),
            track: None,
            counters: [FixCounters::default(); 2],
        }
    }

    /// The GPS fixes' counters.
    pub fn counters(&self) -> FixCounters {
        self.counters[Source::Gps as usize]
    }

    /// The vision sightings' counters.
    pub fn vision_counters(&self) -> FixCounters {
        self.counters[Source::Vision as usize]
    }

    /// [s] time of `source`'s last accepted measurement, if any since the track started.
    pub fn last_accepted(&self, source: Source) -> Option<f64> {
        self.track.as_ref()?.last_accepted_t[source as usize]
    }

    /// Feeds one GPS fix. Invalid fixes are counted and refused; everything else is counted
    /// under its [`FixOutcome`].
    pub fn on_fix(&mut self, fix: &Fix) -> Result<FixOutcome, InvalidFix> {
        if let Err(e) = fix.validate() {
            self.counters[Source::Gps as usize].invalid += 1;
            return Err(e);
        }
        let r = Matrix3::from_diagonal(&self.measurement_variance(fix));
        Ok(self.measure(&Measurement {
            t_s: fix.t_s,
            z: fix.pos_enu_m,
            r,
            source: Source::Gps,
        }))
    }

    /// Feeds one vision sighting, as [`Self::on_fix`] a fix.
    pub fn on_vision(&mut self, v: &VisionFix) -> Result<FixOutcome, InvalidFix> {
        if let Err(e) = v.validate() {
            self.counters[Source::Vision as usize].invalid += 1;
            return Err(e);
        }
        Ok(self.measure(&Measurement {
            t_s: v.t_s,
            z: v.pos_enu_m,
            r: v.cov_m2,
            source: Source::Vision,
        }))
    }

    fn measure(&mut self, m: &Measurement) -> FixOutcome {
        let outcome = self.measure_counted(m);
        let c = &mut self.counters[m.source as usize];
        *match outcome {
            FixOutcome::Initialised => &mut c.initialised,
            FixOutcome::Updated => &mut c.updated,
            FixOutcome::RejectedOutlier => &mut c.rejected_outliers,
            FixOutcome::ReinitialisedAfterOutliers => &mut c.reinitialised_after_outliers,
            FixOutcome::ResetAfterGap => &mut c.reset_after_gap,
            FixOutcome::DroppedDuplicate => &mut c.dropped_duplicates,
            FixOutcome::DroppedOutOfOrder => &mut c.dropped_out_of_order,
            FixOutcome::UpdatedLate => &mut c.updated_late,
            FixOutcome::DroppedTooLate => &mut c.dropped_too_late,
        } += 1;
        outcome
    }

    fn measure_counted(&mut self, m: &Measurement) -> FixOutcome {
        let src = m.source as usize;
        let (bias_prior, bias_memory_s) = (self.bias_prior_cov(), self.bias_memory_s());
        let estimate_bias = self.gps_bias.estimate;
        let models = [self.dynamics(false), self.dynamics(true)];
        let Some(track) = self.track.as_mut() else {
            self.start(m);
            return FixOutcome::Initialised;
        };
        match track.last_t[src] {
            Some(t) if m.t_s == t => return FixOutcome::DroppedDuplicate,
            Some(t) if m.t_s < t => return FixOutcome::DroppedOutOfOrder,
            _ => {}
        }
        let lag = track.t_s - m.t_s;
        if lag > self.filter.max_lag_s {
            return FixOutcome::DroppedTooLate;
        }
        if -lag > self.filter.max_gap_s {
            self.start(m);
            return FixOutcome::ResetAfterGap;
        }
        track.last_t[src] = Some(m.t_s);
        // Long unseen, the bias is as unknown as if never seen: back to the plain filter.
        if track
            .bias_seen_t
            .is_some_and(|seen| m.t_s - seen > bias_memory_s)
        {
            with_kf!(&mut track.chain, kf => kf.disengage_bias());
            track.bias_seen_t = None;
        }
        // A sighting makes the bias observable: estimate it from here, before the gate, so
        // that the gate already allows for it.
        if track.bias_seen_t.is_none() && m.source == Source::Vision && estimate_bias {
            let from_gps = track.last_accepted_t[Source::Gps as usize].is_some();
            with_kf!(&mut track.chain, kf => kf.engage_bias(&Vector3::zeros(), &bias_prior, from_gps));
            track.bias_seen_t = Some(m.t_s);
        }
        let biased = track.bias_seen_t.is_some();
        let dynamics = models[biased as usize];
        let observation = match m.source {
            Source::Gps if biased => Observation::BiasedPosition,
            _ => Observation::Position,
        };
        let gate = match m.source {
            Source::Gps => self.filter.gate_chi2,
            Source::Vision => self.filter.vision_gate_chi2,
        };
        let late = lag > 0.0;
        let accepted = with_kf!(&mut track.chain, kf => {
            let (z, r) = if late {
                carried_forward(kf, m, lag, &dynamics, observation)
            } else {
                kf.predict(-lag, &dynamics);
                (m.z, m.r)
            };
            match kf.innovation_full(&z, &r, observation) {
                Some(inn) if inn.mahalanobis2 <= gate => {
                    kf.update(&inn);
                    true
                }
                _ => false,
            }
        });
        if !late {
            track.t_s = m.t_s;
        }
        if accepted {
            track.consecutive_rejections[src] = 0;
            track.first_rejected[src] = None;
            track.last_accepted_t[src] = Some(m.t_s);
            if let (Source::Vision, Some(seen)) = (m.source, track.bias_seen_t) {
                track.bias_seen_t = Some(seen.max(m.t_s));
            }
            return match late {
                true => FixOutcome::UpdatedLate,
                false => FixOutcome::Updated,
            };
        }
        track.consecutive_rejections[src] += 1;
        let (t_first, p_first) = *track.first_rejected[src].get_or_insert((m.t_s, m.z));
        // The other source agreeing with the track recently: this one is what is wrong.
        let other_agrees =
            track.last_accepted_t[1 - src].is_some_and(|t| m.t_s - t <= self.filter.max_gap_s);
        if track.consecutive_rejections[src] >= self.filter.reinit_after_rejections && !other_agrees
        {
            self.start(m);
            // The rejected fixes agree with each other, so their mean velocity is the best
            // start (a manoeuvre the filter could not follow must not restart at rest).
            let span = m.t_s - t_first;
            if span > 0.0 {
                self.restart_velocity(&((m.z - p_first) / span));
            }
            return FixOutcome::ReinitialisedAfterOutliers;
        }
        FixOutcome::RejectedOutlier
    }

    /// The filtered state at the last fix, if there is a track.
    pub fn estimate(&self) -> Option<ActorEstimate> {
        let track = self.track.as_ref()?;
        let unestimated = self.unestimated_bias_cov(track);
        Some(with_kf!(&track.chain, kf => ActorEstimate {
            t_s: track.t_s,
            pos_enu_m: kf.position(),
            vel_enu_m_s: kf.velocity(),
            acc_enu_m_s2: kf.acceleration(),
            pos_cov_m2: kf.position_cov() + unestimated,
            vel_cov_m2ps2: kf.velocity_cov(),
            gps_bias_enu_m: kf.bias(),
            gps_bias_cov_m2: kf.bias_cov() + unestimated,
        }))
    }

    /// Fills `out` with predicted states `forecast.dt_s` apart, the first at the last fix's
    /// time; size `out` with `forecast.samples`. Returns false (and leaves `out` alone) when
    /// there is no track yet. No allocation.
    pub fn forecast_into(&self, out: &mut [ForecastSample]) -> bool {
        let Some(track) = self.track.as_ref() else {
            return false;
        };
        let dynamics = self.dynamics(track.bias_seen_t.is_some());
        let unestimated = self.unestimated_bias_cov(track);
        let (t0, dt, max_speed) = (track.t_s, self.forecast.dt_s, self.forecast.max_speed_m_s);
        with_kf!(track.chain, kf => propagate(kf, t0, dt, &dynamics, max_speed, out));
        for sample in out.iter_mut() {
            sample.pos_cov_m2 += unestimated;
        }
        true
    }

    /// Allocating convenience around [`Self::forecast_into`] with `forecast.samples` samples.
    pub fn forecast(&self) -> Option<Vec<ForecastSample>> {
        let mut out = vec![ForecastSample::default(); self.forecast.samples];
        self.forecast_into(&mut out).then_some(out)
    }

    fn measurement_variance(&self, fix: &Fix) -> Vector3<f64> {
        let f = &self.filter;
        let pick = |reported: f64, floor: f64, fallback: f64| {
            if reported > 0.0 {
                reported.max(floor)
            } else {
                fallback
            }
        };
        let h = pick(fix.h_std_m, f.min_h_std_m, f.fallback_h_std_m);
        let v = pick(fix.v_std_m, f.min_v_std_m, f.fallback_v_std_m);
        Vector3::new(h * h, h * h, v * v)
    }

    fn start(&mut self, m: &Measurement) {
        let (p, f) = (&m.z, &self.filter);
        let r = m.r.diagonal();
        let mut chain = match f.model {
            MotionModel::ConstantVelocity => {
                Chain::Cv(KinematicKf::new(p, &r, f.init_vel_std_m_s, 0.0))
            }
            MotionModel::ConstantAcceleration => Chain::Ca(KinematicKf::new(
                p,
                &r,
                f.init_vel_std_m_s,
                f.init_accel_std_m_s2,
            )),
        };
        // The bias belongs to the receiver, not to the track: a restart keeps what was learnt,
        // carried to the new start (a fix is then the new position plus it).
        let carried = self.carried_bias(m.t_s);
        let bias_seen_t = match carried {
            Some((bias, cov, seen)) => {
                let from_gps = m.source == Source::Gps;
                with_kf!(&mut chain, kf => kf.engage_bias(&bias, &cov, from_gps));
                Some(seen)
            }
            None if m.source == Source::Vision && self.gps_bias.estimate => {
                let cov = self.bias_prior_cov();
                with_kf!(&mut chain, kf => kf.engage_bias(&Vector3::zeros(), &cov, false));
                Some(m.t_s)
            }
            None => None,
        };
        let mut last_t = [None; 2];
        last_t[m.source as usize] = Some(m.t_s);
        let mut last_accepted_t = [None; 2];
        last_accepted_t[m.source as usize] = Some(m.t_s);
        self.track = Some(Track {
            t_s: m.t_s,
            chain,
            consecutive_rejections: [0; 2],
            first_rejected: [None; 2],
            last_t,
            last_accepted_t,
            bias_seen_t,
        });
    }

    /// The current track's bias estimate carried to `t_s` (mean, covariance, last sighting),
    /// if it is being estimated and is not too old to keep.
    fn carried_bias(&self, t_s: f64) -> Option<(Vector3<f64>, Matrix3<f64>, f64)> {
        let track = self.track.as_ref()?;
        let seen = track.bias_seen_t?;
        if t_s - seen > self.bias_memory_s() {
            return None;
        }
        let (bias, cov) = with_kf!(&track.chain, kf => (kf.bias(), kf.bias_cov()));
        let phi = (-(t_s - track.t_s).max(0.0) / self.gps_bias.tau_s).exp();
        let grown = Matrix3::from_diagonal(&(self.bias_variance() * (1.0 - phi * phi)));
        Some((bias * phi, cov * (phi * phi) + grown, seen))
    }

    /// [m²] what the reported position covariance adds for the bias while it is not
    /// estimated: the track then follows GPS fixes, bias included, so the actor is anywhere
    /// within the bias's stationary spread of it. Zero while the bias is estimated (the
    /// filter's own covariance has it) or with `gps_bias.estimate = false`.
    fn unestimated_bias_cov(&self, track: &Track) -> Matrix3<f64> {
        if self.gps_bias.estimate && track.bias_seen_t.is_none() {
            self.bias_prior_cov()
        } else {
            Matrix3::zeros()
        }
    }

    /// [m²] the bias's stationary variance per axis.
    fn bias_variance(&self) -> Vector3<f64> {
        let b = &self.gps_bias;
        Vector3::new(b.sigma_h_m, b.sigma_h_m, b.sigma_v_m).map(|s| s * s)
    }

    /// [m²] the bias's stationary covariance: its prior when it starts being estimated.
    fn bias_prior_cov(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&self.bias_variance())
    }

    /// [s] how long after the last sighting the bias is still estimated: by then its mean
    /// has decayed to 5 % and it is as uncertain as if never seen.
    fn bias_memory_s(&self) -> f64 {
        3.0 * self.gps_bias.tau_s
    }

    /// The models' parameters, with the bias's noise while it is estimated.
    fn dynamics(&self, biased: bool) -> Dynamics {
        Dynamics {
            psd: process_psd(&self.filter),
            bias_var: if biased {
                self.bias_variance()
            } else {
                Vector3::zeros()
            },
            bias_tau_s: self.gps_bias.tau_s,
        }
    }

    /// Replaces the zero velocity of a freshly started track; its variance stays the wide
    /// initial one, as two noisy fixes less than a second apart say little.
    fn restart_velocity(&mut self, vel: &Vector3<f64>) {
        if let Some(track) = self.track.as_mut() {
            with_kf!(&mut track.chain, kf => kf.set_velocity(vel));
        }
    }
}

/// A measurement `lag` seconds older than the filter's state, carried forward to it: moved by
/// the estimated velocity over the lag, its covariance grown by the velocity's uncertainty and
/// the process noise over the lag (the approximate out-of-sequence update); for a biased fix,
/// also by the bias's process noise over the lag (its mean changes by a negligible
/// lag / tau_s).
fn carried_forward<const N: usize>(
    kf: &KinematicKf<N>,
    m: &Measurement,
    lag: f64,
    dynamics: &Dynamics,
    observation: Observation,
) -> (Vector3<f64>, Matrix3<f64>) {
    let q = KinematicKf::<N>::process_noise(lag, dynamics);
    let mut q_seen = q.fixed_view::<3, 3>(0, 0).into_owned();
    if observation == Observation::BiasedPosition {
        q_seen += q.fixed_view::<3, 3>(N - 3, N - 3);
    }
    (
        m.z + kf.velocity() * lag,
        m.r + kf.velocity_cov() * (lag * lag) + q_seen,
    )
}

/// Per-axis spectral density of the driving noise for the configured model.
fn process_psd(f: &FilterConfig) -> Vector3<f64> {
    match f.model {
        MotionModel::ConstantVelocity => Vector3::new(f.accel_psd_h, f.accel_psd_h, f.accel_psd_v),
        MotionModel::ConstantAcceleration => Vector3::new(f.jerk_psd_h, f.jerk_psd_h, f.jerk_psd_v),
    }
}

/// Predicts `out.len()` states `dt` apart from the filter state at `t0`, with the speed clamp.
fn propagate<const N: usize>(
    mut kf: KinematicKf<N>,
    t0: f64,
    dt: f64,
    dynamics: &Dynamics,
    max_speed: f64,
    out: &mut [ForecastSample],
) {
    let f = KinematicKf::<N>::transition(dt, dynamics.bias_tau_s);
    let q = KinematicKf::<N>::process_noise(dt, dynamics);
    for (k, sample) in out.iter_mut().enumerate() {
        if k > 0 {
            kf.predict_with(&f, &q);
        }
        // A capped actor is at its top speed, so it stops accelerating.
        let speed = kf.velocity().norm();
        if max_speed > 0.0 && speed > max_speed {
            kf.set_velocity(&(kf.velocity() * (max_speed / speed)));
            kf.zero_acceleration();
        }
        *sample = ForecastSample {
            t_s: t0 + k as f64 * dt,
            pos_enu_m: kf.position(),
            vel_enu_m_s: kf.velocity(),
            pos_cov_m2: kf.position_cov(),
        };
    }
}
