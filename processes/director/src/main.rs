//! cinepilot-director: publishes the configured shot on `shot` at start. The topic keeps its
//! last sample for late subscribers (history 1), so a planner or tracker that starts or restarts
//! later gets the shot at once; the director then idles until it is told to stop.

use cinepilot_director::DirectorParams;
use harness::process::{fail, ProcessContext};
use harness::Control;
use shared_types::{monotonic_ns, Shot};
use std::time::Duration;

fn main() {
    let ctx = ProcessContext::init("director");
    let params: DirectorParams = ctx.params(&ctx.config.director.params);
    let message = params
        .message()
        .unwrap_or_else(|(key, why)| ctx.bad_param(&key, why));
    let shots = ctx.bus.publisher::<Shot>().unwrap_or_else(|e| fail(e));
    ctx.apply_rt();
    match shots.send(message, monotonic_ns()) {
        Ok(_) => tracing::info!(
            distance_m = message.distance_m,
            phi_rel_rad = message.phi_rel_rad,
            theta_rel_rad = message.theta_rel_rad,
            "shot published"
        ),
        Err(e) => fail(e),
    }
    let interval = ctx.interval().unwrap_or(Duration::from_secs(1));
    let mut lp = ctx.new_loop();
    if let Err(e) = lp.run(&[], Some(interval), |_, _| Control::Continue) {
        fail(e)
    }
}
