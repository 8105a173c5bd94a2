//! cinepilot-forecaster: `actor_fix` (the actor's GPS) and `actor_sighting` (the camera's
//! localisation, when declared) in, `actor_forecast` out on every accepted measurement of
//! either. Without GPS, the sightings alone carry the forecast.

use forecaster::ground::{follow_ground, terrain_height, ActorAltitude};
use forecaster::{
    Fix, FixOutcome, ForecastSample, Forecaster, ForecasterConfig, InvalidFix, Source, VisionFix,
};
use harness::{Control, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError};
use shared_types::{ActorFix, ActorForecast, ActorSighting};
use world::geodetic::{Geodetic, LocalFrame};
use world::map::heightmap::HeightMap;

fn main() {
    harness::run::<ForecasterStage>("forecaster");
}

struct ForecasterStage {
    params: ForecasterConfig,
    frame: LocalFrame,
    fixes: Option<Input<ActorFix>>,
    sightings: Option<Input<ActorSighting>>,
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
                let map = match height_map {
                    Some(hm) => Some(hm.load(config.dir()).map_err(StartError::startup)?),
                    None => None,
                };
                Some((map, *above_ground_m))
            }
        };
        let (fixes, sightings) = (ctx.subscribe_optional()?, ctx.subscribe_optional()?);
        if fixes.is_none() && sightings.is_none() {
            return Err(StartError::Config(
                "config: the forecaster needs `inputs.actor_fix` (GPS) or `inputs.actor_sighting` (vision), or both".into(),
            ));
        }
        Ok(Self {
            frame,
            fixes,
            sightings,
            forecasts: ctx.publish()?,
            ground,
            filter: Forecaster::new(&params),
            samples: vec![ForecastSample::default(); params.forecast.samples],
            silent: false,
            params,
        })
    }

    fn process(&mut self, event: Event, _: &mut Cycle<'_>) -> Control {
        if let Some(fixes) = self.fixes.clone().filter(|f| f.has_data(event)) {
            self.silent = false;
            fixes.take_each(|f| self.on_fix(f));
        } else if let Some(sightings) = self.sightings.clone().filter(|s| s.has_data(event)) {
            self.silent = false;
            sightings.take_each(|s| self.on_sighting(s));
        } else if [
            self.fixes.as_ref().map(|f| f.missed(event)),
            self.sightings.as_ref().map(|s| s.missed(event)),
        ]
        .into_iter()
        .flatten()
        .any(|missed| missed)
            && !self.silent
        {
            self.silent = true;
            tracing::warn!("no actor fix or sighting within the deadline; the planner will hold once the forecast is stale");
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
        let outcome = self.filter.on_fix(&fix);
        self.publish_after(outcome, f.stamp.t_origin_ns, "fix");
    }

    fn on_sighting(&mut self, s: &ActorSighting) {
        let v = VisionFix {
            t_s: s.stamp.t_origin_ns as f64 * 1e-9,
            pos_enu_m: s.pos_enu_m.into(),
            cov_m2: nalgebra::Matrix3::from_fn(|i, j| s.cov_m2[i][j]),
        };
        let outcome = self.filter.on_vision(&v);
        self.publish_after(outcome, s.stamp.t_origin_ns, "sighting");
    }

    /// Publishes the forecast after a measurement that moved the estimate on.
    fn publish_after(
        &mut self,
        outcome: Result<FixOutcome, InvalidFix>,
        t_origin_ns: u64,
        what: &str,
    ) {
        match outcome {
            Ok(outcome) if outcome.advanced() && self.filter.forecast_into(&mut self.samples) => {
                if let Some((map, above)) = &self.ground {
                    follow_ground(
                        &mut self.samples,
                        &|x, y| terrain_height(map.as_ref(), x, y),
                        *above,
                    );
                }
                let sources = self.sources();
                let (dt_s, samples) = (self.params.forecast.dt_s, &self.samples);
                let t0_ns = (samples[0].t_s * 1e9).round() as u64;
                let sent = self.forecasts.send_with(t_origin_ns, |m| {
                    fill(m, t0_ns, dt_s, samples);
                    m.sources = sources;
                });
                if let Err(e) = sent {
                    tracing::warn!("cannot publish the forecast: {e}");
                }
            }
            Ok(outcome) => tracing::debug!(?outcome, "{what} not used"),
            Err(e) => tracing::warn!("{what} dropped: {e}"),
        }
    }

    /// The sources accepted within the last second of the estimate.
    fn sources(&self) -> u8 {
        let Some(t) = self.filter.estimate().map(|e| e.t_s) else {
            return 0;
        };
        let recent = |s: Source| self.filter.last_accepted(s).is_some_and(|a| t - a <= 1.0);
        let mut bits = 0;
        if recent(Source::Gps) {
            bits |= shared_types::FORECAST_FROM_GPS;
        }
        if recent(Source::Vision) {
            bits |= shared_types::FORECAST_FROM_VISION;
        }
        bits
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
