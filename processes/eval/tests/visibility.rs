//! The planner's visibility pass on the seed-2018 table's worst 20-sphere world for the
//! occlusion-aware plan (configuration 84): the descent alone settles with a sphere between
//! drone and actor for almost three seconds of the ten (72 % visible), a local minimum of
//! `J_occ` its gradient does not leave; with the pass the actor is in view throughout.

use std::sync::Arc;

use cinepilot_eval::flight::{single_plan, Scene};
use cinepilot_eval::{
    evaluation_planner_config, exact_world, metrics, world, CostSetting, Table1Options,
};
use cinepilot_planner::PlannerConfig;

fn fly_world_84(planner: &PlannerConfig) -> metrics::PathMetrics {
    let options = Table1Options::default();
    let shot = world::table1_shot();
    let framing = planner.framing;
    let w = world::generate(options.seed, 20, 84, 10.0, &shot, &framing).unwrap();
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
    assert_eq!(flight.refused_plans, 0);
    metrics::score(&exact_world(&w), &flight.samples, options.drone_radius_m)
}

#[test]
fn the_visibility_pass_brings_the_actor_back_into_view_behind_a_sphere() {
    let mut without = evaluation_planner_config();
    without.safety.visibility_rounds = 0;
    let before = fly_world_84(&without);
    assert!(
        before.visibility < 0.9,
        "test premise: the descent alone loses the actor here (visible {:.3})",
        before.visibility
    );
    let after = fly_world_84(&evaluation_planner_config());
    assert!(!after.collision, "clearance {:.3} m", after.min_clearance_m);
    assert!(
        after.visibility >= 0.99,
        "visible {:.3} with the pass, {:.3} without",
        after.visibility,
        before.visibility
    );
}
