//! The tracker's losses against truth: for each time the track was lost, when the actor came
//! back into the camera's line of sight and how long the vision loop took from then to track it
//! again (`vision.losses` in the report).
//!
//! "Came back" is the start of the unbroken stretch of truth samples, ending at the
//! re-acquisition, in which nothing of the world stood between the camera and the actor's
//! centre; where the actor was never hidden (the track was lost for another reason: out of the
//! image, too small), it is the moment of the loss. The delay counts from whichever is later.

use eval::metrics::{actor_visible, Spread};
use serde::Serialize;
use shared_types::track_status;
use world::WorldMap;

use super::record::{actor_centre, camera_pose, Recording};

/// One loss of the track.
#[derive(Debug, Clone, Serialize)]
pub struct Loss {
    /// [s] flight time of the first lost frame.
    pub lost_at_s: f64,
    /// [s] when the actor was back in the camera's line of sight before the re-acquisition.
    pub reappeared_at_s: Option<f64>,
    /// [s] the first frame tracked again (None: not before the flight ended).
    pub reacquired_at_s: Option<f64>,
    /// [s] from the later of the loss and the reappearance to the re-acquisition.
    pub reacquired_after_s: Option<f64>,
}

/// Every loss, and the spread of the re-acquisition delays.
#[derive(Debug, Clone, Serialize, Default)]
pub struct LossScore {
    pub losses: Vec<Loss>,
    /// Losses never re-acquired before the flight ended.
    pub not_reacquired: usize,
    /// [s] over the re-acquired losses.
    pub reacquired_after_s: Option<Spread>,
}

/// Scores the losses in `rec.tracks` against the truth in `world`.
pub fn score(rec: &Recording, world: &WorldMap) -> LossScore {
    let flight_s = |t_ns: u64| t_ns as f64 * 1e-9 - rec.t0_mono_s;
    let clear = |i: usize| {
        let m = &rec.truth[i].1;
        actor_visible(world, &camera_pose(m).0, &actor_centre(m))
    };
    let mut out = LossScore::default();
    let tracked = |s: u8| s != track_status::LOST;
    let mut k = 1;
    while k < rec.tracks.len() {
        if !tracked(rec.tracks[k - 1].1) || tracked(rec.tracks[k].1) {
            k += 1;
            continue;
        }
        let lost_at_s = flight_s(rec.tracks[k].0);
        let back = rec.tracks[k..]
            .iter()
            .position(|t| tracked(t.1))
            .map(|j| k + j);
        let Some(back) = back else {
            out.not_reacquired += 1;
            out.losses.push(Loss {
                lost_at_s,
                reappeared_at_s: None,
                reacquired_at_s: None,
                reacquired_after_s: None,
            });
            break;
        };
        let back_s = flight_s(rec.tracks[back].0);
        // Walk back from the re-acquisition while the actor is in the line of sight.
        let mut i = rec.truth.partition_point(|(t, _)| *t <= back_s);
        let mut reappeared = None;
        while i > 0 && clear(i - 1) {
            i -= 1;
            reappeared = Some(rec.truth[i].0);
            if rec.truth[i].0 <= lost_at_s {
                break;
            }
        }
        let from = reappeared.map_or(lost_at_s, |r| r.max(lost_at_s));
        out.losses.push(Loss {
            lost_at_s,
            reappeared_at_s: reappeared,
            reacquired_at_s: Some(back_s),
            reacquired_after_s: Some(back_s - from),
        });
        k = back + 1;
    }
    let delays: Vec<f64> = out
        .losses
        .iter()
        .filter_map(|l| l.reacquired_after_s)
        .collect();
    out.reacquired_after_s = (!delays.is_empty()).then(|| Spread::of(&delays));
    out
}

/// One line for the terminal.
pub fn print(s: &LossScore) {
    if s.losses.is_empty() {
        return;
    }
    let each: Vec<String> = s
        .losses
        .iter()
        .map(|l| match (l.reappeared_at_s, l.reacquired_after_s) {
            (_, None) => format!("lost {:.1} s, not re-acquired", l.lost_at_s),
            (Some(r), Some(d)) => format!(
                "lost {:.1} s, back in sight {:.1} s, tracked {:.2} s later",
                l.lost_at_s, r, d
            ),
            (None, Some(d)) => format!("lost {:.1} s, tracked {:.2} s later", l.lost_at_s, d),
        })
        .collect();
    println!("  track losses: {}", each.join("; "));
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use shared_types::{Message, SimTruth};
    use world::geometry::{AxisAlignedBox, Primitive};

    /// An actor walking east along y = 0 past a wall (x 10..14) between it and a camera
    /// hovering at y = -10; the track is lost from 12 s to 18.5 s.
    fn flight() -> (Recording, WorldMap) {
        let wall = Primitive::Box(AxisAlignedBox {
            center: Vector3::new(12.0, -2.5, 2.5),
            half_extents: Vector3::new(2.0, 0.5, 2.5),
        });
        let world = WorldMap {
            primitives: vec![wall],
            ..WorldMap::default()
        };
        let mut rec = Recording::default();
        for k in 0..300 {
            let t = k as f64 * 0.1;
            let mut m = SimTruth::zeroed();
            m.stamp.t_origin_ns = (t * 1e9) as u64;
            m.actor_pos_enu_m = [t, 0.0, 0.0];
            m.actor_height_m = 1.8;
            m.drone_pos_enu_m = [t, -10.0, 1.0];
            m.camera_q_enu_flu = [1.0, 0.0, 0.0, 0.0];
            rec.truth.push((t, m));
            let status = if (12.0..18.5).contains(&t) {
                track_status::LOST
            } else {
                track_status::TRACKING
            };
            rec.tracks.push((m.stamp.t_origin_ns, status));
        }
        (rec, world)
    }

    #[test]
    fn a_loss_behind_a_wall_counts_from_when_the_actor_came_back_into_sight() {
        let (rec, world) = flight();
        let s = score(&rec, &world);
        assert_eq!(s.losses.len(), 1);
        let l = &s.losses[0];
        assert!((l.lost_at_s - 12.0).abs() < 1e-6);
        // The sight line from y = -10 to the actor passes the wall (y -3..-2) while the actor's x
        // is within the wall's x (the camera moves with it): visible again from x = 14.
        let r = l.reappeared_at_s.unwrap();
        assert!((r - 14.1).abs() < 0.11, "{r}");
        assert!((l.reacquired_after_s.unwrap() - (18.5 - r)).abs() < 1e-6);
        assert_eq!(s.not_reacquired, 0);
    }

    #[test]
    fn a_loss_never_recovered_is_counted_as_such() {
        let (mut rec, world) = flight();
        for t in rec.tracks.iter_mut().skip(120) {
            t.1 = track_status::LOST;
        }
        let s = score(&rec, &world);
        assert_eq!(s.not_reacquired, 1);
        assert!(s.reacquired_after_s.is_none());
    }
}
