//! The 5 Hz planner process: a trajectory every 200 ms while fed, a hold when the forecast stops.

use harness::Bus;
use shared_types::{monotonic_ns, ActorForecast, Message, Trajectory, VehicleState};
use std::time::{Duration, Instant};
use system_tests::*;

fn forecast_at(t0_ns: u64, x0: f64) -> ActorForecast {
    let mut f = ActorForecast::zeroed();
    f.t0_ns = t0_ns;
    f.dt_s = 0.1;
    f.n = 101;
    for i in 0..101 {
        f.pos_enu_m[i] = [x0 + 1.5 * 0.1 * i as f64, 0.0, 0.0];
        f.vel_enu_m_s[i] = [1.5, 0.0, 0.0];
        f.pos_var_m2[i] = [1.0, 1.0, 1.0];
    }
    f
}

#[test]
fn planner_publishes_every_200_ms_while_fed_and_holds_when_the_forecast_stops() {
    let cfg = TestConfig::new(
        "planner",
        "[external]\noutputs = [\"actor_forecast\", \"vehicle_state\"]\n\n[planner]\noutputs = [\"trajectory\"]\nrate_hz = 5.0\ncycle_deadline_ms = 200.0\n\
         [planner.inputs.actor_forecast]\ndeadline_ms = 1000\n\
         [planner.inputs.vehicle_state]\ndeadline_ms = 500\n\
         [planner.params]\nmax_forecast_age_ms = 800\n\
         [planner.params.map]\nbounds = { min = [-20.0, -30.0, -2.0], max = [40.0, 30.0, 20.0] }\nvoxel_size_m = 0.5\n\
         primitives = [{ type = \"sphere\", center = [10.0, 8.0, 2.0], radius = 1.5 }]\n",
    );
    let _planner = Proc::spawn(
        &bin("cinepilot-planner"),
        &["--config", cfg.path.to_str().unwrap()],
    );
    let bus = Bus::open(&cfg.domain, "planner_test").unwrap();
    let states = bus.publisher::<VehicleState>().unwrap();
    let forecasts = bus.publisher::<ActorForecast>().unwrap();
    let trajectories = bus.subscriber::<Trajectory>(2).unwrap();
    let mut state = VehicleState::zeroed();
    state.pos_enu_m = [0.0, 15.0, 4.0];
    state.q_enu_flu = [1.0, 0.0, 0.0, 0.0];

    // Feed 5 s: state at 20 Hz, forecast at 5 Hz; then state only for 3 s.
    let start = Instant::now();
    let mut received: Vec<(Duration, Trajectory)> = Vec::new();
    let mut k = 0u32;
    while start.elapsed() < Duration::from_secs(8) {
        let now = monotonic_ns();
        states.send(state, now).unwrap();
        if start.elapsed() < Duration::from_secs(5) && k.is_multiple_of(4) {
            forecasts
                .send(forecast_at(now, 1.5 * start.elapsed().as_secs_f64()), now)
                .unwrap();
        }
        k += 1;
        trajectories.take_each(|t| received.push((start.elapsed(), *t)));
        std::thread::sleep(Duration::from_millis(50));
    }
    let planned: Vec<&(Duration, Trajectory)> = received
        .iter()
        .filter(|(at, t)| {
            t.hold == 0 && *at > Duration::from_secs(1) && *at < Duration::from_secs(5)
        })
        .collect();
    assert!(
        planned.len() >= 15,
        "planned trajectories while fed: {}",
        planned.len()
    );
    let gaps: Vec<i64> = planned
        .windows(2)
        .map(|w| (w[1].1.stamp.t_publish_ns as i64 - w[0].1.stamp.t_publish_ns as i64) / 1_000_000)
        .collect();
    assert!(
        gaps.iter().all(|&g| (100..=400).contains(&g)),
        "a trajectory every 200 ms (+- one deadline): {gaps:?}"
    );
    let mean = gaps.iter().sum::<i64>() as f64 / gaps.len() as f64;
    assert!((mean - 200.0).abs() < 20.0, "mean period {mean} ms");
    for (_, t) in &planned {
        assert_eq!(t.n, 101);
        assert!((t.dt_s - 0.1).abs() < 1e-12);
        let p0 = t.pos_enu_m[0];
        assert!(
            (p0[0] - 0.0).abs() < 0.5 && (p0[1] - 15.0).abs() < 0.5,
            "first point pinned to the drone: {p0:?}"
        );
    }
    let holds: Vec<&(Duration, Trajectory)> = received
        .iter()
        .filter(|(at, _)| *at > Duration::from_secs(6) + Duration::from_millis(500))
        .collect();
    assert!(
        !holds.is_empty(),
        "still publishing after the forecast stopped"
    );
    for (_, t) in holds {
        assert_eq!(t.hold, 1, "stale forecast -> hold trajectory");
        assert!(
            t.pos_enu_m[..t.n as usize]
                .iter()
                .all(|p| *p == state.pos_enu_m),
            "hold at the current position"
        );
        assert!(t.vel_enu_m_s[..t.n as usize].iter().all(|v| *v == [0.0; 3]));
    }
}
