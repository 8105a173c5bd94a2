//! The writing end of the frame codec, for the camera: OpenCV resizes (and converts) each image
//! directly into a `Mat` header laid over a loaned slice of shared memory, so the frame's pixels
//! are written exactly once, where every consumer will read them.

use crate::{mat_over, FrameError};
use harness::{Bus, BusError, FramePublisher};
use opencv::core::{Mat, Rect, Scalar, Size};
use opencv::imgproc;
use opencv::prelude::*;
use shared_types::{FrameHeader, PixelFormat, Stamp};

/// The size and format of frames on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameGeometry {
    pub width: u32,
    pub height: u32,
    pub format: PixelFormat,
}

impl FrameGeometry {
    /// [bytes] from one row to the next (rows are not padded).
    pub fn stride(&self) -> usize {
        self.width as usize * self.format.bytes_per_pixel()
    }
    /// [bytes] of pixels in one frame.
    pub fn bytes(&self) -> usize {
        self.stride() * self.height as usize
    }
    /// The header of a frame of this geometry captured at `t_capture_ns` [ns, CLOCK_MONOTONIC],
    /// the `source_index`-th of its source (the bus sets the sequence and publish time).
    pub fn header(&self, t_capture_ns: u64, source_index: u64) -> FrameHeader {
        FrameHeader {
            stamp: Stamp {
                t_origin_ns: t_capture_ns,
                ..Stamp::default()
            },
            width: self.width,
            height: self.height,
            stride: self.stride() as u32,
            pixel_format: self.format as u32,
            source_index,
        }
    }
}

/// How an image of another aspect ratio fills the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fit {
    /// All of the image, scaled to fit, centred, black bars where it does not reach (16:9
    /// footage in a 4:3 frame keeps its people's proportions, which the detector relies on).
    #[default]
    Letterbox,
    /// The centre of the image, scaled to fill the frame; the rest is cut off.
    Crop,
    /// Scaled to the frame in each direction: distorts unless the aspect ratios agree.
    Stretch,
}

impl Fit {
    /// Where the image goes: the part of `src` (w, h) used and the rectangle of the frame
    /// (width, height) it is scaled into.
    pub fn rects(self, src: Size, frame: Size) -> (Rect, Rect) {
        let full = |s: Size| Rect::new(0, 0, s.width, s.height);
        let (sw, sh) = (src.width as f64, src.height as f64);
        let (fw, fh) = (frame.width as f64, frame.height as f64);
        if src.width <= 0 || src.height <= 0 || (sw * fh - sh * fw).abs() < 0.5 * sh.max(fh) {
            // Same aspect ratio (to within half a pixel): nothing to fit.
            return (full(src), full(frame));
        }
        match self {
            Fit::Stretch => (full(src), full(frame)),
            Fit::Letterbox => {
                let s = (fw / sw).min(fh / sh);
                let (w, h) = (
                    ((sw * s).round() as i32).clamp(1, frame.width),
                    ((sh * s).round() as i32).clamp(1, frame.height),
                );
                let r = Rect::new((frame.width - w) / 2, (frame.height - h) / 2, w, h);
                (full(src), r)
            }
            Fit::Crop => {
                let s = (fw / sw).max(fh / sh);
                let (w, h) = (
                    ((fw / s).round() as i32).clamp(1, src.width),
                    ((fh / s).round() as i32).clamp(1, src.height),
                );
                let r = Rect::new((src.width - w) / 2, (src.height - h) / 2, w, h);
                (r, full(frame))
            }
        }
    }
}

/// Publishes images as frames of one geometry.
pub struct FrameWriter {
    publisher: FramePublisher,
    geometry: FrameGeometry,
    fit: Fit,
}

impl FrameWriter {
    /// A frame publisher on `bus` whose slices are sized for `geometry`.
    pub fn open(bus: &Bus, geometry: FrameGeometry) -> Result<Self, BusError> {
        Ok(Self {
            publisher: bus.frame_publisher(geometry.bytes())?,
            geometry,
            fit: Fit::default(),
        })
    }

    /// How images of another aspect ratio fill the frame (default: letterbox).
    pub fn with_fit(mut self, fit: Fit) -> Self {
        self.fit = fit;
        self
    }

    /// Writes `image` (8-bit BGR or grey, any size) into a loan at the writer's geometry and
    /// publishes it, stamped with its capture time [ns, CLOCK_MONOTONIC] and its index in its
    /// source; returns the frame's sequence number.
    pub fn send(
        &self,
        image: &Mat,
        t_capture_ns: u64,
        source_index: u64,
    ) -> Result<u64, FrameError> {
        let g = self.geometry;
        let mut loan = self.publisher.loan(g.bytes())?;
        write_fitted(image, g, self.fit, loan.pixels_mut())?;
        Ok(loan.send(g.header(t_capture_ns, source_index))?)
    }
}

/// Resizes (and converts) the 8-bit BGR or grey image `src` into `dst`, the pixel bytes of one
/// frame of `geometry`, stretched to it.
pub fn write_into(src: &Mat, geometry: FrameGeometry, dst: &mut [u8]) -> Result<(), FrameError> {
    write_fitted(src, geometry, Fit::Stretch, dst)
}

/// As [`write_into`], fitted as `fit` says when the aspect ratios differ (letterbox bars are
/// black).
///
/// Fails rather than leave pixels outside `dst`: if OpenCV ever allocated a new buffer for the
/// output (a source of another depth makes it), the check on the data pointer catches it.
pub fn write_fitted(
    src: &Mat,
    geometry: FrameGeometry,
    fit: Fit,
    dst: &mut [u8],
) -> Result<(), FrameError> {
    let needed = geometry.bytes();
    if dst.len() < needed {
        return Err(FrameError::LoanTooSmall {
            len: dst.len(),
            needed,
        });
    }
    let size = Size::new(geometry.width as i32, geometry.height as i32);
    let ptr = dst.as_mut_ptr();
    // SAFETY: `dst` holds at least stride*height bytes, is borrowed mutably (so nobody else
    // reads or writes it) for this whole function and outlives `out`, which is dropped at its
    // end; OpenCV writes only within rows*step bytes of it.
    let mut out = unsafe {
        mat_over(
            ptr,
            geometry.width,
            geometry.height,
            geometry.stride(),
            geometry.format,
        )?
    };
    let (from, to) = fit.rects(src.size()?, size);
    let src = &Mat::roi(src, from)?;
    if to != Rect::new(0, 0, size.width, size.height) {
        out.set_to_def(&Scalar::all(0.0))?;
    }
    let mut out_roi = Mat::roi_mut(&mut out, to)?;
    let roi_ptr = out_roi.data();
    let (out, size) = (&mut out_roi, to.size());
    // Area averaging only where bilinear would alias (shrinking by 2 or more): below that it
    // looks the same and costs 4 ms a VGA frame on one core against 0.3 ms, all of it between
    // the capture stamp and the tracker.
    let interpolation = if src.cols() >= 2 * size.width {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_LINEAR
    };
    let conversion = match (src.channels(), geometry.format) {
        (3, PixelFormat::Mono8) => Some(imgproc::COLOR_BGR2GRAY),
        (1, PixelFormat::Bgr8) => Some(imgproc::COLOR_GRAY2BGR),
        _ => None,
    };
    match conversion {
        None if src.size()? == size => src.copy_to(out)?,
        None => imgproc::resize(src, out, size, 0.0, 0.0, interpolation)?,
        Some(code) if src.size()? == size => imgproc::cvt_color_def(src, out, code)?,
        Some(code) => {
            let mut resized = Mat::default();
            imgproc::resize(src, &mut resized, size, 0.0, 0.0, interpolation)?;
            imgproc::cvt_color_def(&resized, out, code)?;
        }
    }
    if out.data() != roi_ptr {
        return Err(FrameError::NotInPlace);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FrameView;
    use opencv::core::{Scalar, CV_8UC1, CV_8UC3};

    /// An image whose every pixel differs from its neighbours, so a shifted or transposed copy
    /// would not pass for the original.
    fn gradient(rows: i32, cols: i32, typ: i32) -> Mat {
        let mut m = Mat::new_rows_cols_with_default(rows, cols, typ, Scalar::all(0.0)).unwrap();
        for (i, b) in m.data_bytes_mut().unwrap().iter_mut().enumerate() {
            *b = (i * 7 % 251) as u8;
        }
        m
    }

    fn uniform(rows: i32, cols: i32, typ: i32, value: Scalar) -> Mat {
        Mat::new_rows_cols_with_default(rows, cols, typ, value).unwrap()
    }

    /// The bytes of a frame of `width` x `height` `format` written from `src`.
    fn written(
        src: &Mat,
        width: u32,
        height: u32,
        format: PixelFormat,
    ) -> Result<Vec<u8>, FrameError> {
        let g = FrameGeometry {
            width,
            height,
            format,
        };
        let mut buf = vec![0u8; g.bytes()];
        write_into(src, g, &mut buf)?;
        Ok(buf)
    }

    /// `src` written into a frame of its own size and read back through a view.
    fn round_trip(src: &Mat, format: PixelFormat) -> Vec<u8> {
        let (width, height) = (src.cols() as u32, src.rows() as u32);
        let buf = written(src, width, height, format).unwrap();
        let g = FrameGeometry {
            width,
            height,
            format,
        };
        let view = FrameView::from_slice(&g.header(0, 0), &buf).unwrap();
        assert_eq!((view.cols(), view.rows()), (src.cols(), src.rows()));
        view.data_bytes().unwrap().to_vec()
    }

    #[test]
    fn bgr8_and_mono8_images_written_then_read_back_are_pixel_identical() {
        for (typ, format) in [(CV_8UC3, PixelFormat::Bgr8), (CV_8UC1, PixelFormat::Mono8)] {
            let src = gradient(48, 64, typ);
            assert_eq!(
                round_trip(&src, format),
                src.data_bytes().unwrap(),
                "{format:?}"
            );
        }
    }

    #[test]
    fn a_bgr_image_in_a_mono8_frame_reads_back_as_its_grey_conversion() {
        let src = gradient(48, 64, CV_8UC3);
        let mut grey = Mat::default();
        imgproc::cvt_color_def(&src, &mut grey, imgproc::COLOR_BGR2GRAY).unwrap();
        assert_eq!(
            round_trip(&src, PixelFormat::Mono8),
            grey.data_bytes().unwrap()
        );
    }

    #[test]
    fn resize_writes_into_the_given_bytes() {
        let src = uniform(576, 768, CV_8UC3, Scalar::new(10.0, 20.0, 30.0, 0.0));
        let buf = written(&src, 640, 480, PixelFormat::Bgr8).unwrap();
        assert_eq!(&buf[..3], &[10, 20, 30]);
        assert_eq!(&buf[buf.len() - 3..], &[10, 20, 30]);
    }

    #[test]
    fn mono_frames_are_grey() {
        let src = uniform(100, 100, CV_8UC3, Scalar::new(255.0, 255.0, 255.0, 0.0));
        let buf = written(&src, 50, 40, PixelFormat::Mono8).unwrap();
        assert!(buf.iter().all(|&b| b == 255));
    }

    #[test]
    fn too_small_slice_is_an_error() {
        let src = uniform(10, 10, CV_8UC3, Scalar::all(0.0));
        let g = FrameGeometry {
            width: 640,
            height: 480,
            format: PixelFormat::Bgr8,
        };
        let mut buf = vec![0u8; 100];
        assert!(matches!(
            write_into(&src, g, &mut buf),
            Err(FrameError::LoanTooSmall { len: 100, .. })
        ));
    }

    #[test]
    fn an_image_of_another_depth_is_not_published_from_a_private_buffer() {
        let src = uniform(10, 10, opencv::core::CV_16UC3, Scalar::all(0.0));
        assert!(matches!(
            written(&src, 10, 10, PixelFormat::Bgr8),
            Err(FrameError::NotInPlace)
        ));
    }

    /// A 16:9 grey image with a white 30x30 square in its middle, written into a frame of
    /// `w`x`h` as `fit` says; returns the frame's mono pixels.
    fn square_in(w: u32, h: u32, fit: Fit) -> Vec<u8> {
        let mut src =
            Mat::new_rows_cols_with_default(90, 160, CV_8UC1, Scalar::all(100.0)).unwrap();
        Mat::roi_mut(&mut src, Rect::new(65, 30, 30, 30))
            .unwrap()
            .set_to_def(&Scalar::all(255.0))
            .unwrap();
        let g = FrameGeometry {
            width: w,
            height: h,
            format: PixelFormat::Mono8,
        };
        let mut buf = vec![7u8; g.bytes()];
        write_fitted(&src, g, fit, &mut buf).unwrap();
        buf
    }

    /// (width, height) of the white square in a frame `w` wide.
    fn square_size(px: &[u8], w: usize) -> (usize, usize) {
        let white: Vec<(usize, usize)> = px
            .iter()
            .enumerate()
            .filter(|(_, v)| **v > 200)
            .map(|(i, _)| (i % w, i / w))
            .collect();
        let span = |f: fn(&(usize, usize)) -> usize| {
            white.iter().map(f).max().unwrap() - white.iter().map(f).min().unwrap() + 1
        };
        (span(|p| p.0), span(|p| p.1))
    }

    #[test]
    fn wide_footage_is_letterboxed_into_a_4_3_frame_keeping_its_proportions() {
        let px = square_in(160, 120, Fit::Letterbox);
        // 160x90 at scale 1, centred: 15 black rows above and below.
        assert!(px[..160 * 15].iter().all(|&v| v == 0), "top bar");
        assert!(px[160 * 105..].iter().all(|&v| v == 0), "bottom bar");
        assert_eq!(px[160 * 15], 100, "the image starts under the bar");
        assert_eq!(square_size(&px, 160), (30, 30), "a square stays square");
        // Stretched, the same square becomes 30 wide and 40 tall.
        let (w, h) = square_size(&square_in(160, 120, Fit::Stretch), 160);
        assert!(h > w + 5, "{w}x{h}");
    }

    #[test]
    fn cropped_footage_fills_the_frame_keeping_its_proportions() {
        let px = square_in(80, 60, Fit::Crop);
        assert!(
            px.iter().all(|&v| v >= 90),
            "no bars, nothing left unwritten"
        );
        let (w, h) = square_size(&px, 80);
        assert!(w.abs_diff(h) <= 1 && (19..=21).contains(&w), "{w}x{h}");
    }
}
