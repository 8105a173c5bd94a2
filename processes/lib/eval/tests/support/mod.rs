//! A single plan through one world of the seed-2018 table, scored against its exact spheres.

use std::sync::Arc;

use eval::flight::{single_plan, Flight, Scene};
use eval::{exact_world, metrics, world, CostSetting, Table1Options};
use planner::PlannerConfig;

/// The occlusion-aware plan through world `index` of the `spheres`-sphere level, flown as the
/// table's single mode flies it, and its metrics.
pub fn fly_table_world(
    spheres: usize,
    index: usize,
    planner: &PlannerConfig,
) -> (Flight, metrics::PathMetrics) {
    let options = Table1Options::default();
    let shot = world::table1_shot();
    let framing = planner.framing;
    let w = world::generate(options.seed, spheres, index, 10.0, &shot, &framing).unwrap();
    let scene = Scene {
        world: &w,
        map: Arc::new(
            w.distance_map(options.voxel_size_m, options.truncation_m)
                .unwrap(),
        ),
        shot: &shot,
        framing: &framing,
    };
    let flight = single_plan(&scene, CostSetting::OcclusionAndObstacle, planner).unwrap();
    let m = metrics::score(&exact_world(&w), &flight.samples, options.drone_radius_m);
    (flight, m)
}
