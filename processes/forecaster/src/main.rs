//! cinepilot-forecaster: `actor_fix` in, `actor_forecast` out on every accepted fix.

use cinepilot_forecaster::ground::{follow_ground, terrain_height, ActorAltitude};
use cinepilot_forecaster::{Fix, ForecastSample, Forecaster, ForecasterConfig};
use harness::process::{fail, ProcessContext};
use harness::{Control, LoopInput, Wake};
use shared_types::{ActorFix, ActorForecast, MAX_HORIZON_POINTS};
use world::geodetic::{Geodetic, LocalFrame};

fn main() {
    let ctx = ProcessContext::init("forecaster");
    let params: ForecasterConfig = ctx.params(&ctx.config.forecaster.params);
    if let Err(e) = params.validate() {
        ctx.bad_param(e.key, &e);
    }
    if !(2..=MAX_HORIZON_POINTS).contains(&params.forecast.samples) {
        let n = params.forecast.samples;
        ctx.bad_param(
            "forecast.samples",
            format!("{n} is outside 2..={MAX_HORIZON_POINTS}"),
        );
    }
    let params = &params;
    let o = ctx.config.system.origin;
    let origin = Geodetic {
        lat_deg: o.lat_deg,
        lon_deg: o.lon_deg,
        alt_m: o.alt_m,
    };
    let frame = LocalFrame::new(origin).unwrap_or_else(|e| {
        tracing::error!("config: key 'system.origin': {e}");
        std::process::exit(rt_config::EXIT_CONFIG);
    });
    let fixes = ctx
        .bus
        .subscriber::<ActorFix>(ctx.input_queue("actor_fix"))
        .unwrap_or_else(|e| fail(e));
    let forecasts = ctx
        .bus
        .publisher::<ActorForecast>()
        .unwrap_or_else(|e| fail(e));
    // A ground actor's height comes from the terrain, not from the GPS altitude.
    let ground = match &params.altitude {
        ActorAltitude::Gps => None,
        ActorAltitude::Ground {
            height_map,
            above_ground_m,
        } => {
            let base = ctx
                .config
                .source
                .parent()
                .unwrap_or(std::path::Path::new("."));
            let map = height_map
                .as_ref()
                .map(|hm| hm.load(base).unwrap_or_else(|e| fail(e)));
            Some((map, *above_ground_m))
        }
    };
    let mut filter = Forecaster::new(params);
    let mut samples = vec![ForecastSample::default(); params.forecast.samples];
    ctx.apply_rt();

    let inputs = [LoopInput {
        source: &fixes,
        deadline: ctx.input_deadline("actor_fix"),
    }];
    let mut silent = false;
    let mut lp = ctx.new_loop();
    let result = lp.run(&inputs, None, |wake, _| {
        match wake {
            Wake::Data(_) => {
                silent = false;
                fixes.take_each(|f| {
                    let fix = Fix {
                        t_s: f.stamp.t_origin_ns as f64 * 1e-9,
                        pos_enu_m: frame.to_enu(&Geodetic {
                            lat_deg: f.lat_deg,
                            lon_deg: f.lon_deg,
                            alt_m: f.alt_m,
                        }),
                        h_std_m: if f.h_acc_m.is_nan() { 0.0 } else { f.h_acc_m },
                        v_std_m: if f.v_acc_m.is_nan() { 0.0 } else { f.v_acc_m },
                    };
                    match filter.on_fix(&fix) {
                        Ok(outcome) if outcome.advanced() && filter.forecast_into(&mut samples) => {
                            if let Some((map, above)) = &ground {
                                follow_ground(
                                    &mut samples,
                                    &|x, y| terrain_height(map.as_ref(), x, y),
                                    *above,
                                );
                            }
                            let sent = forecasts.send_with(f.stamp.t_origin_ns, |m| {
                                fill(m, f.stamp.t_origin_ns, params.forecast.dt_s, &samples)
                            });
                            if let Err(e) = sent {
                                tracing::warn!("cannot publish the forecast: {e}");
                            }
                        }
                        Ok(outcome) => tracing::debug!(?outcome, "fix not used"),
                        Err(e) => tracing::warn!("fix dropped: {e}"),
                    }
                });
            }
            Wake::Missed(_) if !silent => {
                silent = true;
                tracing::warn!("no actor fix within the deadline; the planner will hold once the forecast is stale");
            }
            _ => {}
        }
        Control::Continue
    });
    if let Err(e) = result {
        fail(e)
    }
}

fn fill(m: &mut ActorForecast, t0_ns: u64, dt_s: f64, samples: &[ForecastSample]) {
    m.t0_ns = t0_ns;
    m.dt_s = dt_s;
    m.n = samples.len() as u32;
    for (i, s) in samples.iter().enumerate() {
        m.pos_enu_m[i] = s.pos_enu_m.into();
        m.vel_enu_m_s[i] = s.vel_enu_m_s.into();
        m.pos_var_m2[i] = [
            s.pos_cov_m2[(0, 0)],
            s.pos_cov_m2[(1, 1)],
            s.pos_cov_m2[(2, 2)],
        ];
    }
}
