//! The one world of the seed-2018 table in which the occlusion-aware plan used to cut into a
//! sphere (40 spheres, configuration 79, with the obstacle weight 50 the table then used): the
//! occlusion and shot terms pushed the plan 0.34 m into the drone's body, where CHOMP's bounded
//! pull out of the obstacle could not win.

mod support;

use eval::flight::Flight;
use eval::{evaluation_planner_config, exact_world, metrics, world, Table1Options};
use planner::PlannerConfig;
use support::fly_table_world;

/// The evaluation's planner with the obstacle weight of the table that collided.
fn weight_50() -> PlannerConfig {
    let mut planner = evaluation_planner_config();
    planner.weights.obstacle = 50.0;
    planner
}

fn fly_world_79(planner: &PlannerConfig) -> (Flight, metrics::PathMetrics) {
    fly_table_world(40, 79, planner)
}

#[test]
fn occlusion_aware_plan_through_the_densest_world_keeps_the_drone_body_clear() {
    let (flight, m) = fly_world_79(&weight_50());
    assert!(
        !m.collision,
        "the plan passes {:.3} m from a sphere's surface",
        m.min_clearance_m
    );
    assert_eq!(
        flight.safety_passes, 1,
        "the descent alone already kept clear"
    );
    assert_eq!(flight.refused_plans, 0);
    assert!(m.visibility > 0.9, "visibility {}", m.visibility);
}

/// The colliding plan is refused, and the braking trajectory flown instead keeps clear.
#[test]
fn without_the_safety_pass_the_planner_flags_its_colliding_plan() {
    let mut planner = weight_50();
    planner.safety.rounds = 0;
    let (flight, flown) = fly_world_79(&planner);
    let refused = flight.first_refused.as_ref().expect("a refused plan");
    let w = world::generate(
        Table1Options::default().seed,
        40,
        79,
        10.0,
        &world::table1_shot(),
        &planner.framing,
    )
    .unwrap();
    let radius = Table1Options::default().drone_radius_m;
    let m = metrics::score(&exact_world(&w), refused, radius);
    assert!(
        m.collision,
        "test premise: the descent alone collides here (clearance {:.3} m)",
        m.min_clearance_m
    );
    assert_eq!(flight.refused_plans, 1, "a colliding plan was not flagged");
    assert!(!flown.collision, "the braking trajectory collides");
    assert_eq!(flight.plans_within_limits, 1);
}
