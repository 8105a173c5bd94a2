//! `cinepilot sim --unknown-map`: the planner is not given the world. The simulator's LiDAR
//! sweeps it (`point_scan`), the mapper integrates the sweeps into the distance fields and
//! sends their blocks (`map_update`), and the planner starts from a map in which every voxel
//! is unknown (solid for collision, transparent for lines of sight) and writes the blocks in.
//! The simulator, the camera and the scoring keep the scenario's world: it is the truth.
//!
//! The learnt map is written to `<out>/map/` when the mapper stops (`surface.ply`, `map.sdf`);
//! the report scores it against the world ([`super::map_score`]).

use std::path::Path;

use crate::flight_scenario::set;

/// The directory under `--out` the mapper writes the learnt map to.
pub const MAP_DIR: &str = "map";

/// Rewrites the flight's configuration `cfg` for an unknown map; returns the sensor's range, m.
pub fn apply(cfg: &mut toml::Table, out_dir: &Path) -> Result<f64, String> {
    let map = get(cfg, &["sim", "params", "map"])
        .and_then(toml::Value::as_table)
        .cloned()
        .ok_or("--unknown-map: the scenario has no [map] (nothing to learn a grid from)")?;
    let mut grid = toml::Table::new();
    for key in ["bounds", "voxel_size_m", "truncation_m"] {
        if let Some(v) = map.get(key) {
            grid.insert(key.into(), v.clone());
        }
    }
    let mut online = grid.clone();
    online.insert("online".into(), true.into());
    set(cfg, &["planner", "params", "map"], online.into());
    let mut queue = toml::Table::new();
    queue.insert("queue".into(), 16.into());
    set(cfg, &["planner", "inputs", "map_update"], queue.into());

    let sim = cfg
        .get_mut("sim")
        .and_then(toml::Value::as_table_mut)
        .ok_or("--unknown-map: the configuration has no [sim]")?;
    let outputs = sim
        .entry("outputs")
        .or_insert_with(|| toml::Value::Array(Vec::new()))
        .as_array_mut()
        .ok_or("sim.outputs is not a list")?;
    if !outputs.iter().any(|o| o.as_str() == Some("point_scan")) {
        outputs.push("point_scan".into());
    }
    set(cfg, &["sim", "params", "lidar", "enabled"], true.into());
    // 20 m: twice what the planner's 10 s horizon needs at a walker's pace, and the TSDF's
    // cost grows with the cube of it. A scenario's own `[sim.params.lidar]` wins.
    const RANGE: &[&str] = &["sim", "params", "lidar", "max_range_m"];
    let range = match get(cfg, RANGE) {
        Some(r) => r.clone(),
        None => {
            set(cfg, RANGE, 20.0.into());
            20.0.into()
        }
    };
    let range_m = range
        .as_float()
        .or_else(|| range.as_integer().map(|i| i as f64))
        .ok_or("sim.params.lidar.max_range_m is not a number")?;

    set(
        cfg,
        &["mapper", "outputs"],
        vec![toml::Value::from("map_update")].into(),
    );
    let mut scan = toml::Table::new();
    scan.insert("deadline_ms".into(), 500.0.into());
    scan.insert("queue".into(), 2.into());
    set(cfg, &["mapper", "inputs", "point_scan"], scan.into());
    let mut params = grid;
    params.insert("max_range_m".into(), range);
    params.insert(
        "output_dir".into(),
        out_dir.join(MAP_DIR).display().to_string().into(),
    );
    set(cfg, &["mapper", "params"], params.into());
    Ok(range_m)
}

/// The value at `path` in `cfg`, if there is one.
fn get<'a>(cfg: &'a toml::Table, path: &[&str]) -> Option<&'a toml::Value> {
    let (first, rest) = path.split_first()?;
    rest.iter().try_fold(cfg.get(*first)?, |v, key| v.get(*key))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_map_flight_gives_the_planner_only_the_grid_and_the_mapper_the_sweeps() {
        let mut cfg: toml::Table = toml::from_str(
            r#"
            [sim]
            outputs = ["sim_truth"]
            [sim.params.map]
            bounds = { min = [-5.0, -5.0, -1.0], max = [5.0, 5.0, 4.0] }
            voxel_size_m = 0.5
            primitives = [{ type = "sphere", center = [1.0, 0.0, 1.0], radius = 1.0 }]
            [planner.params.map]
            bounds = { min = [-5.0, -5.0, -1.0], max = [5.0, 5.0, 4.0] }
            voxel_size_m = 0.5
            primitives = [{ type = "sphere", center = [1.0, 0.0, 1.0], radius = 1.0 }]
            "#,
        )
        .unwrap();
        apply(&mut cfg, Path::new("/tmp/out")).unwrap();
        let planner_map = &cfg["planner"]["params"]["map"];
        assert_eq!(planner_map["online"].as_bool(), Some(true));
        assert!(
            planner_map.get("primitives").is_none(),
            "the world is not given"
        );
        assert_eq!(
            cfg["sim"]["params"]["map"]["primitives"]
                .as_array()
                .unwrap()
                .len(),
            1
        );
        assert!(cfg["sim"]["outputs"]
            .as_array()
            .unwrap()
            .contains(&"point_scan".into()));
        assert_eq!(
            cfg["mapper"]["params"]["voxel_size_m"].as_float(),
            Some(0.5)
        );
        assert_eq!(
            cfg["mapper"]["params"]["output_dir"].as_str(),
            Some("/tmp/out/map")
        );
        let mut no_map: toml::Table = toml::from_str("[sim]\n").unwrap();
        assert!(apply(&mut no_map, Path::new("/tmp"))
            .unwrap_err()
            .contains("[map]"));
    }
}
