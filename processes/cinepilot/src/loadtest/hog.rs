//! The load of a load test: one worker thread per loaded core, at normal priority and pinned to
//! its core, that multiplies through a buffer of its own (hundreds of MB, far beyond any cache)
//! in a loop. So every loaded core is 100 % busy with work the kernel cannot tell from a real
//! process's, and the memory bus and the shared cache are kept full, which is what slows a
//! real-time stage that never loses its core (its frames and histograms get evicted). Written
//! here rather than requiring stress-ng on the drone's computer.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Running workers; [`Hog::stop`] ends them.
pub struct Hog {
    stop: Arc<AtomicBool>,
    passes: Arc<AtomicU64>,
    workers: Vec<JoinHandle<()>>,
}

impl Hog {
    /// Starts `cores` workers, worker `i` on CPU `i mod machine_cores`, each with a buffer of
    /// `buffer_mb` MiB; returns once every buffer is allocated and touched.
    pub fn start(cores: usize, buffer_mb: usize, machine_cores: usize) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let passes = Arc::new(AtomicU64::new(0));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let workers = (0..cores)
            .map(|i| {
                let (stop, passes, ready) = (stop.clone(), passes.clone(), ready_tx.clone());
                let cpu = i % machine_cores.max(1);
                std::thread::Builder::new()
                    .name(format!("hog-{i}"))
                    .spawn(move || work(cpu, buffer_mb, &stop, &passes, ready))
                    .expect("spawn a hog thread")
            })
            .collect();
        for _ in 0..cores {
            let _ = ready_rx.recv();
        }
        Self {
            stop,
            passes,
            workers,
        }
    }

    /// Stops and joins the workers; returns how many times they went through their buffers.
    pub fn stop(self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        for w in self.workers {
            let _ = w.join();
        }
        self.passes.load(Ordering::Relaxed)
    }
}

fn work(
    cpu: usize,
    buffer_mb: usize,
    stop: &AtomicBool,
    passes: &AtomicU64,
    ready: std::sync::mpsc::Sender<()>,
) {
    let pin = rt_config::Rt {
        cpus: vec![cpu],
        ..rt_config::Rt::default()
    };
    // A refused pin only means the kernel spreads the workers itself.
    let _ = rt_config::apply_rt(&pin, false);
    let words = (buffer_mb.max(1) << 20) / std::mem::size_of::<u64>();
    // Filled, so every page is really backed before the loaded run starts.
    let mut buffer: Vec<u64> = (0..words as u64).collect();
    let _ = ready.send(());
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15 ^ cpu as u64;
    // Checked once per 1 MiB: a stop request is seen within a millisecond or so.
    const CHUNK_WORDS: usize = (1 << 20) / std::mem::size_of::<u64>();
    while !stop.load(Ordering::Relaxed) {
        for chunk in buffer.chunks_mut(CHUNK_WORDS) {
            for w in chunk.iter_mut() {
                // A read, a multiply-add and a write per word: the core and the memory bus busy.
                x = x
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(*w | 1);
                *w = x.rotate_left(17);
            }
            if stop.load(Ordering::Relaxed) {
                break;
            }
        }
        std::hint::black_box(&buffer);
        passes.fetch_add(1, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn workers_run_and_stop_when_asked() {
        let hog = Hog::start(1, 1, 1);
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!(
            hog.stop() > 0,
            "a 1 MiB buffer is gone through many times in 50 ms"
        );
    }
}
