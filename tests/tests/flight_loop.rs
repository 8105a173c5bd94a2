//! The flight loop closed through real processes: the simulator (a PX4-like vehicle and the
//! actor's GPS over MAVLink/UDP), the autopilot link, the forecaster and the planner, each its own
//! OS process under the launcher, talking over iceoryx2. The planner keeps the ideal shot above
//! 4 m (`min_altitude_m`): the actor's GPS altitude is off by metres.

use harness::Bus;
use shared_types::{SimTruth, Trajectory};
use std::time::{Duration, Instant};
use system_tests::*;

#[test]
fn drone_takes_off_and_follows_a_walking_actor_through_the_whole_process_set() {
    let (sim_port, link_port) = (free_udp_port(), free_udp_port());
    let cfg = TestConfig::new(
        "flight",
        &format!(
            "[sim]\noutputs = [\"sim_truth\"]\nrate_hz = 100.0\n[sim.params]\nbind = \"127.0.0.1:{sim_port}\"\nudpout = \"127.0.0.1:{link_port}\"\n\
             [sim.params.world.actor]\nkind = \"walk\"\nstart_enu_m = [0.0, 12.0]\nheading_deg = 0.0\npattern = {{ type = \"straight\" }}\n\n\
             [autopilot]\noutputs = [\"vehicle_state\", \"actor_fix\"]\ninputs.trajectory = {{}}\nrate_hz = 100.0\n[autopilot.params]\nconnection = \"udpin:127.0.0.1:{link_port}\"\narm_and_takeoff = true\ntakeoff_altitude_m = 4.0\n\n\
             [forecaster]\noutputs = [\"actor_forecast\"]\n[forecaster.inputs.actor_fix]\ndeadline_ms = 1000\nqueue = 8\n\n\
             [planner]\noutputs = [\"trajectory\"]\ninputs.actor_forecast = {{}}\ninputs.vehicle_state = {{}}\nrate_hz = 5.0\ncycle_deadline_ms = 200.0\n[planner.params.planner]\nmin_altitude_m = 4.0\n"
        ),
    );
    let bus = Bus::open(&cfg.domain, "flight_test").unwrap();
    let truth = bus.subscriber::<SimTruth>(4).unwrap();
    let trajectories = bus.subscriber::<Trajectory>(2).unwrap();
    let up = Proc::spawn(
        &bin("cinepilot"),
        &["up", "--config", cfg.path.to_str().unwrap()],
    );

    let start = Instant::now();
    let mut first: Option<SimTruth> = None;
    let mut last: Option<SimTruth> = None;
    let (mut planned, mut holds) = (0, 0);
    let mut max_alt: f64 = 0.0;
    while start.elapsed() < Duration::from_secs(30) {
        truth.take_each(|t| {
            first.get_or_insert(*t);
            last = Some(*t);
            max_alt = max_alt.max(t.drone_pos_enu_m[2]);
        });
        trajectories.take_each(|t| {
            if t.hold == 0 {
                planned += 1
            } else {
                holds += 1
            }
        });
        std::thread::sleep(Duration::from_millis(20));
    }
    let seen = up.seen.lock().unwrap().clone();
    assert!(
        !seen.iter().any(|l| l.contains("restart")),
        "no process died: {seen:#?}"
    );
    let (first, last) = (first.expect("sim truth arrives"), last.unwrap());
    assert!(
        max_alt > 3.0,
        "the drone took off: max altitude {max_alt:.2} m"
    );
    assert!(
        planned > 50,
        "planned trajectories: {planned} (holds {holds})"
    );
    let actor_walked = (last.actor_pos_enu_m[0] - first.actor_pos_enu_m[0]).abs();
    let drone_moved = (last.drone_pos_enu_m[0] - first.drone_pos_enu_m[0]).abs();
    assert!(actor_walked > 10.0, "the actor walked {actor_walked:.1} m");
    assert!(
        drone_moved > 0.5 * actor_walked,
        "the drone followed: {drone_moved:.1} m of the actor's {actor_walked:.1} m"
    );
    let d: f64 = (0..3)
        .map(|i| (last.drone_pos_enu_m[i] - last.actor_pos_enu_m[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        (2.0..30.0).contains(&d),
        "filming distance at the end {d:.1} m"
    );
    eprintln!(
        "flight: max altitude {max_alt:.1} m, planned {planned}, holds {holds}, actor walked {actor_walked:.1} m, drone moved {drone_moved:.1} m, final distance {d:.1} m"
    );
}
