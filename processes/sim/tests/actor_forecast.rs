//! The simulated actor's GPS, converted back to ENU and fed to the forecaster, as the
//! autopilot link and the forecaster process will do: the filter accepts the fixes and its
//! 10 s forecasts stay within a bound of where the actor really goes.

use forecaster::{Fix, Forecaster, ForecasterConfig};
use sim::actor::{ActorScript, MotionKind, Pattern};
use sim::{SimConfig, SimState};

#[test]
fn forecaster_follows_the_simulated_actor_gps() {
    let config = SimConfig {
        actor: ActorScript {
            kind: MotionKind::Run,
            pattern: Pattern::ZigZag {
                leg_s: 30.0,
                angle_deg: 20.0,
            },
            seed: 5,
            ..ActorScript::default()
        },
        ..SimConfig::default()
    };
    let mut sim = SimState::new(&config, Box::new(|x, _| 0.02 * x)).unwrap();
    let mut forecaster = Forecaster::new(&ForecasterConfig::default());
    let mut truth = Vec::new();
    let mut predictions = Vec::new();
    for _ in 0..30_000 {
        let events = sim.step(0.01);
        truth.push((sim.t_s(), sim.actor().state().pos_enu_m));
        if let Some(gps) = events.gps_fix {
            let fix = Fix {
                t_s: gps.t_s,
                pos_enu_m: sim.frame().to_enu(&gps.geodetic),
                h_std_m: gps.h_acc_m,
                v_std_m: gps.v_acc_m,
            };
            forecaster.on_fix(&fix).unwrap();
            let forecast = forecaster.forecast().unwrap();
            let last = forecast.last().unwrap();
            predictions.push((last.t_s, last.pos_enu_m));
        }
    }
    let c = forecaster.counters();
    assert!(
        c.updated >= 1490 && c.reinitialised_after_outliers == 0,
        "{c:?}"
    );

    // 10 s forecasts against the truth at their time, for forecasts made 6..20 s into a
    // zig-zag leg (no forecaster can foresee the next turn, so forecasts spanning one are
    // left out). GPS bias (2 m per axis) plus 10 s of velocity error: the median stays under
    // 6 m, 95 % under 12 m.
    let mut errors: Vec<f64> = predictions
        .iter()
        .filter(|(t, _)| {
            let made = t - 10.0;
            made > 30.0 && (6.0..20.0).contains(&made.rem_euclid(30.0))
        })
        .map(|(t, p)| {
            let k = ((t / 0.01).round() as usize).min(truth.len()) - 1;
            (p - truth[k].1).xy().norm()
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let p95 = errors[errors.len() * 95 / 100];
    assert!(median < 6.0 && p95 < 12.0, "median {median} m, p95 {p95} m");
}
