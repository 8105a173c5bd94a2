//! The LiDAR on a thread of its own: a sweep costs about 0.5 ms in the default world but about
//! 2 ms over a height map and 17 ms through a room of cloud points (`benches/lidar.rs`), and the
//! physics loop must not wait for it. The loop hands the worker a pose; the worker casts into
//! the one scan buffer and hands it back; the loop publishes it (its publisher lives on the
//! loop's thread) and returns the buffer with the next pose. One sweep is in flight at a time:
//! while the worker is busy a due sweep waits, so a slow world lowers the rate, never the loop.

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use nalgebra::Vector3;
use shared_types::{Message, PointScan};
use world::WorldMap;

use super::{Lidar, ScanCounts};

/// A finished sweep.
pub struct Sweep {
    /// [ns] the time of the pose it was cast from, as the request gave it.
    pub t_ns: u64,
    pub scan: Box<PointScan>,
    pub counts: ScanCounts,
    /// [ns] the cast's compute time.
    pub cast_ns: u64,
    /// The sensor was inside an obstacle ([`Lidar::is_buried`]): nothing was cast, nothing
    /// is to be published.
    pub buried: bool,
}

struct Request {
    pos_enu_m: Vector3<f64>,
    yaw_rad: f64,
    t_ns: u64,
    scan: Box<PointScan>,
}

/// The worker thread and the scan buffer while it is not there.
pub struct LidarWorker {
    requests: Option<Sender<Request>>,
    sweeps: Receiver<Sweep>,
    spare: Option<Box<PointScan>>,
    thread: Option<JoinHandle<()>>,
}

impl LidarWorker {
    /// Starts the thread `sim-lidar` casting with `lidar` in `world`.
    pub fn spawn(mut lidar: Lidar, world: Arc<WorldMap>) -> std::io::Result<Self> {
        let (requests, inbox) = channel::<Request>();
        let (outbox, sweeps) = channel();
        let thread = std::thread::Builder::new()
            .name("sim-lidar".into())
            .spawn(move || {
                for mut r in inbox {
                    let t0 = std::time::Instant::now();
                    let buried = lidar.is_buried(&world, &r.pos_enu_m, r.yaw_rad);
                    let counts = match buried {
                        true => ScanCounts::default(),
                        false => lidar.scan_into(&world, &r.pos_enu_m, r.yaw_rad, &mut r.scan),
                    };
                    let sweep = Sweep {
                        t_ns: r.t_ns,
                        scan: r.scan,
                        counts,
                        cast_ns: t0.elapsed().as_nanos() as u64,
                        buried,
                    };
                    if outbox.send(sweep).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self {
            requests: Some(requests),
            sweeps,
            spare: Some(Box::new(PointScan::zeroed())),
            thread: Some(thread),
        })
    }

    /// Asks for a sweep from a drone at `pos_enu_m` heading `yaw_rad` at time `t_ns`; false
    /// (nothing asked) while the previous sweep is still being cast or not yet returned.
    pub fn request(&mut self, pos_enu_m: &Vector3<f64>, yaw_rad: f64, t_ns: u64) -> bool {
        let (Some(scan), Some(requests)) = (self.spare.take(), self.requests.as_ref()) else {
            return false;
        };
        let request = Request {
            pos_enu_m: *pos_enu_m,
            yaw_rad,
            t_ns,
            scan,
        };
        if let Err(e) = requests.send(request) {
            // The worker is gone (it panicked): keep the buffer, ask nothing more.
            self.spare = Some(e.0.scan);
            self.requests = None;
            return false;
        }
        true
    }

    /// The finished sweep, if there is one; give its buffer back with [`Self::give_back`].
    pub fn poll(&mut self) -> Option<Sweep> {
        self.sweeps.try_recv().ok()
    }

    /// Returns a published sweep's buffer for the next request.
    pub fn give_back(&mut self, scan: Box<PointScan>) {
        self.spare = Some(scan);
    }
}

impl Drop for LidarWorker {
    /// Ends the thread: no more requests; it finishes the sweep in hand and stops.
    fn drop(&mut self) {
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lidar::LidarConfig;

    #[test]
    fn the_worker_casts_the_sweep_the_loop_asked_for_one_at_a_time() {
        let config = LidarConfig::default();
        let world = Arc::new(WorldMap::default());
        let mut worker = LidarWorker::spawn(Lidar::new(&config), Arc::clone(&world)).unwrap();
        let pos = Vector3::new(1.0, 2.0, 5.1);
        assert!(worker.request(&pos, 0.4, 77));
        assert!(!worker.request(&pos, 0.4, 78), "one sweep in flight");
        let sweep = loop {
            if let Some(s) = worker.poll() {
                break s;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        };
        assert_eq!(sweep.t_ns, 77);
        assert!(!sweep.buried);
        let mut direct = Box::new(PointScan::zeroed());
        let counts = Lidar::new(&config).scan_into(&world, &pos, 0.4, &mut direct);
        assert_eq!((sweep.counts, &sweep.scan), (counts, &direct));
        assert!(!worker.request(&pos, 0.4, 79), "the buffer is not back yet");
        worker.give_back(sweep.scan);
        assert!(worker.request(&pos, 0.4, 80));
    }
}
