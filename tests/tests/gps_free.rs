//! Filming without GPS: the actor wears no GPS module, and the forecaster follows it from the
//! camera alone (the tracker's box localised with the gimbal's attitude and the drone's pose).
//! The flight report scores the forecast and the localisation against truth.

use std::time::Duration;
use system_tests::*;

#[test]
fn without_the_actor_s_gps_the_drone_films_the_default_scenario_from_vision_alone() {
    let dir = tempfile::tempdir().unwrap();
    let (r, lines) = fly_sim(
        dir.path(),
        &[
            "--duration",
            "45",
            "--no-actor-gps",
            "--no-video",
            "--no-record",
        ],
        Duration::from_secs(180),
    );
    let f = |path: &str| report_number(&r, path);
    assert_eq!(f("whole_flight.collisions"), 0.0, "{lines:#?}");
    assert!(f("score.visibility") >= 0.95, "{}", r["score"]);
    assert!(
        f("framing.error_of_width.median") < 0.05,
        "{}",
        r["framing"]
    );
    // The forecast rests on vision only, and knows where the actor is.
    assert_eq!(f("forecast.from_gps"), 0.0, "{}", r["forecast"]);
    assert!(f("forecast.from_vision") > 0.95, "{}", r["forecast"]);
    let now = f("forecast.error_m.at_0s.median");
    assert!(now <= 1.0, "forecast error now, median {now:.2} m");
    assert!(
        f("localisation.error_m.median") < 1.0,
        "{}",
        r["localisation"]
    );
    assert!(
        f("localisation.localised_share") > 0.9,
        "{}",
        r["localisation"]
    );
}
