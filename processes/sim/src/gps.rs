//! A consumer GPS receiver: white noise plus a slowly wandering bias, at a fixed rate with
//! optional jitter and dropouts, reporting geodetic fixes.
//!
//! The bias is a first-order Gauss-Markov process per axis (stationary std dev σ, correlation
//! time τ): b' = φ b + sqrt(1 - φ²) σ n with φ = exp(-Δt/τ), so its statistics do not depend
//! on the fix interval, and it keeps evolving through dropouts. Std devs are per axis (east
//! and north each get `white_h_std_m`). The reported accuracy is the total per-axis std dev,
//! sqrt(white² + bias²), as a receiver's own estimate would roughly claim.

use nalgebra::Vector3;
use rand::{rngs::StdRng, Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::Deserialize;
use world::geodetic::{Geodetic, LocalFrame};

/// Receiver model (`[sim.gps]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    /// The module is on (false: the actor wears none, `cinepilot sim --no-actor-gps`).
    pub enabled: bool,
    /// Nominal fix rate [Hz].
    pub rate_hz: f64,
    /// Std dev of each fix's time offset from its nominal slot [s] (kept within ±40 % of the
    /// period so fixes stay in order).
    pub jitter_std_s: f64,
    /// Probability that a fix is lost.
    pub dropout_probability: f64,
    /// White position noise per horizontal axis [m].
    pub white_h_std_m: f64,
    /// White position noise, vertical [m].
    pub white_v_std_m: f64,
    /// Stationary std dev of the bias per horizontal axis [m].
    pub bias_h_std_m: f64,
    /// Stationary std dev of the vertical bias [m].
    pub bias_v_std_m: f64,
    /// Correlation time of the bias [s].
    pub bias_correlation_s: f64,
    /// White velocity noise per axis [m/s] (Doppler velocity is far better than position).
    #[serde(alias = "vel_std_mps")]
    pub vel_std_m_s: f64,
    pub seed: u64,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 5.0,
            jitter_std_s: 0.01,
            dropout_probability: 0.0,
            white_h_std_m: 1.5,
            white_v_std_m: 3.0,
            bias_h_std_m: 2.0,
            bias_v_std_m: 3.0,
            bias_correlation_s: 60.0,
            vel_std_m_s: 0.2,
            seed: 1,
        }
    }
}

/// One fix as the receiver reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// Measurement time [s].
    pub t_s: f64,
    pub geodetic: Geodetic,
    /// The same measured position in the local ENU frame [m].
    pub pos_enu_m: Vector3<f64>,
    /// Measured velocity, ENU [m/s].
    pub vel_enu_m_s: Vector3<f64>,
    /// Claimed per-axis horizontal std dev [m].
    pub h_acc_m: f64,
    /// Claimed vertical std dev [m].
    pub v_acc_m: f64,
}

/// The simulated receiver.
#[derive(Debug, Clone)]
pub struct Gps {
    config: GpsConfig,
    frame: LocalFrame,
    rng: StdRng,
    bias: Vector3<f64>,
    bias_t: f64,
    /// Index of the next nominal slot and the time it is due (slot time plus jitter).
    slot: u64,
    due_t: f64,
    t0: f64,
    dropped: u64,
}

impl Gps {
    /// A receiver whose first fix is due at `t0_s`, converting through `frame`.
    pub fn new(config: GpsConfig, frame: LocalFrame, t0_s: f64) -> Self {
        let mut rng = StdRng::seed_from_u64(config.seed);
        let sigma = Vector3::new(
            config.bias_h_std_m,
            config.bias_h_std_m,
            config.bias_v_std_m,
        );
        // Start the bias from its stationary distribution, not at zero.
        let bias = sigma.map(|s| s * rng.sample::<f64, _>(StandardNormal));
        let mut gps = Self {
            config,
            frame,
            rng,
            bias,
            bias_t: t0_s,
            slot: 0,
            due_t: t0_s,
            t0: t0_s,
            dropped: 0,
        };
        gps.due_t = gps.slot_time(0);
        gps
    }

    /// Fixes lost to dropouts so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Called every physics step with the antenna's true state; returns a fix when one is due.
    /// At most one fix per call: call at least at the fix rate.
    pub fn poll(
        &mut self,
        t_s: f64,
        true_pos: &Vector3<f64>,
        true_vel: &Vector3<f64>,
    ) -> Option<GpsFix> {
        if !self.config.enabled || t_s < self.due_t {
            return None;
        }
        self.slot += 1;
        self.due_t = self.slot_time(self.slot);
        self.advance_bias(t_s);
        if self.rng.random::<f64>() < self.config.dropout_probability {
            self.dropped += 1;
            return None;
        }
        let c = &self.config;
        let white = Vector3::new(c.white_h_std_m, c.white_h_std_m, c.white_v_std_m);
        let pos_noise = white.map(|s| s * self.rng.sample::<f64, _>(StandardNormal));
        let vel_noise =
            Vector3::from_fn(|_, _| c.vel_std_m_s * self.rng.sample::<f64, _>(StandardNormal));
        let pos = true_pos + self.bias + pos_noise;
        Some(GpsFix {
            t_s,
            geodetic: self.frame.to_geodetic(&pos),
            pos_enu_m: pos,
            vel_enu_m_s: true_vel + vel_noise,
            h_acc_m: c.white_h_std_m.hypot(c.bias_h_std_m),
            v_acc_m: c.white_v_std_m.hypot(c.bias_v_std_m),
        })
    }

    fn slot_time(&mut self, slot: u64) -> f64 {
        let period = 1.0 / self.config.rate_hz;
        let jitter = self.config.jitter_std_s * self.rng.sample::<f64, _>(StandardNormal);
        self.t0 + slot as f64 * period + jitter.clamp(-0.4 * period, 0.4 * period)
    }

    fn advance_bias(&mut self, t: f64) {
        let dt = (t - self.bias_t).max(0.0);
        self.bias_t = t;
        let c = &self.config;
        let phi = (-dt / c.bias_correlation_s).exp();
        let k = (1.0 - phi * phi).sqrt();
        let sigma = Vector3::new(c.bias_h_std_m, c.bias_h_std_m, c.bias_v_std_m);
        for a in 0..3 {
            let n: f64 = self.rng.sample(StandardNormal);
            self.bias[a] = phi * self.bias[a] + k * sigma[a] * n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> LocalFrame {
        LocalFrame::new(Geodetic::new(47.397742, 8.545594, 488.0).unwrap()).unwrap()
    }

    fn std_dev(xs: &[f64]) -> f64 {
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt()
    }

    /// Polls at 100 Hz for `seconds` with the antenna at rest at `p`.
    fn collect(config: GpsConfig, seconds: f64, p: Vector3<f64>) -> (Gps, Vec<GpsFix>) {
        let mut gps = Gps::new(config, frame(), 0.0);
        let fixes = (0..(seconds * 100.0) as usize)
            .filter_map(|k| gps.poll(k as f64 * 0.01, &p, &Vector3::zeros()))
            .collect();
        (gps, fixes)
    }

    #[test]
    fn noise_statistics_match_the_configuration_over_a_long_run() {
        // 20 000 s at 5 Hz = 100 000 fixes, about 330 bias correlation times. Tolerances:
        // white part (from first differences, where the slow bias cancels) within 3 %; total
        // per-axis std dev sqrt(1.5² + 2²) = 2.5 m within 10 % (the bias has few independent
        // samples); velocity noise within 3 %.
        let p = Vector3::new(3.0, -4.0, 10.0);
        let (_, fixes) = collect(GpsConfig::default(), 20_000.0, p);
        assert!((fixes.len() as i64 - 100_000).abs() <= 1);
        for (axis, white, total) in [(0, 1.5, 2.5), (1, 1.5, 2.5), (2, 3.0, 18f64.sqrt())] {
            let err: Vec<f64> = fixes.iter().map(|f| f.pos_enu_m[axis] - p[axis]).collect();
            let diffs: Vec<f64> = err.windows(2).map(|w| w[1] - w[0]).collect();
            let white_est = std_dev(&diffs) / 2f64.sqrt();
            assert!(
                (white_est / white - 1.0).abs() < 0.03,
                "axis {axis}: white {white_est}"
            );
            let total_est = std_dev(&err);
            assert!(
                (total_est / total - 1.0).abs() < 0.10,
                "axis {axis}: total {total_est}"
            );
            let vel: Vec<f64> = fixes.iter().map(|f| f.vel_enu_m_s[axis]).collect();
            assert!((std_dev(&vel) / 0.2 - 1.0).abs() < 0.03);
        }
        assert_eq!((fixes[0].h_acc_m, fixes[0].v_acc_m), (2.5, 18f64.sqrt()));
    }

    #[test]
    fn bias_wanders_with_the_configured_correlation_time() {
        // The bias sampled at 5 Hz for 100 000 s (~1700 correlation times): stationary std dev
        // within 5 % of 2 m, autocorrelation at a lag of τ = 60 s within 0.05 of 1/e.
        let mut gps = Gps::new(GpsConfig::default(), frame(), 0.0);
        let mut bias = Vec::with_capacity(500_000);
        for k in 0..500_000u64 {
            gps.advance_bias(k as f64 * 0.2);
            bias.push(gps.bias.x);
        }
        let sd = std_dev(&bias);
        assert!((sd / 2.0 - 1.0).abs() < 0.05, "bias std dev {sd}");
        let lag = 300;
        let n = bias.len() - lag;
        let r = (0..n).map(|i| bias[i] * bias[i + lag]).sum::<f64>() / n as f64 / (sd * sd);
        assert!((r - (-1f64).exp()).abs() < 0.05, "autocorrelation at τ {r}");
    }

    #[test]
    fn fixes_come_at_the_configured_rate_with_jitter_and_dropouts() {
        let config = GpsConfig {
            rate_hz: 10.0,
            jitter_std_s: 0.02,
            dropout_probability: 0.1,
            ..GpsConfig::default()
        };
        let (gps, fixes) = collect(config, 1000.0, Vector3::zeros());
        let attempts = fixes.len() as u64 + gps.dropped();
        assert!((attempts as i64 - 10_000).abs() <= 1, "{attempts}");
        let lost = gps.dropped() as f64 / attempts as f64;
        assert!((lost - 0.1).abs() < 0.01, "dropout fraction {lost}");
        let gaps: Vec<f64> = fixes.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
        assert!(gaps.iter().all(|g| *g > 0.0), "fixes stay in order");
        assert!(
            gaps.iter().any(|g| (*g - 0.1).abs() > 0.015),
            "jitter shows"
        );
    }

    #[test]
    fn geodetic_fix_converts_back_to_the_measured_position() {
        let (_, fixes) = collect(GpsConfig::default(), 2.0, Vector3::new(120.0, -80.0, 15.0));
        let f = frame();
        for fix in &fixes {
            assert!((f.to_enu(&fix.geodetic) - fix.pos_enu_m).norm() < 1e-3);
        }
        assert_eq!(fixes.len(), 10);
    }

    #[test]
    fn same_seed_repeats_the_same_noise() {
        let a = collect(GpsConfig::default(), 5.0, Vector3::zeros()).1;
        let b = collect(GpsConfig::default(), 5.0, Vector3::zeros()).1;
        let c = collect(
            GpsConfig {
                seed: 2,
                ..GpsConfig::default()
            },
            5.0,
            Vector3::zeros(),
        )
        .1;
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
