//! The forecaster process turns the actor's GPS fixes into a 10 s forecast on the bus.

use harness::Bus;
use shared_types::{ActorFix, ActorForecast, Message};
use std::time::Duration;
use system_tests::*;

const LAT0: f64 = 47.397742;
const LON0: f64 = 8.545594;

#[test]
fn forecaster_publishes_a_ten_second_forecast_that_extrapolates_a_walk() {
    let cfg = TestConfig::new(
        "forecast",
        "[external]\noutputs = [\"actor_fix\"]\n\n[forecaster]\noutputs = [\"actor_forecast\"]\n[forecaster.inputs.actor_fix]\ndeadline_ms = 1000\nqueue = 8\n",
    );
    let _forecaster = Proc::spawn(
        &bin("cinepilot-forecaster"),
        &["--config", cfg.path.to_str().unwrap()],
    );
    let bus = Bus::open(&cfg.domain, "forecast_test").unwrap();
    let fixes = bus.publisher::<ActorFix>().unwrap();
    let forecasts = bus.subscriber::<ActorForecast>(2).unwrap();

    // An actor walking north at 1.5 m/s from the origin, one fix every 200 ms.
    let m_per_deg_lat = 111_195.0;
    let mut k = 0u64;
    let mut last = None;
    let got = eventually(Duration::from_secs(15), || {
        let t = k as f64 * 0.2;
        let mut fix = ActorFix::zeroed();
        fix.lat_deg = LAT0 + 1.5 * t / m_per_deg_lat;
        fix.lon_deg = LON0;
        fix.alt_m = 488.0;
        fix.vel_enu_m_s = [f64::NAN; 3];
        fix.h_acc_m = 1.0;
        fix.v_acc_m = 2.0;
        fixes.send(fix, shared_types::monotonic_ns()).unwrap();
        k += 1;
        std::thread::sleep(Duration::from_millis(200));
        if let Some(f) = forecasts.take_latest() {
            last = Some((f, t));
        }
        (k >= 40).then_some(()).and(last)
    })
    .expect("forecasts arrive");
    let (f, t_last) = got;
    assert_eq!(f.n, 101);
    assert!((f.dt_s - 0.1).abs() < 1e-12);
    let north_now = f.pos_enu_m[0][1];
    let north_10s = f.pos_enu_m[100][1];
    assert!(
        (north_now - 1.5 * t_last).abs() < 1.0,
        "filtered position {north_now} near {}",
        1.5 * t_last
    );
    assert!(
        (north_10s - north_now - 15.0).abs() < 3.0,
        "10 s ahead is ~15 m further north: {}",
        north_10s - north_now
    );
    assert!(f.vel_enu_m_s[50][1] > 1.0 && f.vel_enu_m_s[50][1] < 2.0);
    assert!(
        f.pos_var_m2[100][0] > f.pos_var_m2[0][0],
        "uncertainty grows with the horizon"
    );
}
