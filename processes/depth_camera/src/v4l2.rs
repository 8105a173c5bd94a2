//! A V4L2 depth node through the `v4l` crate's memory-mapped stream: a RealSense (its depth
//! node streams `Z16 `) or any UVC depth or 16-bit camera (`Y16 `). OpenCV's V4L2 back end is not
//! used: it converts to 8-bit colour or misreads 16-bit formats. Frames are stamped when the
//! driver hands them over; a frame that does not come within a second is an error for that
//! frame (counted), not a hang.

use crate::{DepthImage, DepthSource, SourceError};
use shared_types::monotonic_ns;
use std::mem::ManuallyDrop;
use std::path::Path;
use std::time::Duration;
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::{CaptureStream, Stream as _};
use v4l::video::Capture;
use v4l::{Device, FourCC};

pub struct V4l2Source {
    name: String,
    // The stream holds its own handle on the device; the device is kept so it closes last.
    // Dropped by hand: the `v4l` crate's drop panics when the driver refuses to stop.
    stream: ManuallyDrop<Stream<'static>>,
    _device: Device,
    width: u32,
    height: u32,
    stride: usize,
    index: u64,
}

impl V4l2Source {
    /// Opens `device` and asks for `fourcc` at `width` x `height` (and `fps`); refuses a device
    /// that picks another format or size, listing what it offers.
    pub fn open(
        device: &Path,
        fourcc: &str,
        width: u32,
        height: u32,
        fps: Option<u32>,
    ) -> Result<Self, SourceError> {
        let name = device.display().to_string();
        let open_err = |reason: String| SourceError::Open {
            source_name: name.clone(),
            reason,
        };
        if !device.exists() {
            return Err(open_err(
                "no such device (is the depth camera plugged in? `v4l2-ctl --list-devices` \
                 lists its nodes; a RealSense's depth node offers Z16)"
                    .into(),
            ));
        }
        let dev = Device::with_path(device).map_err(|e| open_err(e.to_string()))?;
        let code: [u8; 4] = fourcc
            .as_bytes()
            .try_into()
            .map_err(|_| open_err(format!("fourcc '{fourcc}' is not four bytes")))?;
        let mut want = dev.format().map_err(|e| open_err(format!("format: {e}")))?;
        want.width = width;
        want.height = height;
        want.fourcc = FourCC::new(&code);
        let got = dev
            .set_format(&want)
            .map_err(|e| open_err(format!("set format: {e}")))?;
        if got.fourcc != want.fourcc || got.width != width || got.height != height {
            let offered: Vec<String> = dev
                .enum_formats()
                .map(|v| v.iter().map(|f| format!("{}", f.fourcc)).collect())
                .unwrap_or_default();
            return Err(open_err(format!(
                "asked for {fourcc} {width}x{height}, the driver gave {} {}x{} (it offers: {})",
                got.fourcc,
                got.width,
                got.height,
                offered.join(", ")
            )));
        }
        if let Some(fps) = fps {
            let p = v4l::video::capture::Parameters::with_fps(fps);
            if let Err(e) = dev.set_params(&p) {
                tracing::warn!(device = %name, "cannot set {fps} Hz: {e}");
            }
        }
        let mut stream = Stream::with_buffers(&dev, Type::VideoCapture, 4)
            .map_err(|e| open_err(format!("cannot map buffers: {e}")))?;
        stream.set_timeout(Duration::from_secs(1));
        tracing::info!(device = %name, %fourcc, width, height, stride = got.stride, "V4L2 depth stream");
        Ok(Self {
            name,
            stream: ManuallyDrop::new(stream),
            _device: dev,
            width,
            height,
            stride: got.stride.max(width * 2) as usize,
            index: 0,
        })
    }
}

impl DepthSource for V4l2Source {
    fn name(&self) -> &str {
        &self.name
    }

    fn due(&mut self, _now_ns: u64) -> bool {
        true
    }

    fn capture(&mut self) -> Result<DepthImage<'_>, SourceError> {
        let (buf, meta) = self.stream.next().map_err(|e| SourceError::Frame {
            source_name: self.name.clone(),
            reason: e.to_string(),
        })?;
        let t_capture_ns = monotonic_ns();
        let used = (meta.bytesused as usize).min(buf.len());
        let index = self.index;
        self.index += 1;
        Ok(DepthImage {
            width: self.width,
            height: self.height,
            stride: self.stride,
            bytes: &buf[..used],
            t_capture_ns,
            source_index: index,
        })
    }
}

impl Drop for V4l2Source {
    fn drop(&mut self) {
        match self.stream.stop() {
            // SAFETY: dropped once, here, and never used again.
            Ok(()) => unsafe { ManuallyDrop::drop(&mut self.stream) },
            // Its buffers stay mapped until the process exits: better than a panic on the way
            // out, which would lose the process's latency histograms.
            Err(e) => tracing::warn!(device = %self.name, "cannot stop the stream: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_depth_device_is_named_at_start_up() {
        let e = V4l2Source::open(Path::new("/dev/video97"), "Z16 ", 640, 480, Some(30))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("/dev/video97") && e.contains("no such device"),
            "{e}"
        );
    }

    #[test]
    fn a_file_that_is_not_a_video_device_is_refused_not_crashed_on() {
        let f = tempfile::NamedTempFile::new().unwrap();
        let e = V4l2Source::open(f.path(), "Z16 ", 640, 480, None)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(&f.path().display().to_string()), "{e}");
    }
}
