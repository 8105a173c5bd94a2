//! End to end over real UDP: the link (arm_and_takeoff, as a simulator scenario) flies the
//! simulator's MAVLink server — two independent implementations of the frame conversions and of
//! the offboard protocol meeting on the wire.

mod common;
#[path = "../../sim/tests/support/mod.rs"]
mod sim_support;

use std::time::{Duration, Instant};

use autopilot::{AutopilotLink, AutopilotParams};
use common::hold_trajectory;
use shared_types::monotonic_ns;
use sim_support::{free_udp_port, RunningServer};

#[test]
fn link_takes_off_enters_offboard_flies_the_plan_and_holds_in_the_simulator() {
    let port = free_udp_port();
    let params = AutopilotParams {
        connection: format!("udpin:127.0.0.1:{port}"),
        arm_and_takeoff: true,
        ..Default::default()
    };
    let mut link = AutopilotLink::open(&params).expect("link opens");
    let server = RunningServer::start(port);

    let target = [4.0, -3.0, 5.0];
    let start = Instant::now();
    let (mut seq, mut last_plan, mut fixes) = (0, 0, 0);
    let mut latest = None;
    let mut arrived_at = None;
    let mut held_from = None;
    while start.elapsed() < Duration::from_secs(40) {
        let now = monotonic_ns();
        let offboard = latest.is_some_and(|s: shared_types::VehicleState| s.offboard == 1);
        let feeding = offboard && held_from.is_none();
        let plan = (feeding && now - last_plan > 200_000_000).then(|| {
            seq += 1;
            last_plan = now;
            hold_trajectory(target, 0.3, now, seq)
        });
        let out = link.tick(now, plan.as_ref(), None);
        fixes += out
            .actor_fixes
            .iter()
            .filter(|f| f.source_system == 42)
            .count();
        if let Some(s) = out.vehicle_states.last() {
            latest = Some(*s);
        }
        if let Some(s) = latest {
            let d: f64 = (0..3)
                .map(|k| (s.pos_enu_m[k] - target[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if arrived_at.is_none() && d < 0.3 {
                arrived_at = Some(Instant::now());
            }
            // 2 s after arriving the planner "dies"; 3 s later the vehicle must still be there.
            if held_from.is_none()
                && arrived_at.is_some_and(|t| t.elapsed() > Duration::from_secs(2))
            {
                held_from = Some(Instant::now());
            }
            if held_from.is_some_and(|t| t.elapsed() > Duration::from_secs(3)) {
                assert!(d < 0.5, "drifted in the hold: {s:?}");
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let server = server.stop();
    let c = link.counters();
    eprintln!(
        "link counters: {c:?}\nserver counters: {:?}",
        server.counters()
    );
    assert!(
        held_from.is_some(),
        "never reached the target: last state {latest:?}"
    );
    let s = latest.unwrap();
    assert_eq!((s.armed, s.offboard, s.landed), (1, 1, 0));
    assert!(
        (s.yaw_enu_rad - 0.3).abs() < 0.05,
        "yaw as planned: {}",
        s.yaw_enu_rad
    );
    assert!(
        c.tx_hold_setpoints > 50,
        "the hold was flown by hold setpoints"
    );
    assert!(fixes >= 20, "actor fixes from system 42: {fixes}");
    assert_eq!(c.rx.invalid + c.rx_malformed, 0);
    let p = server.sim().vehicle().state().pos_enu_m;
    assert!(
        (p - nalgebra::Vector3::from(target)).norm() < 0.5,
        "sim truth {p:?}"
    );
}
