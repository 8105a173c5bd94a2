//! The flight scored per shot: one segment from each shot change (the configured shot, then each
//! one the director published: the scenario's timeline or the operator's requests) to the next,
//! with the jerk flown across each transition against the planner's jerk limit.

use eval::metrics::{self, FlightScore, FramingScore, PathSample, ScoreConfig};
use serde::Serialize;
use shared_types::ShotMotion;

use super::record::Recording;
use super::record::{actor_centre, camera_pose, shot_at, ShotChange};
use super::report::Setup;

/// [s] after a transition's blend ends that still counts as crossing it: the drone settles onto
/// the new shot within a planning horizon's first seconds.
const SETTLE_AFTER_TRANSITION_S: f64 = 2.0;

/// One shot of the flight, scored.
#[derive(Debug, Clone, Serialize)]
pub struct ShotSegment {
    /// [s] flight time the shot arrived (0: the configured shot).
    pub from_s: f64,
    /// [s] when the next one arrived, or the flight ended.
    pub to_s: f64,
    /// What was asked for, for a person reading the report.
    pub shot: String,
    /// [s] blend from the shot before.
    pub transition_s: f64,
    /// Over the segment's samples after scoring starts (None: none of it is scored).
    pub score: Option<FlightScore>,
    pub framing: Option<FramingScore>,
    /// [m/s³] the largest jerk flown from the change until `SETTLE_AFTER_TRANSITION_S` after
    /// its blend (None for the first shot).
    pub transition_max_jerk_m_s3: Option<f64>,
}

/// Describes a shot message.
pub fn describe(m: Option<&shared_types::Shot>) -> String {
    let Some(m) = m else {
        return "the configured shot".into();
    };
    let motion = match ShotMotion::from_u8(m.motion) {
        Some(ShotMotion::Orbit) => format!("orbit {:+.1} deg/s", m.rate.to_degrees()),
        Some(ShotMotion::Dolly) => format!("dolly {:+.2} m/s", m.rate),
        Some(ShotMotion::Crane) => format!("crane {:+.1} deg/s", m.rate.to_degrees()),
        Some(ShotMotion::Static) | None => "static".into(),
    };
    format!(
        "{motion} at {:.1} m, phi {:.0} deg, theta {:.0} deg, screen ({:.2}, {:.2})",
        m.distance_m,
        m.phi_rel_rad.to_degrees(),
        m.theta_rel_rad.to_degrees(),
        m.sp_x,
        m.sp_y
    )
}

/// Scores each shot of the flight over `samples` (the truth with the ideal of the shot being
/// flown at each); samples before `scored_from_s` count for the transition's jerk only.
pub fn score(
    setup: &Setup,
    rec: &Recording,
    changes: &[ShotChange],
    samples: &[PathSample],
    scored_from_s: Option<f64>,
    config: &ScoreConfig,
) -> Vec<ShotSegment> {
    let framing_cfg = &setup.planner.planner.framing;
    let window = |from: f64, to: f64| {
        let i = samples.partition_point(|s| s.t_s < from);
        let j = samples.partition_point(|s| s.t_s < to);
        &samples[i..j.max(i)]
    };
    changes
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let to_s = changes.get(k + 1).map_or(setup.duration_s, |n| n.from_s);
            let from_scored = scored_from_s.map(|f| f.max(c.from_s));
            let scored = from_scored
                .map(|f| window(f, to_s))
                .filter(|w| !w.is_empty());
            let score = scored.map(|w| metrics::score_flight(setup.world, w, config));
            let framing = from_scored.filter(|f| *f < to_s).map(|f| {
                let views: Vec<_> = rec
                    .truth
                    .iter()
                    .filter(|(t, _)| *t >= f && *t < to_s)
                    .map(|(_, m)| {
                        let (eye, q) = camera_pose(m);
                        (eye, q, actor_centre(m))
                    })
                    .collect();
                let g = shot_at(changes, to_s).geometry_at(rec.t0_mono_s + to_s, framing_cfg);
                metrics::framing(&setup.camera, &views, (g.screen_x, g.screen_y))
            });
            let transition_max_jerk_m_s3 = (k > 0).then(|| {
                let end = (c.from_s + c.transition_s + SETTLE_AFTER_TRANSITION_S).min(to_s);
                // One sample before the change, so the first difference spans it.
                let w = window(c.from_s - 0.1, end);
                metrics::score_flight(setup.world, w, config).jerk_m_s3.max
            });
            ShotSegment {
                from_s: c.from_s,
                to_s,
                shot: describe(c.message.as_ref()),
                transition_s: c.transition_s,
                score,
                framing,
                transition_max_jerk_m_s3,
            }
        })
        .collect()
}

/// Prints the segments of a flight with more than one shot.
pub fn print(segments: &[ShotSegment], jerk_limit_m_s3: f64) {
    if segments.len() < 2 {
        return;
    }
    println!(
        "  shots ({} segments; the planner's jerk limit {jerk_limit_m_s3:.0} m/s³):",
        segments.len()
    );
    for s in segments {
        let jerk = s.transition_max_jerk_m_s3.map_or(String::new(), |j| {
            format!(
                ", {:.1} s blend, jerk across it max {j:.1} m/s³{}",
                s.transition_s,
                if j > jerk_limit_m_s3 {
                    " ABOVE THE LIMIT"
                } else {
                    ""
                }
            )
        });
        let scored = match (&s.score, &s.framing) {
            (Some(sc), f) => format!(
                "collisions {}, actor visible {:.1} %, distance to the ideal shot median {:.2} m{}",
                sc.collisions,
                100.0 * sc.visibility,
                sc.distance_to_shot_m.median,
                f.as_ref().map_or(String::new(), |f| format!(
                    ", framing error median {:.1} % of the width",
                    100.0 * f.error_of_width.median
                ))
            ),
            (None, _) => "not scored (before the scoring starts)".into(),
        };
        println!(
            "    {:5.1}-{:5.1} s {}{jerk}: {scored}",
            s.from_s, s.to_s, s.shot
        );
    }
}
