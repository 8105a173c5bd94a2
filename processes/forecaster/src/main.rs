//! cinepilot-forecaster: `actor_fix` in, `actor_forecast` out on every accepted fix.

use cinepilot_forecaster::ground::{follow_ground, terrain_height, ActorAltitude};
use cinepilot_forecaster::{Fix, ForecastSample, Forecaster, ForecasterConfig};
use harness::{Control, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError};
use shared_types::{ActorFix, ActorForecast};
use world::geodetic::{Geodetic, LocalFrame};
use world::map::heightmap::HeightMap;

fn main() {
    harness::run::<ForecasterStage>("forecaster");
}

struct ForecasterStage {
    params: ForecasterConfig,
    frame: LocalFrame,
    fixes: Input<ActorFix>,
    forecasts: Publisher<ActorForecast>,
    /// A ground actor's height comes from the terrain (and this far above it), not from the
    /// GPS altitude.
    ground: Option<(Option<HeightMap>, f64)>,
    filter: Forecaster,
    samples: Vec<ForecastSample>,
    silent: bool,
}

impl Stage for ForecasterStage {
    type Params = ForecasterConfig;
    const SCHEDULE: Schedule = Schedule::OnData;

    fn new(params: ForecasterConfig, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let config = ctx.config();
        let o = config.system.origin;
        let origin = Geodetic {
            lat_deg: o.lat_deg,
            lon_deg: o.lon_deg,
            alt_m: o.alt_m,
        };
        let frame = LocalFrame::new(origin)
            .map_err(|e| StartError::Config(format!("config: key 'system.origin': {e}")))?;
        let ground = match &params.altitude {
            ActorAltitude::Gps => None,
            ActorAltitude::Ground {
                height_map,
                above_ground_m,
            } => {
                let base = config.source.parent().unwrap_or(std::path::Path::new("."));
                let map = match height_map {
                    Some(hm) => Some(hm.load(base).map_err(StartError::startup)?),
                    None => None,
                };
                Some((map, *above_ground_m))
            }
        };
        Ok(Self {
            frame,
            fixes: ctx.subscribe()?,
            forecasts: ctx.publish()?,
            ground,
            filter: Forecaster::new(&params),
            samples: vec![ForecastSample::default(); params.forecast.samples],
            silent: false,
            params,
        })
    }

    fn process(&mut self, event: Event, _: &mut Cycle<'_>) -> Control {
        if self.fixes.has_data(event) {
            self.silent = false;
            let fixes = self.fixes.clone();
            fixes.take_each(|f| self.on_fix(f));
        } else if self.fixes.missed(event) && !self.silent {
            self.silent = true;
            tracing::warn!("no actor fix within the deadline; the planner will hold once the forecast is stale");
        }
        Control::Continue
    }
}

impl ForecasterStage {
    fn on_fix(&mut self, f: &ActorFix) {
        let fix = Fix {
            t_s: f.stamp.t_origin_ns as f64 * 1e-9,
            pos_enu_m: self.frame.to_enu(&Geodetic {
                lat_deg: f.lat_deg,
                lon_deg: f.lon_deg,
                alt_m: f.alt_m,
            }),
            h_std_m: if f.h_acc_m.is_nan() { 0.0 } else { f.h_acc_m },
            v_std_m: if f.v_acc_m.is_nan() { 0.0 } else { f.v_acc_m },
        };
        match self.filter.on_fix(&fix) {
            Ok(outcome) if outcome.advanced() && self.filter.forecast_into(&mut self.samples) => {
                if let Some((map, above)) = &self.ground {
                    follow_ground(
                        &mut self.samples,
                        &|x, y| terrain_height(map.as_ref(), x, y),
                        *above,
                    );
                }
                let (dt_s, samples) = (self.params.forecast.dt_s, &self.samples);
                let sent = self.forecasts.send_with(f.stamp.t_origin_ns, |m| {
                    fill(m, f.stamp.t_origin_ns, dt_s, samples)
                });
                if let Err(e) = sent {
                    tracing::warn!("cannot publish the forecast: {e}");
                }
            }
            Ok(outcome) => tracing::debug!(?outcome, "fix not used"),
            Err(e) => tracing::warn!("fix dropped: {e}"),
        }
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
