//! The flight report for a person at the terminal: the scores, the shot segments, the forecast,
//! the learnt map, the vision loop, the faults and every stage's latency, as `cinepilot sim`
//! prints them at the end of a flight (`report.json` holds the same, for programs).

use super::report::{FaultOutcome, FlightReport};
use super::{losses, map_score, segments, vision_score};
use eval::metrics::FlightScore;

/// One line per fault for a person.
fn fault_line(f: &FaultOutcome) -> String {
    let Some(at) = f.injected_at_s else {
        return format!("{}: not injected (the process was not running)", f.fault);
    };
    let rel = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("+{:.2} s", t - at));
    let mut line = format!("{}:", f.fault);
    if let Some(e) = f.ended_s {
        line += &format!(
            " {} {}",
            if f.hung { "killed as hung" } else { "ended" },
            rel(Some(e))
        );
    }
    line += &format!(
        ", back {}, plans resumed {}, OFFBOARD lost {:.1} s, control regained {}",
        rel(f.back_s),
        rel(f.resumed_s),
        f.offboard_lost_s,
        rel(f.control_regained_s)
    );
    if let Some(r) = f.at_rest_after_expiry_s {
        line += &format!(", at rest {r:.1} s after its trajectory expired");
    }
    line
}

/// Prints `r` for a person at the terminal.
pub fn print(r: &FlightReport) {
    println!();
    println!("Flight report: {} ({})", r.name, r.scenario);
    let line = |label: &str, s: &FlightScore| {
        println!(
            "  {label}: {:.0} s, collisions {} (min clearance {}), actor visible {:.1} %, \
             distance to the ideal shot median {:.2} m / p90 {:.2} m (where the shot is free: median {:.2} m, {:.0} % of the time), \
             on the shot (< {:.0} m) {:.0} %",
            s.duration_s,
            s.collisions,
            s.min_clearance_m
                .map_or("none: no obstacle".to_string(), |c| format!("{c:.2} m")),
            100.0 * s.visibility,
            s.distance_to_shot_m.median,
            s.distance_to_shot_m.p90,
            s.distance_to_free_shot_m.median,
            100.0 * s.shot_free,
            r.score_config.on_shot_m,
            100.0 * s.on_shot,
        );
        println!(
            "      speed mean {:.2} / max {:.2} m/s, acceleration p90 {:.2} / max {:.2} m/s², jerk p90 {:.1} / max {:.1} m/s³",
            s.speed_m_s.mean,
            s.speed_m_s.max,
            s.acceleration_m_s2.p90,
            s.acceleration_m_s2.max,
            s.jerk_m_s3.p90,
            s.jerk_m_s3.max
        );
    };
    match (&r.score, r.scored_from_s) {
        (Some(s), Some(from)) => line(&format!("filming (from {from:.1} s)"), s),
        _ => println!("  filming: no plan arrived, nothing to score"),
    }
    line("whole flight", &r.whole_flight);
    segments::print(&r.shots, r.jerk_limit_m_s3);
    vision_score::print(r.forecast.as_ref(), r.localisation.as_ref());
    if let Some(m) = &r.map {
        map_score::print(m);
    }
    if let Some(f) = &r.framing {
        println!(
            "  framing (truth): actor in the image {:.1} % of {} samples; error from the shot's screen position median {:.1} % / p90 {:.1} % of the image width",
            100.0 * f.in_image,
            f.frames,
            100.0 * f.error_of_width.median,
            100.0 * f.error_of_width.p90
        );
    }
    let v = &r.vision;
    println!(
        "  vision: {:.1} detections/s; actor detected in {:.1} % of {} frames where it was unoccluded and >= {:.0} px tall; a target in {:.1} % of {} tracker frames, {} track losses; {} video frames",
        v.detections_per_s,
        100.0 * v.detected_when_detectable,
        v.frames_actor_detectable,
        v.min_actor_height_px,
        100.0 * v.tracking_share,
        v.track_frames,
        v.track_losses,
        r.video_frames
    );
    losses::print(&v.losses);
    println!(
        "  plans {}, hold trajectories {}, restarts: {}",
        r.plans,
        r.holds,
        r.restarts
            .iter()
            .map(|(n, k)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if r.hangs.iter().any(|(_, n)| *n > 0) {
        println!(
            "  hangs (killed by the watchdog): {}",
            r.hangs
                .iter()
                .map(|(n, k)| format!("{n} {k}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some(t) = r.vehicle_lost_s {
        println!("  VEHICLE LOST: the simulator (the vehicle and its flight controller) ended at {t:.1} s; the flight after it is not flown");
    }
    for f in &r.faults {
        println!("  fault {}", fault_line(f));
    }
    println!();
    println!(
        "  {:<12} {:>4} {:<22} {:>8} {:>9} {:>9} {:>9} {:>7} {:>7}",
        "stage", "runs", "series", "count", "p50 us", "p99 us", "max us", "misses", "invalid"
    );
    for l in &r.latency {
        println!(
            "  {:<12} {:>4} {:<22} {:>8} {:>9} {:>9} {:>9} {:>7} {:>7}",
            l.process,
            l.runs,
            l.series,
            l.count,
            l.p50_us,
            l.p99_us,
            l.max_us,
            l.deadline_misses,
            l.invalid
        );
    }
    println!();
    for f in &r.files {
        println!("  wrote {}", f.display());
    }
    println!("  process logs in {}", r.logs.display());
}
