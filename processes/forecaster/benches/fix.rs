//! Cost of what the forecaster process does on every fix: one filter update and one
//! 101-sample forecast, for both motion models.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use forecaster::{Fix, ForecastSample, Forecaster, ForecasterConfig, MotionModel};
use nalgebra::Vector3;

fn on_fix_and_forecast(c: &mut Criterion) {
    for (name, model) in [
        ("cv_fix_and_forecast_101", MotionModel::ConstantVelocity),
        ("ca_fix_and_forecast_101", MotionModel::ConstantAcceleration),
    ] {
        let mut config = ForecasterConfig::default();
        config.filter.model = model;
        let mut f = Forecaster::new(&config);
        let mut out = vec![ForecastSample::default(); config.forecast.samples];
        let mut t = 0.0f64;
        c.bench_function(name, |b| {
            b.iter(|| {
                t += 0.2;
                // A walker with a small deterministic wobble, so fixes pass the gate.
                let pos = Vector3::new(1.5 * t, 0.3 * (t * 1.7).sin(), 0.1 * (t * 0.9).cos());
                let fix = Fix {
                    t_s: t,
                    pos_enu_m: pos,
                    h_std_m: 1.5,
                    v_std_m: 3.0,
                };
                black_box(f.on_fix(black_box(&fix)).unwrap());
                black_box(f.forecast_into(&mut out));
            })
        });
    }
}

criterion_group!(benches, on_fix_and_forecast);
criterion_main!(benches);
