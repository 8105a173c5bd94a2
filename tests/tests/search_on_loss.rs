//! Search on loss: the actor walks through a covered arcade where no viewpoint sees it; the
//! tracker loses it, the gimbal searches around the forecast (the localiser's `actor_in_view`),
//! and the track is back soon after the actor comes out. The flight report times it.

use std::time::Duration;
use system_tests::*;

#[test]
fn an_actor_lost_inside_an_arcade_is_tracked_again_within_a_second_of_coming_out() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = format!(
        "{}/../processes/sim/examples/walker_through_an_arcade.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let (r, lines) = fly_sim(
        dir.path(),
        &[
            "--scenario",
            &scenario,
            "--duration",
            "26",
            "--no-video",
            "--no-record",
        ],
        Duration::from_secs(150),
    );
    assert_eq!(
        report_number(&r, "whole_flight.collisions"),
        0.0,
        "{lines:#?}"
    );
    let losses = r["vision"]["losses"]["losses"].as_array().unwrap();
    // The loss in the arcade: the actor is inside from about 14 s and out at about 19.5 s.
    let arcade = losses
        .iter()
        .find(|l| {
            let back = l["reappeared_at_s"].as_f64().unwrap_or(0.0);
            (17.0..23.0).contains(&back)
        })
        .unwrap_or_else(|| panic!("no loss ended by the arcade's exit: {losses:#?}"));
    let after = arcade["reacquired_after_s"]
        .as_f64()
        .unwrap_or_else(|| panic!("never re-acquired: {arcade:#?}"));
    assert!(after <= 1.0, "tracked {after:.2} s after coming out");
    assert_eq!(r["vision"]["losses"]["not_reacquired"], 0, "{losses:#?}");
    // While lost, the gimbal searched (it steered) rather than held.
    let log = std::fs::read_to_string(dir.path().join("logs/tracker.log")).unwrap();
    let searched = log
        .lines()
        .filter(|l| l.contains("search over"))
        .filter_map(|l| {
            l.split("frames: ")
                .nth(1)?
                .split(',')
                .next()?
                .parse::<u64>()
                .ok()
        })
        .max()
        .unwrap_or(0);
    assert!(
        searched >= 30,
        "the gimbal steered on {searched} lost frames (a second at least expected): {log}"
    );
}
