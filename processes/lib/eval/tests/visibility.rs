//! The planner's visibility pass on the seed-2018 table's worst 20-sphere world for the
//! occlusion-aware plan (configuration 84): the descent alone settles with a sphere between
//! drone and actor for almost three seconds of the ten (72 % visible), a local minimum of
//! `J_occ` its gradient does not leave; with the pass the actor is in view throughout.

mod support;

use eval::{evaluation_planner_config, metrics};
use planner::PlannerConfig;
use support::fly_table_world;

fn fly_world_84(planner: &PlannerConfig) -> metrics::PathMetrics {
    let (flight, m) = fly_table_world(20, 84, planner);
    assert_eq!(flight.refused_plans, 0);
    m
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
