//! A real depth camera's frames: where the sensor was when it took one (the drone's pose at the
//! capture time, from a short history of the flight controller's states, and the sensor's mount
//! from the frame's header), and its 16-bit counts as metres.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use shared_types::{DepthFormat, DepthFrameHeader};

use crate::error::{invalid, MapperError};
use crate::input::DepthImage;

/// Why no pose can be given for a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseGap {
    /// No state has arrived yet.
    Empty,
    /// The time is older than the history kept.
    TooOld,
    /// The time is later than the newest state by more than the lead allowed.
    TooNew,
    /// The two states around the time are too far apart to interpolate between.
    Gap,
}

impl std::fmt::Display for PoseGap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Empty => "no vehicle state yet",
            Self::TooOld => "older than the vehicle states kept",
            Self::TooNew => "later than the newest vehicle state allows",
            Self::Gap => "between two vehicle states too far apart",
        })
    }
}

#[derive(Debug, Clone, Copy)]
struct PoseSample {
    t_ns: u64,
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    q: UnitQuaternion<f64>,
}

/// The drone's recent poses (body FLU to ENU), by time, to place a sensor's frame at its
/// capture time: interpolated between the two states around it (linear in position, spherical
/// in attitude), or carried forward from the newest by its velocity for at most `max_lead_ns`.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    samples: VecDeque<PoseSample>,
    /// [ns] states older than this behind the newest are forgotten.
    pub keep_ns: u64,
    /// [ns] how far past the newest state a time may be.
    pub max_lead_ns: u64,
    /// [ns] the largest gap between two states that is interpolated across.
    pub max_gap_ns: u64,
}

impl Default for PoseHistory {
    fn default() -> Self {
        Self {
            samples: VecDeque::new(),
            keep_ns: 2_000_000_000,
            max_lead_ns: 100_000_000,
            max_gap_ns: 250_000_000,
        }
    }
}

impl PoseHistory {
    /// Adds the state at `t_ns`; a state not newer than the last one is ignored.
    pub fn push(
        &mut self,
        t_ns: u64,
        pos_enu_m: [f64; 3],
        vel_enu_m_s: [f64; 3],
        q_wxyz: [f64; 4],
    ) {
        if self.samples.back().is_some_and(|s| s.t_ns >= t_ns) {
            return;
        }
        let [w, x, y, z] = q_wxyz;
        self.samples.push_back(PoseSample {
            t_ns,
            pos: Vector3::from(pos_enu_m),
            vel: Vector3::from(vel_enu_m_s),
            q: UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        });
        while self
            .samples
            .front()
            .is_some_and(|s| s.t_ns + self.keep_ns < t_ns)
        {
            self.samples.pop_front();
        }
    }

    /// The body's pose (FLU to ENU) at `t_ns`.
    pub fn at(&self, t_ns: u64) -> Result<Isometry3<f64>, PoseGap> {
        let (Some(first), Some(last)) = (self.samples.front(), self.samples.back()) else {
            return Err(PoseGap::Empty);
        };
        if t_ns < first.t_ns {
            return Err(PoseGap::TooOld);
        }
        if t_ns >= last.t_ns {
            let lead = t_ns - last.t_ns;
            if lead > self.max_lead_ns {
                return Err(PoseGap::TooNew);
            }
            let pos = last.pos + last.vel * (lead as f64 * 1e-9);
            return Ok(Isometry3::from_parts(Translation3::from(pos), last.q));
        }
        // The first state after t (there is one: t < last).
        let i = self.samples.partition_point(|s| s.t_ns <= t_ns);
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        if b.t_ns - a.t_ns > self.max_gap_ns {
            return Err(PoseGap::Gap);
        }
        let s = (t_ns - a.t_ns) as f64 / (b.t_ns - a.t_ns) as f64;
        let pos = a.pos.lerp(&b.pos, s);
        let q = a.q.try_slerp(&b.q, s, 1e-9).unwrap_or(b.q);
        Ok(Isometry3::from_parts(Translation3::from(pos), q))
    }
}

/// The sensor's optical frame in the body frame, from its header.
pub fn sensor_in_body(h: &DepthFrameHeader) -> Isometry3<f64> {
    let [w, x, y, z] = h.q_flu_optical;
    Isometry3::from_parts(
        Translation3::from(Vector3::from(h.mount_flu_m)),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

/// The frame's counts as metres of z-depth into `out` (0 where the sensor had no return or the
/// count is outside its range), as a [`DepthImage`] with the header's intrinsics.
pub fn depth_image<'a>(
    h: &DepthFrameHeader,
    bytes: &[u8],
    out: &'a mut Vec<f32>,
) -> Result<DepthImage<'a>, MapperError> {
    if DepthFormat::from_u32(h.depth_format) != Some(DepthFormat::Z16) {
        return Err(invalid("depth_frames.depth_format", "not Z16"));
    }
    let (w, rows) = (h.width as usize, h.height as usize);
    let stride = h.stride as usize;
    if stride < 2 * w || rows == 0 || bytes.len() < stride * (rows - 1) + 2 * w {
        return Err(invalid(
            "depth_frames.stride",
            format!(
                "{} bytes cannot hold {w}x{rows} at stride {stride}",
                bytes.len()
            ),
        ));
    }
    // The valid counts as an integer range, so each pixel is a compare and a multiply (the
    // same test as `DepthFrameHeader::depth_m`, checked against it in the tests).
    let (lo, hi) = valid_counts(h);
    let unit = h.depth_unit_m;
    out.clear();
    out.reserve(w * rows);
    for r in 0..rows {
        let row = &bytes[r * stride..r * stride + 2 * w];
        out.extend(row.chunks_exact(2).map(|c| {
            let n = u16::from_le_bytes([c[0], c[1]]) as u32;
            if n >= lo && n <= hi {
                (n as f64 * unit) as f32
            } else {
                0.0
            }
        }));
    }
    Ok(DepthImage {
        width: w,
        height: rows,
        fx: h.fx,
        fy: h.fy,
        cx: h.cx,
        cy: h.cy,
        depth_m: out,
    })
}

/// The smallest and largest counts that [`DepthFrameHeader::depth_m`] takes as returns.
fn valid_counts(h: &DepthFrameHeader) -> (u32, u32) {
    let ok = |n: u32| h.depth_m(n as u16).is_some();
    let guess = |m: f32| (m as f64 / h.depth_unit_m).round().clamp(1.0, 65535.0) as u32;
    // The rounded guesses, moved to the exact edge of what `depth_m` accepts.
    let mut lo = guess(h.min_range_m);
    while lo > 1 && ok(lo - 1) {
        lo -= 1;
    }
    while lo <= 65535 && !ok(lo) {
        lo += 1;
    }
    let mut hi = guess(h.max_range_m).max(lo);
    while hi < 65535 && ok(hi + 1) {
        hi += 1;
    }
    while hi >= lo && !ok(hi) {
        hi -= 1;
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw_q(yaw: f64) -> [f64; 4] {
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        [q.w, q.i, q.j, q.k]
    }

    #[test]
    fn a_pose_between_two_states_is_interpolated_in_position_and_attitude() {
        let mut h = PoseHistory::default();
        h.push(1_000_000_000, [0.0, 0.0, 5.0], [0.0; 3], yaw_q(0.0));
        h.push(1_100_000_000, [1.0, 0.0, 5.0], [0.0; 3], yaw_q(0.2));
        let p = h.at(1_025_000_000).unwrap();
        assert!((p.translation.vector - Vector3::new(0.25, 0.0, 5.0)).norm() < 1e-12);
        assert!((p.rotation.angle() - 0.05).abs() < 1e-9);
    }

    #[test]
    fn a_frame_just_after_the_newest_state_is_carried_forward_by_the_velocity() {
        let mut h = PoseHistory::default();
        h.push(1_000_000_000, [0.0, 0.0, 5.0], [2.0, 0.0, 0.0], yaw_q(0.0));
        let p = h.at(1_050_000_000).unwrap();
        assert!((p.translation.x - 0.1).abs() < 1e-12);
        assert_eq!(h.at(1_200_000_000).unwrap_err(), PoseGap::TooNew);
        assert_eq!(h.at(999_000_000).unwrap_err(), PoseGap::TooOld);
    }

    #[test]
    fn no_pose_is_made_up_across_a_gap_in_the_states_or_before_any() {
        let mut h = PoseHistory::default();
        assert_eq!(h.at(5).unwrap_err(), PoseGap::Empty);
        h.push(1_000_000_000, [0.0; 3], [0.0; 3], yaw_q(0.0));
        h.push(2_000_000_000, [9.0, 0.0, 0.0], [0.0; 3], yaw_q(0.0));
        assert_eq!(h.at(1_500_000_000).unwrap_err(), PoseGap::Gap);
        // A state older than the newest (a replayed or reordered one) changes nothing.
        h.push(1_600_000_000, [4.0, 0.0, 0.0], [0.0; 3], yaw_q(0.0));
        assert_eq!(h.at(1_500_000_000).unwrap_err(), PoseGap::Gap);
    }

    #[test]
    fn old_states_are_forgotten() {
        let mut h = PoseHistory::default();
        for i in 0..500u64 {
            h.push(i * 20_000_000, [i as f64, 0.0, 0.0], [0.0; 3], yaw_q(0.0));
        }
        assert!(h.samples.len() <= 101, "{}", h.samples.len());
        assert_eq!(h.at(1_000_000).unwrap_err(), PoseGap::TooOld);
    }

    fn header(w: u32, h: u32) -> DepthFrameHeader {
        DepthFrameHeader {
            width: w,
            height: h,
            stride: 2 * w,
            depth_format: DepthFormat::Z16 as u32,
            fx: 100.0,
            fy: 100.0,
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0,
            depth_unit_m: 0.001,
            min_range_m: 0.3,
            max_range_m: 8.0,
            q_flu_optical: [1.0, 0.0, 0.0, 0.0],
            ..DepthFrameHeader::default()
        }
    }

    #[test]
    fn the_fast_conversion_takes_exactly_the_counts_the_header_takes() {
        for (unit, lo, hi) in [(0.001, 0.3, 8.0), (0.0002, 0.2, 10.0), (0.01, 0.0, 1000.0)] {
            let h = DepthFrameHeader {
                depth_unit_m: unit,
                min_range_m: lo,
                max_range_m: hi,
                ..header(1, 1)
            };
            let bytes: Vec<u8> = (0..=u16::MAX).flat_map(|v| v.to_le_bytes()).collect();
            let h = DepthFrameHeader {
                width: 65536,
                stride: 2 * 65536,
                ..h
            };
            let mut out = Vec::new();
            let img = depth_image(&h, &bytes, &mut out).unwrap();
            for (n, d) in img.depth_m.iter().enumerate() {
                assert_eq!(
                    *d,
                    h.depth_m(n as u16).unwrap_or(0.0),
                    "count {n}, unit {unit}"
                );
            }
        }
    }

    #[test]
    fn counts_become_metres_and_out_of_range_counts_no_return() {
        let h = header(3, 1);
        let bytes: Vec<u8> = [2500u16, 100, 9000]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut out = Vec::new();
        let img = depth_image(&h, &bytes, &mut out).unwrap();
        assert_eq!(img.depth_m, &[2.5, 0.0, 0.0]);
        // A slice shorter than the header says is refused, not read past.
        let e = depth_image(&header(4, 1), &bytes, &mut out).unwrap_err();
        assert!(e.to_string().contains("depth_frames.stride"), "{e}");
    }
}
