//! The map specification every process reads from its scenario or config file (`map` in JSON or
//! TOML): the region, the primitives, the point-cloud and height-map files. The planner builds its
//! distance map from it, the simulator, the camera's renderer and the scorer their exact world,
//! the forecaster its ground; so it lives here, with no planning in it. The schema is documented
//! field by field in `processes/planner/README.md`; unknown fields are rejected and every error
//! names the field (`map.primitives[2].radius`).

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::MapError;
use crate::geometry::{AxisAlignedBox, OrientedBox, Primitive, Sphere, VerticalCylinder};
use crate::map::heightmap::{self, PgmPlacement};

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
    /// `.ply`, `.pcd` or `.xyz` files, relative to the scenario file, each a file name (points
    /// as obstacles) or `{ file, kind, origin }` saying what the points are.
    #[serde(default)]
    pub point_clouds: Vec<PointCloudSpec>,
    #[serde(default)]
    pub height_map: Option<HeightMapSpec>,
    /// Cache file for the built map, relative to the scenario file.
    #[serde(default)]
    pub cache: Option<PathBuf>,
    /// The map is learnt in flight: the planner starts with every voxel unknown (solid for
    /// collision, transparent for lines of sight) and writes in the mapper's `map_update`
    /// blocks. Only the grid (`bounds`, `voxel_size_m`) and `truncation_m` are read.
    #[serde(default)]
    pub online: bool,
}

/// What the points of a cloud are, which decides what the map fills in around them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CloudKind {
    /// Points on obstacles, taken as they are (each fills its voxel; gaps wider than a voxel
    /// between neighbouring points are closed).
    #[default]
    Obstacles,
    /// Samples of a 2.5-D ground surface (a DEM, an aerial LiDAR ground class): everything below
    /// the surface in each column is solid.
    Terrain,
    /// The returns of a range sensor at `origin`: free space along each ray up to its return,
    /// solid at the return, unknown (and so solid for collision) behind it.
    Surface,
}

/// One point-cloud file of a map. Written as a bare file name (obstacles, as maps written
/// before kinds existed) or as a table `{ file, kind, origin }`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointCloudSpec {
    /// Path relative to the scenario (or config) file.
    pub file: PathBuf,
    pub kind: CloudKind,
    /// The sensor's position for a `surface` cloud, m; without it a PCD file's `VIEWPOINT` is
    /// used.
    pub origin: Option<[f64; 3]>,
}

/// The table form of [`PointCloudSpec`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CloudTable {
    file: PathBuf,
    #[serde(default)]
    kind: CloudKind,
    #[serde(default)]
    origin: Option<[f64; 3]>,
}

impl From<PathBuf> for PointCloudSpec {
    fn from(file: PathBuf) -> Self {
        Self {
            file,
            kind: CloudKind::Obstacles,
            origin: None,
        }
    }
}

impl<'de> Deserialize<'de> for PointCloudSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Entry;
        impl<'de> serde::de::Visitor<'de> for Entry {
            type Value = PointCloudSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a file name or a table { file, kind, origin }")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<PointCloudSpec, E> {
                Ok(PathBuf::from(v).into())
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<PointCloudSpec, A::Error> {
                let t = CloudTable::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(PointCloudSpec {
                    file: t.file,
                    kind: t.kind,
                    origin: t.origin,
                })
            }
        }
        d.deserialize_any(Entry)
    }
}

fn default_truncation() -> f64 {
    5.0
}

/// A point cloud of a map, read.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedCloud {
    pub kind: CloudKind,
    pub points: Vec<Vector3<f64>>,
    /// The sensor's position (`surface` clouds only), m.
    pub origin: Option<Vector3<f64>>,
}

impl MapSpec {
    /// Reads every point cloud; relative paths are resolved against `file`'s directory. A
    /// `surface` cloud without an origin (none given, no PCD `VIEWPOINT`) is refused naming
    /// `map.point_clouds[i].origin`.
    pub fn load_clouds(&self, file: &Path) -> Result<Vec<LoadedCloud>, MapError> {
        let base = file.parent().unwrap_or(Path::new("."));
        let field = |i: usize, name: &str, message: String| MapError::Field {
            path: file.into(),
            field: format!("map.point_clouds[{i}].{name}"),
            message,
        };
        let mut out = Vec::with_capacity(self.point_clouds.len());
        for (i, c) in self.point_clouds.iter().enumerate() {
            let (points, viewpoint) =
                crate::map::load_point_cloud_with_viewpoint(&base.join(&c.file))?;
            let origin = match (c.kind, c.origin) {
                (CloudKind::Surface, Some(o)) if o.iter().all(|v| v.is_finite()) => {
                    Some(Vector3::from(o))
                }
                (CloudKind::Surface, Some(o)) => {
                    return Err(field(i, "origin", format!("must be finite, got {o:?}")))
                }
                (CloudKind::Surface, None) => Some(viewpoint.ok_or_else(|| {
                    field(
                        i,
                        "origin",
                        format!(
                            "a surface cloud needs its sensor's position: give 'origin' or use a PCD file with a VIEWPOINT ('{}' has none)",
                            c.file.display()
                        ),
                    )
                })?),
                (_, Some(_)) => {
                    return Err(field(
                        i,
                        "origin",
                        "only a 'surface' cloud has a sensor origin".into(),
                    ))
                }
                (_, None) => None,
            };
            out.push(LoadedCloud {
                kind: c.kind,
                points,
                origin,
            });
        }
        Ok(out)
    }

    /// The ground: the height map, or the surface through the `terrain` clouds among `clouds`
    /// (at the voxel size; see [`crate::map::terrain_cloud`]). A map has one ground: both
    /// together are refused naming the first terrain cloud.
    pub fn terrain(
        &self,
        file: &Path,
        clouds: &[LoadedCloud],
    ) -> Result<Option<heightmap::HeightMap>, MapError> {
        let base = file.parent().unwrap_or(Path::new("."));
        let first_terrain = clouds.iter().position(|c| c.kind == CloudKind::Terrain);
        match (&self.height_map, first_terrain) {
            (Some(_), Some(i)) => Err(MapError::Field {
                path: file.into(),
                field: format!("map.point_clouds[{i}].kind"),
                message: "a map has one ground: a height map or terrain clouds, not both".into(),
            }),
            (Some(hm), None) => Ok(Some(hm.load(base)?)),
            (None, Some(i)) => {
                let points: Vec<Vector3<f64>> = clouds
                    .iter()
                    .filter(|c| c.kind == CloudKind::Terrain)
                    .flat_map(|c| c.points.iter().copied())
                    .collect();
                let cloud_file = base.join(&self.point_clouds[i].file);
                let t = crate::map::terrain_cloud::terrain_from_points(
                    &points,
                    self.voxel_size_m,
                    &cloud_file,
                )?;
                Ok(Some(t.height_map))
            }
            (None, None) => Ok(None),
        }
    }

    /// The primitives, with errors naming `map.primitives[i].<field>`.
    pub fn primitives(&self, file: &Path) -> Result<Vec<Primitive>, MapError> {
        self.primitives
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.to_primitive()
                    .map_err(|(field, message)| MapError::Field {
                        path: file.into(),
                        field: format!("map.primitives[{i}].{field}"),
                        message,
                    })
            })
            .collect()
    }
}
