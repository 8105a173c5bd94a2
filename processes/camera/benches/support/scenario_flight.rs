//! A synthetic flight over each example scenario's map (`processes/sim/examples/*.toml`): the
//! actor moves from its start along its heading at its speed, and the camera looks at it from the
//! scenario's shot distance and elevation while its bearing sweeps from the shot's side through
//! +-1 rad ([`Flight::Shot`]), or circles it once in 21 s ([`Flight::Orbit`], so that the hill
//! of `car_by_a_hill`, behind the shot's camera, is in view too). It stands in for the planner's
//! flight, which needs the whole stack (the camera climbs over an obstacle in its way instead
//! of planning around it); the render cost depends on what is in view, not on how the drone got
//! there.

use camera::sim::{load_scene, Scene};
use camera::SimViewParams;
use nalgebra::Vector3;
use shared_types::{SimTruth, Stamp};
use std::path::{Path, PathBuf};

/// One example scenario: its map as the renderer's scene and the actor and shot the flight
/// follows.
pub struct Scenario {
    pub name: String,
    pub scene: Scene,
    actor_start: Vector3<f64>,
    heading_rad: f64,
    speed_m_s: f64,
    kind: u8,
    distance_m: f64,
    elevation_rad: f64,
    phi_rel_rad: f64,
}

/// How the camera's bearing around the actor moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Flight {
    /// From the shot's side, sweeping +-1 rad.
    Shot,
    /// Once around, starting from the shot's side.
    Orbit,
}

/// The example scenarios, by file name.
pub fn examples() -> Vec<Scenario> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../sim/examples");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files.iter().map(|f| Scenario::load(f)).collect()
}

impl Scenario {
    fn load(file: &Path) -> Self {
        let text = std::fs::read_to_string(file).unwrap();
        let doc: toml::Table = toml::from_str(&text).unwrap();
        let mut view = toml::Table::new();
        if let Some(map) = doc.get("map") {
            view.insert("map".into(), map.clone());
        }
        let params: SimViewParams = toml::Value::Table(view).try_into().unwrap();
        let scene = load_scene(&params, file).unwrap();
        let actor = &doc["actor"];
        let f = |v: &toml::Value, key: &str, default: f64| {
            v.get(key)
                .and_then(|x| x.as_float().or(x.as_integer().map(|i| i as f64)))
                .unwrap_or(default)
        };
        let start = actor["start_enu_m"].as_array().unwrap();
        let kind = match actor["kind"].as_str().unwrap() {
            "car" => 1,
            "bicycle" => 2,
            "motorcycle" => 3,
            _ => 0,
        };
        let shot = &doc["shot"]["params"];
        // The distance at which the actor fills `fraction` of the 60 degree vertical view.
        let fraction = f(&shot["scale"], "fraction", 0.15);
        let distance_m = (1.8 / (fraction * 2.0 * 30f64.to_radians().tan())).clamp(6.0, 30.0);
        Self {
            name: file.file_stem().unwrap().to_string_lossy().into_owned(),
            scene,
            actor_start: Vector3::new(f(&start[0], "", 0.0), f(&start[1], "", 0.0), 0.0),
            heading_rad: f(actor, "heading_deg", 0.0).to_radians(),
            speed_m_s: f(actor, "speed_m_s", 1.4),
            kind,
            distance_m,
            elevation_rad: f(shot, "theta_rel_rad", 0.35),
            phi_rel_rad: f(shot, "phi_rel_rad", std::f64::consts::FRAC_PI_2),
        }
    }

    /// The truth of frame `k` (30 Hz) of `flight`; `look_at` gives the camera attitude.
    pub fn truth(
        &self,
        flight: Flight,
        k: usize,
        look_at: impl Fn(Vector3<f64>, Vector3<f64>) -> [f64; 4],
    ) -> SimTruth {
        let t = k as f64 / 30.0;
        let ground = |x: f64, y: f64| {
            self.scene
                .terrain
                .as_ref()
                .and_then(|hm| hm.height_at(x, y))
                .unwrap_or(0.0)
        };
        let dir = Vector3::new(self.heading_rad.cos(), self.heading_rad.sin(), 0.0);
        let mut actor = self.actor_start + dir * (self.speed_m_s * t);
        actor.z = ground(actor.x, actor.y);
        let bearing = self.heading_rad
            + self.phi_rel_rad
            + match flight {
                Flight::Shot => (0.25 * t).sin(),
                Flight::Orbit => 0.3 * t,
            };
        let (r, el) = (self.distance_m, self.elevation_rad);
        let mut eye = actor
            + Vector3::new(
                r * el.cos() * bearing.cos(),
                r * el.cos() * bearing.sin(),
                r * el.sin(),
            );
        eye.z = eye.z.max(ground(eye.x, eye.y) + 3.0);
        // Over an obstacle in the way, as the planner would climb (not through it).
        for p in &self.scene.primitives {
            let (lo, hi) = p.bounds();
            let near = |k: usize| lo[k] - 1.0 <= eye[k] && eye[k] <= hi[k] + 1.0;
            if near(0) && near(1) && eye.z <= hi.z + 1.0 {
                eye.z = hi.z + 1.0;
            }
        }
        SimTruth {
            stamp: Stamp::default(),
            t_sim_s: t,
            drone_pos_enu_m: eye.into(),
            drone_vel_enu_m_s: [0.0; 3],
            drone_acc_enu_m_s2: [0.0; 3],
            drone_q_enu_flu: [1.0, 0.0, 0.0, 0.0],
            camera_q_enu_flu: look_at(eye, actor + Vector3::new(0.0, 0.0, 1.0)),
            actor_pos_enu_m: actor.into(),
            actor_yaw_enu_rad: self.heading_rad,
            actor_height_m: 1.8,
            actor_kind: self.kind,
            offboard: 0,
            _pad: [0; 6],
            setpoint: Default::default(),
        }
    }
}
