//! `cinepilot shot`: the operator directs a flight. Builds a shot request from the command line
//! (the shot's scale turned into a distance with the configuration's framing, as the director
//! does), checks it, publishes it on `shot_request` and waits for the director to put it on
//! `shot`, so the user learns whether the drone will film it.

use clap::{Args, ValueEnum};
use harness::process::ProcessArgs;
use harness::Bus;
use rt_config::SystemConfig;
use shared_types::{Message, ShotMotion, ShotRequest, ShotSource};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct ShotArgs {
    /// How the shot moves: `static`, `orbit` (the line-of-action angle turns at --rate deg/s),
    /// `dolly` (the distance changes at --rate m/s; negative moves in) or `crane` (the tilt
    /// turns at --rate deg/s).
    pub motion: Motion,
    #[command(flatten)]
    pub args: ProcessArgs,
    /// The actor's height in the frame: `extreme-long` (5 %), `wide` (15 %), `medium` (30 %),
    /// `close` (60 %) or a fraction in (0, 1].
    #[arg(long, default_value = "wide", value_parser = parse_scale)]
    pub scale: f64,
    /// [deg] line-of-action angle from the actor's heading: 0 in front, 90 its left side, 180
    /// behind.
    #[arg(long, default_value_t = 90.0, allow_negative_numbers = true)]
    pub phi: f64,
    /// [deg] tilt above the actor's horizon.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub theta: f64,
    /// Where the actor sits in the frame, `X,Y` in [0, 1] from the top left.
    #[arg(long, default_value = "0.5,0.5", value_parser = parse_screen)]
    pub screen: (f64, f64),
    /// The motion's rate: deg/s for orbit and crane, m/s for dolly.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub rate: f64,
    /// [s] blend from the shot being filmed to this one (0 cuts).
    #[arg(long, default_value_t = 3.0)]
    pub transition: f64,
    /// [s] how long to wait for the director to take it.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Motion {
    Static,
    Orbit,
    Dolly,
    Crane,
}

fn parse_scale(s: &str) -> Result<f64, String> {
    use planner::ShotScale as S;
    let scale = match s {
        "extreme-long" => S::ExtremeLong,
        "wide" | "long" => S::Long,
        "medium" => S::Medium,
        "close" | "close-up" => S::CloseUp,
        f => match f.parse::<f64>() {
            Ok(v) if v > 0.0 && v <= 1.0 => S::Fraction(v),
            _ => {
                return Err(format!(
                    "'{f}' is not extreme-long, wide, medium, close or a fraction in (0, 1]"
                ))
            }
        },
    };
    Ok(scale.fraction())
}

fn parse_screen(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("'{s}' is not X,Y with both in [0, 1] (0.5,0.5 is the centre)");
    let (x, y) = s.split_once(',').ok_or_else(bad)?;
    let (x, y): (f64, f64) = (
        x.trim().parse().map_err(|_| bad())?,
        y.trim().parse().map_err(|_| bad())?,
    );
    if (0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y) {
        Ok((x, y))
    } else {
        Err(bad())
    }
}

/// The request `a` describes, with the configuration's framing (the director's, which the
/// planner shares): `Err` names the option that makes it invalid.
pub fn request(a: &ShotArgs, cfg: &SystemConfig) -> Result<ShotRequest, String> {
    let framing = match cfg.director.enabled {
        true => cfg
            .checked_params::<director::DirectorParams>("director")
            .map_err(|e| e.to_string())?
            .framing
            .framing(),
        false => planner::Framing::default(),
    };
    let (motion, rate) = match a.motion {
        Motion::Static => (ShotMotion::Static, 0.0),
        Motion::Orbit => (ShotMotion::Orbit, a.rate.to_radians()),
        Motion::Dolly => (ShotMotion::Dolly, a.rate),
        Motion::Crane => (ShotMotion::Crane, a.rate.to_radians()),
    };
    let mut r = ShotRequest::zeroed();
    let s = &mut r.shot;
    s.distance_m = planner::ShotScale::Fraction(a.scale).distance(&framing);
    s.phi_rel_rad = a.phi.to_radians();
    s.theta_rel_rad = a.theta.to_radians();
    (s.sp_x, s.sp_y) = a.screen;
    s.rate = rate;
    s.transition_s = a.transition;
    s.motion = motion as u8;
    r.source = ShotSource::Command as u8;
    r.request_id = std::process::id() as u64;
    r.validate().map_err(|e| {
        let option = match e.field {
            "distance_m" => "--scale (the distance it gives)",
            "phi_rel_rad" => "--phi",
            "theta_rel_rad" => "--theta",
            "rate" => "--rate",
            "transition_s" => "--transition",
            f => f,
        };
        format!("{option}: {}", e.reason)
    })?;
    Ok(r)
}

/// Whether the director's `shot` is the one asked for (the director keeps its own actor kind).
fn is_taken(asked: &shared_types::Shot, got: &shared_types::Shot) -> bool {
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0);
    same(asked.distance_m, got.distance_m)
        && same(asked.phi_rel_rad, got.phi_rel_rad)
        && same(asked.theta_rel_rad, got.theta_rel_rad)
        && same(asked.sp_x, got.sp_x)
        && same(asked.sp_y, got.sp_y)
        && same(asked.rate, got.rate)
        && same(asked.transition_s, got.transition_s)
        && asked.motion == got.motion
}

pub fn run(a: &ShotArgs, cfg: &SystemConfig) -> Result<ExitCode, String> {
    let r = request(a, cfg)?;
    let domain = &cfg.system.domain;
    let bus = Bus::open(domain, "shot-cli").map_err(|e| e.to_string())?;
    let shots = bus
        .subscriber::<shared_types::Shot>(shared_types::topics::SHOT.max_queue)
        .map_err(|e| e.to_string())?;
    let requests = bus.publisher::<ShotRequest>().map_err(|e| e.to_string())?;
    requests
        .send(r, shared_types::monotonic_ns())
        .map_err(|e| e.to_string())?;
    let s = &r.shot;
    println!(
        "asked for a {:?} shot at {:.1} m, phi {:.0} deg, theta {:.0} deg, screen ({:.2}, {:.2}), \
         {:.1} s transition (domain '{domain}')",
        a.motion, s.distance_m, a.phi, a.theta, s.sp_x, s.sp_y, s.transition_s
    );
    let until = Instant::now() + Duration::from_secs_f64(a.timeout.clamp(0.1, 600.0));
    while Instant::now() < until {
        let mut taken = false;
        shots.take_each(|got| taken |= is_taken(&r.shot, got));
        if taken {
            println!("the director took it: the planner and the tracker are on it");
            return Ok(ExitCode::SUCCESS);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Err(format!(
        "no director put the shot on 'shot' within {:.1} s in domain '{domain}' (is the flight \
         running there, with the director's `inputs.shot_request` declared? its log says why \
         it refused one)",
        a.timeout
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        shot: ShotArgs,
    }

    fn args(line: &str) -> Result<ShotArgs, String> {
        Cli::try_parse_from(std::iter::once("shot").chain(line.split_whitespace()))
            .map(|c| c.shot)
            .map_err(|e| e.to_string())
    }

    fn cfg() -> SystemConfig {
        harness::process::load_config(&ProcessArgs {
            config: None,
            profile: "sim".into(),
            domain: None,
        })
        .unwrap()
    }

    #[test]
    fn an_orbit_request_carries_its_rate_in_radians_and_the_distance_of_its_scale() {
        let r = request(
            &args("orbit --scale medium --phi -45 --rate 10").unwrap(),
            &cfg(),
        )
        .unwrap();
        assert_eq!(r.shot.motion, ShotMotion::Orbit as u8);
        assert!((r.shot.rate - 10f64.to_radians()).abs() < 1e-12);
        assert!((r.shot.phi_rel_rad + 45f64.to_radians()).abs() < 1e-12);
        // 1.8 m at 30 % of a 60 degree frame.
        let d = 1.8 / (2.0 * 0.3 * 30f64.to_radians().tan());
        assert!(
            (r.shot.distance_m - d).abs() < 1e-9,
            "{}",
            r.shot.distance_m
        );
    }

    #[test]
    fn a_bad_option_is_refused_naming_it() {
        assert!(args("static --screen 1.5,0.5")
            .unwrap_err()
            .contains("--screen"));
        assert!(args("static --scale huge").unwrap_err().contains("huge"));
        assert!(args("pan").is_err());
        let e = request(&args("crane --rate 9000").unwrap(), &cfg()).unwrap_err();
        assert!(e.starts_with("--rate"), "{e}");
        let e = request(&args("static --scale 0.001").unwrap(), &cfg()).unwrap_err();
        assert!(e.starts_with("--scale"), "{e}");
    }
}
