//! How far from `ξ_shot` the drone must be at least (single-mode worlds, seed 2018): the mean
//! over samples of the distance from `ξ_shot` to where the drone's body fits (clearance >= 0.5 m)
//! and to where `J_obs` vanishes (clearance >= 0.5 m + ε_obs), and the share of samples at
//! which `ξ_shot` itself is blocked.

use eval::metrics::distance_to_free_space;
use eval::{evaluation_planner_config, exact_world, world, LEVELS};
use rayon::prelude::*;

fn main() {
    let p = evaluation_planner_config();
    let shot = world::table1_shot();
    let r = p.drone_radius_m;
    for spheres in LEVELS {
        let rows: Vec<[f64; 3]> = (0..100)
            .into_par_iter()
            .map(|index| {
                let w = world::generate(2018, spheres, index, 10.0, &shot, &p.framing).unwrap();
                let exact = exact_world(&w);
                let (mut fits, mut free, mut blocked) = (0.0, 0.0, 0.0);
                for i in 0..101 {
                    let xi = world::ideal_camera(&w.actor, &shot, &p.framing, i as f64 * 0.1);
                    let d = distance_to_free_space(&exact, &xi, r);
                    fits += d;
                    blocked += f64::from(u8::from(d > 0.0));
                    free += distance_to_free_space(&exact, &xi, r + p.obstacle_epsilon_m);
                }
                [fits / 101.0, free / 101.0, blocked / 101.0]
            })
            .collect();
        let mean = |k: usize| rows.iter().map(|r| r[k]).sum::<f64>() / rows.len() as f64;
        println!(
            "{spheres} spheres: to where the drone fits {:.2} m, to where J_obs vanishes {:.2} m, \
             ξ_shot blocked at {:.1} % of samples",
            mean(0),
            mean(1),
            100.0 * mean(2)
        );
    }
}
