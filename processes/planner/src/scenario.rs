//! Offline planning problems as JSON files, and the map specification the planner process also
//! reads. The schema is documented field by field in `processes/planner/README.md`; unknown
//! fields are rejected and every error names the field (`map.primitives[2].radius`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::actor;
use crate::error::{MapError, ScenarioError};
use crate::geometry::{self, AxisAlignedBox, OrientedBox, Primitive, Sphere, VerticalCylinder};
use crate::grid::GridSpec;
use crate::map::cache::{self, CacheOutcome};
use crate::map::heightmap::{self, PgmPlacement};
use crate::occupancy::OccupancyGrid;
use crate::optimizer::StopReason;
use crate::planner::{CostBreakdown, DroneState, PlanRequest, Planner, PlannerConfig};
use crate::sdf::SignedDistanceMap;
use crate::shot::Shot;
use crate::trajectory::LimitCheck;

/// A primitive as written in JSON. Oriented boxes take either a yaw or a quaternion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PrimitiveSpec {
    Sphere {
        center: [f64; 3],
        radius: f64,
    },
    /// Axis-aligned.
    Box {
        center: [f64; 3],
        half_extents: [f64; 3],
    },
    OrientedBox {
        center: [f64; 3],
        half_extents: [f64; 3],
        /// Rotation about +z, rad.
        #[serde(default)]
        yaw_rad: Option<f64>,
        /// Rotation as a unit quaternion `[w, x, y, z]` (normalised on load).
        #[serde(default)]
        quaternion_wxyz: Option<[f64; 4]>,
    },
    /// Vertical axis.
    Cylinder {
        center_xy: [f64; 2],
        radius: f64,
        z_min: f64,
        z_max: f64,
    },
}

impl PrimitiveSpec {
    /// The primitive, or the name of the offending field and why.
    pub fn to_primitive(&self) -> Result<Primitive, (&'static str, String)> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err((
                    field,
                    format!("must be a positive number of metres, got {v}"),
                ))
            }
        };
        let extents = |h: [f64; 3]| -> Result<Vector3<f64>, (&'static str, String)> {
            for v in h {
                positive("half_extents", v)?;
            }
            Ok(Vector3::from(h))
        };
        Ok(match *self {
            PrimitiveSpec::Sphere { center, radius } => Primitive::Sphere(Sphere {
                center: center.into(),
                radius: positive("radius", radius)?,
            }),
            PrimitiveSpec::Box {
                center,
                half_extents,
            } => Primitive::Box(AxisAlignedBox {
                center: center.into(),
                half_extents: extents(half_extents)?,
            }),
            PrimitiveSpec::OrientedBox {
                center,
                half_extents,
                yaw_rad,
                quaternion_wxyz,
            } => {
                let rotation = match (yaw_rad, quaternion_wxyz) {
                    (Some(yaw), None) => UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                    (None, Some([w, x, y, z])) => {
                        let q = nalgebra::Quaternion::new(w, x, y, z);
                        let norm = q.norm();
                        if norm.is_nan() || norm <= 1e-9 {
                            return Err(("quaternion_wxyz", "must not be zero".into()));
                        }
                        UnitQuaternion::from_quaternion(q)
                    }
                    _ => {
                        return Err((
                            "yaw_rad",
                            "give exactly one of 'yaw_rad' and 'quaternion_wxyz'".into(),
                        ))
                    }
                };
                Primitive::OrientedBox(OrientedBox {
                    center: center.into(),
                    half_extents: extents(half_extents)?,
                    rotation,
                })
            }
            PrimitiveSpec::Cylinder {
                center_xy,
                radius,
                z_min,
                z_max,
            } => {
                if z_max.partial_cmp(&z_min) != Some(std::cmp::Ordering::Greater) {
                    return Err(("z_max", format!("must exceed z_min ({z_min}), got {z_max}")));
                }
                Primitive::Cylinder(VerticalCylinder {
                    center_xy: Vector2::from(center_xy),
                    radius: positive("radius", radius)?,
                    z_min,
                    z_max,
                })
            }
        })
    }
}

/// Region of space the map covers, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// How primitives become distances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PrimitiveDistance {
    /// The exact distance at every voxel centre (used when the map has primitives only).
    #[default]
    Analytic,
    /// Rasterised into occupancy and transformed with the EDT, like point clouds.
    Edt,
}

/// A height map file; `pgm` places a PGM image (text grids carry their own placement).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightMapSpec {
    /// Path relative to the scenario (or config) file.
    pub file: PathBuf,
    #[serde(default)]
    pub pgm: Option<PgmPlacement>,
}

impl HeightMapSpec {
    /// Reads the height map; `base` is the directory relative paths start from.
    pub fn load(&self, base: &Path) -> Result<heightmap::HeightMap, MapError> {
        let path = base.join(&self.file);
        match &self.pgm {
            Some(placement) => heightmap::load_pgm(&path, placement),
            None => heightmap::load_text(&path),
        }
    }
}

/// Everything needed to build a distance map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    pub bounds: Bounds,
    pub voxel_size_m: f64,
    /// Distances are clamped to ±this, m; keep it above the cost margins.
    #[serde(default = "default_truncation")]
    pub truncation_m: f64,
    #[serde(default)]
    pub primitives: Vec<PrimitiveSpec>,
    #[serde(default)]
    pub primitive_distance: PrimitiveDistance,
    /// `.ply`, `.pcd` or `.xyz` files, relative to the scenario file.
    #[serde(default)]
    pub point_clouds: Vec<PathBuf>,
    #[serde(default)]
    pub height_map: Option<HeightMapSpec>,
    /// Cache file for the built map, relative to the scenario file.
    #[serde(default)]
    pub cache: Option<PathBuf>,
}

fn default_truncation() -> f64 {
    5.0
}

/// How a map was obtained.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapReport {
    pub dims: [usize; 3],
    pub voxel_size_m: f64,
    pub occupied_voxels: Option<usize>,
    pub build_time_s: f64,
    /// `"hit"`, `"rebuilt: <reason>"`, or absent without a cache.
    pub cache: Option<String>,
}

impl MapSpec {
    /// The primitives, with errors naming `map.primitives[i].<field>`.
    pub fn primitives(&self, file: &Path) -> Result<Vec<Primitive>, ScenarioError> {
        self.primitives
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.to_primitive()
                    .map_err(|(field, message)| ScenarioError::Field {
                        path: file.into(),
                        field: format!("map.primitives[{i}].{field}"),
                        message,
                    })
            })
            .collect()
    }

    /// Builds (or reads from the cache) the distance map. `file` is the scenario or config
    /// file the relative paths are resolved against.
    pub fn build(&self, file: &Path) -> Result<(SignedDistanceMap, MapReport), ScenarioError> {
        let started = Instant::now();
        let base = file.parent().unwrap_or(Path::new("."));
        let primitives = self.primitives(file)?;
        let grid = GridSpec::from_bounds(
            self.bounds.min.into(),
            self.bounds.max.into(),
            self.voxel_size_m,
        )
        .map_err(|e| ScenarioError::Field {
            path: file.into(),
            field: "map.bounds".into(),
            message: e.to_string(),
        })?;
        let mut occupied = None;
        let mut build = || -> Result<SignedDistanceMap, MapError> {
            let primitives_only = self.point_clouds.is_empty() && self.height_map.is_none();
            if primitives_only && self.primitive_distance == PrimitiveDistance::Analytic {
                return SignedDistanceMap::from_primitives(grid, &primitives, self.truncation_m);
            }
            let mut occ = OccupancyGrid::new(grid);
            for p in &primitives {
                occ.insert_primitive(p);
            }
            for cloud in &self.point_clouds {
                occ.insert_points(&crate::map::load_point_cloud(&base.join(cloud))?);
            }
            if let Some(hm) = &self.height_map {
                occ.insert_height_map(&hm.load(base)?);
            }
            occupied = Some(occ.count_occupied());
            SignedDistanceMap::from_occupancy(&occ, self.truncation_m)
        };
        let (map, cache) = match &self.cache {
            None => (build()?, None),
            Some(cache_file) => {
                let key = self.source_key(base)?;
                let (map, outcome) = cache::load_or_build(&base.join(cache_file), key, build)?;
                let note = match outcome {
                    CacheOutcome::Hit => "hit".to_string(),
                    CacheOutcome::Rebuilt { reason } => format!("rebuilt: {reason}"),
                };
                (map, Some(note))
            }
        };
        let report = MapReport {
            dims: map.grid().dims,
            voxel_size_m: map.grid().voxel_size,
            occupied_voxels: occupied,
            build_time_s: started.elapsed().as_secs_f64(),
            cache,
        };
        Ok((map, report))
    }

    /// The cache key: this spec and the bytes of every file it reads.
    fn source_key(&self, base: &Path) -> Result<u32, MapError> {
        let spec = serde_json::to_vec(self).unwrap_or_default();
        let mut files = Vec::new();
        let paths = self
            .point_clouds
            .iter()
            .chain(self.height_map.as_ref().map(|h| &h.file));
        for p in paths {
            let path = base.join(p);
            files.push(std::fs::read(&path).map_err(|source| MapError::Io { path, source })?);
        }
        let mut parts: Vec<&[u8]> = vec![&spec];
        parts.extend(files.iter().map(Vec::as_slice));
        Ok(cache::source_key(&parts))
    }
}

/// The actor's path: timed samples `[t, x, y, z]`, linearly interpolated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorSpec {
    pub path: Vec<[f64; 4]>,
}

/// A complete offline planning problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub map: MapSpec,
    pub actor: ActorSpec,
    pub shot: Shot,
    pub drone: DroneState,
    /// Plan start time, s (default: the first actor sample's time).
    #[serde(default)]
    pub t0: Option<f64>,
    #[serde(default)]
    pub planner: PlannerConfig,
}

/// A trajectory point with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedState {
    pub t: f64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

/// A path point with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedPoint {
    pub t: f64,
    pub position: Vector3<f64>,
}

/// What [`plan_scenario`] produced, serialisable to JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    pub scenario: PathBuf,
    pub map: MapReport,
    pub trajectory: Vec<TimedState>,
    pub ideal_path: Vec<TimedPoint>,
    pub actor_path: Vec<TimedPoint>,
    pub costs_before: CostBreakdown,
    pub costs_after: CostBreakdown,
    pub iterations: usize,
    pub stop: StopReason,
    pub plan_time_s: f64,
    pub limits: LimitCheck,
    /// The planner's own check against its map: smallest clearance along the plan (m), whether
    /// the drone's body stays clear, and the safety-pass rounds that ran.
    pub map_clearance_m: f64,
    pub collision_free: bool,
    pub safety_rounds: usize,
    /// Fraction of camera-to-actor segments that no primitive blocks (exact geometry; point
    /// clouds and height maps are not counted).
    pub actor_visibility: f64,
    /// Smallest exact clearance between the trajectory's segments and the primitives, m.
    pub min_primitive_clearance_m: Option<f64>,
}

/// Reads a scenario file; errors name the JSON field.
pub fn load_scenario(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
        path: path.into(),
        source,
    })?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    serde_path_to_error::deserialize(de).map_err(|e| ScenarioError::Field {
        path: path.into(),
        field: e.path().to_string(),
        message: e.into_inner().to_string(),
    })
}

/// Loads, builds the map for, and plans one scenario from a cold start.
pub fn plan_scenario(path: &Path) -> Result<PlanReport, ScenarioError> {
    let scenario = load_scenario(path)?;
    let field = |field: &str, message: String| ScenarioError::Field {
        path: path.into(),
        field: field.into(),
        message,
    };
    if scenario.actor.path.is_empty() {
        return Err(field("actor.path", "needs at least one sample".into()));
    }
    let timed: Vec<(f64, Vector3<f64>)> = scenario
        .actor
        .path
        .iter()
        .map(|&[t, x, y, z]| (t, Vector3::new(x, y, z)))
        .collect();
    let forecast = actor::from_timed_positions(&timed);
    actor::validate(&forecast).map_err(|e| field("actor.path", e.to_string()))?;
    let (map, map_report) = scenario.map.build(path)?;
    let primitives = scenario.map.primitives(path)?;
    let mut planner = Planner::new(std::sync::Arc::new(map), scenario.planner)
        .map_err(|e| field("planner", e.to_string()))?;
    let request = PlanRequest {
        t0: scenario.t0.unwrap_or(timed[0].0),
        drone: scenario.drone,
        actor_forecast: &forecast,
        shot: &scenario.shot,
    };
    let result = planner
        .plan(&request, None)
        .map_err(|source| ScenarioError::Plan {
            path: path.into(),
            source,
        })?;
    let tr = &result.trajectory;
    let time = |i: usize| tr.t0 + i as f64 * tr.dt;
    let timed_points = |v: &[Vector3<f64>]| -> Vec<TimedPoint> {
        v.iter()
            .enumerate()
            .map(|(i, &position)| TimedPoint {
                t: time(i),
                position,
            })
            .collect()
    };
    let visible = tr
        .positions
        .iter()
        .zip(&result.actor_path)
        .filter(|(q, a)| geometry::segment_is_clear(&primitives, q, a))
        .count();
    let clearance = (!primitives.is_empty()).then(|| {
        tr.positions
            .windows(2)
            .map(|w| geometry::segment_clearance(&primitives, &w[0], &w[1]))
            .fold(f64::INFINITY, f64::min)
    });
    Ok(PlanReport {
        scenario: path.into(),
        map: map_report,
        trajectory: (0..tr.positions.len())
            .map(|i| TimedState {
                t: time(i),
                position: tr.positions[i],
                velocity: tr.velocities[i],
                acceleration: tr.accelerations[i],
            })
            .collect(),
        ideal_path: timed_points(&result.ideal_path),
        actor_path: timed_points(&result.actor_path),
        costs_before: result.initial_costs,
        costs_after: result.final_costs,
        iterations: result.iterations,
        stop: result.stop,
        plan_time_s: result.compute_time_s,
        limits: result.limits,
        map_clearance_m: result.min_clearance_m,
        collision_free: result.collision_free,
        safety_rounds: result.safety_rounds,
        actor_visibility: visible as f64 / tr.positions.len() as f64,
        min_primitive_clearance_m: clearance,
    })
}
