//! `cinepilot sim --unknown-map`: the planner is not given the world. The simulator's LiDAR
//! sweeps it (`point_scan`), the mapper integrates the sweeps into the distance fields and
//! sends their blocks (`map_update`), and the planner starts from a map in which every voxel
//! is unknown (solid for collision, transparent for lines of sight) and writes the blocks in.
//! The simulator, the camera and the scoring keep the scenario's world: it is the truth.
//!
//! The learnt map is written to `<out>/map/` when the mapper stops (`surface.ply`, `map.sdf`);
//! the report scores it against the world ([`super::map_score`]).

use std::path::Path;

use rt_config::{Layered, Overlay};
use serde::Serialize;

/// The directory under `--out` the mapper writes the learnt map to.
pub const MAP_DIR: &str = "map";

/// Whether the configuration flies an unknown map (the `online-map` variant or one like it):
/// the planner reads the mapper's `map_update`.
pub fn is_on(cfg: &Layered) -> bool {
    cfg.get("planner.inputs.map_update").is_some()
}

/// [m] the range of the simulator's LiDAR on an online-map flight, `None` on any other.
pub fn range_m(cfg: &Layered) -> Result<Option<f64>, String> {
    if !is_on(cfg) {
        return Ok(None);
    }
    let range = cfg.get("sim.params.lidar.max_range_m").ok_or(
        "online map: sim.params.lidar.max_range_m is not set (the online-map variant sets it)",
    )?;
    range
        .as_float()
        .or_else(|| range.as_integer().map(|i| i as f64))
        .map(Some)
        .ok_or_else(|| "sim.params.lidar.max_range_m is not a number".into())
}

/// The planner's map on an unknown-map flight: the scenario's grid, every voxel unknown.
#[derive(Serialize)]
struct PlannerMap {
    #[serde(flatten)]
    grid: toml::Table,
    online: bool,
}

/// The mapper's params: the same grid, the sensor's range and where the learnt map goes.
#[derive(Serialize)]
struct MapperParams {
    #[serde(flatten)]
    grid: toml::Table,
    max_range_m: toml::Value,
    output_dir: String,
}

#[derive(Serialize)]
struct GridLayer {
    planner: crate::flight_layers::Section<MapParams>,
    mapper: crate::flight_layers::Section<MapperParams>,
}

#[derive(Serialize)]
struct MapParams {
    map: PlannerMap,
}

/// On an online-map flight, the overlay that gives the planner and the mapper the scenario's
/// grid (bounds, voxel size, truncation) instead of its world; named `origin` (the scenario).
pub fn overlay(cfg: &Layered, out_dir: &Path, origin: &Path) -> Result<Option<Overlay>, String> {
    if !is_on(cfg) {
        return Ok(None);
    }
    let map = cfg
        .get("sim.params.map")
        .and_then(toml::Value::as_table)
        .ok_or("online map: the scenario has no [map] (nothing to learn a grid from)")?;
    let grid: toml::Table = ["bounds", "voxel_size_m", "truncation_m"]
        .iter()
        .filter_map(|k| Some((k.to_string(), map.get(*k)?.clone())))
        .collect();
    let max_range_m = cfg
        .get("sim.params.lidar.max_range_m")
        .cloned()
        .ok_or("online map: sim.params.lidar.max_range_m is not set")?;
    let layer = GridLayer {
        planner: crate::flight_layers::Section {
            params: MapParams {
                map: PlannerMap {
                    grid: grid.clone(),
                    online: true,
                },
            },
        },
        mapper: crate::flight_layers::Section {
            params: MapperParams {
                grid,
                max_range_m,
                output_dir: out_dir.join(MAP_DIR).display().to_string(),
            },
        },
    };
    let mut o = Overlay::from_serialize(origin, &layer).map_err(|e| e.to_string())?;
    o.replace = vec!["planner.params.map".into(), "mapper.params".into()];
    Ok(Some(o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_map_flight_gives_the_planner_only_the_grid_and_the_mapper_the_sweeps() {
        let base = r#"
            [system]
            domain = "t_online"
            [sim]
            outputs = ["sim_truth"]
            [sim.params.map]
            bounds = { min = [-5.0, -5.0, -1.0], max = [5.0, 5.0, 4.0] }
            voxel_size_m = 0.5
            primitives = [{ type = "sphere", center = [1.0, 0.0, 1.0], radius = 1.0 }]
            [planner]
            [planner.params.map]
            bounds = { min = [-5.0, -5.0, -1.0], max = [5.0, 5.0, 4.0] }
            voxel_size_m = 0.5
            primitives = [{ type = "sphere", center = [1.0, 0.0, 1.0], radius = 1.0 }]
            "#;
        let mut cfg = Layered::from_text(base, Path::new("base.toml")).unwrap();
        assert!(overlay(&cfg, Path::new("/tmp/out"), Path::new("s.toml"))
            .unwrap()
            .is_none());
        cfg.add_variant("online-map").unwrap();
        let o = overlay(&cfg, Path::new("/tmp/out"), Path::new("s.toml"))
            .unwrap()
            .unwrap();
        cfg.apply(&o).unwrap();
        let planner_map = cfg.get("planner.params.map").unwrap();
        assert_eq!(planner_map["online"].as_bool(), Some(true));
        assert!(
            planner_map.get("primitives").is_none(),
            "the world is not given"
        );
        let sim_map = cfg.get("sim.params.map.primitives").unwrap();
        assert_eq!(sim_map.as_array().unwrap().len(), 1);
        assert!(cfg
            .get("sim.outputs")
            .unwrap()
            .as_array()
            .unwrap()
            .contains(&"point_scan".into()));
        let mapper = cfg.get("mapper.params").unwrap();
        assert_eq!(mapper["voxel_size_m"].as_float(), Some(0.5));
        assert_eq!(mapper["output_dir"].as_str(), Some("/tmp/out/map"));
        assert_eq!(range_m(&cfg).unwrap(), Some(20.0));
        cfg.config().unwrap().graph().check().unwrap();
        let mut no_map = Layered::from_text(
            "[system]\ndomain = \"x\"\n[sim]\n[planner]\n",
            Path::new("b.toml"),
        )
        .unwrap();
        no_map.add_variant("online-map").unwrap();
        assert!(overlay(&no_map, Path::new("/tmp"), Path::new("s.toml"))
            .unwrap_err()
            .contains("[map]"));
    }
}
