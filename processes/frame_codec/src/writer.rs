//! The writing end of the frame codec, for the camera: OpenCV resizes (and converts) each image
//! directly into a `Mat` header laid over a loaned slice of shared memory, so the frame's pixels
//! are written exactly once, where every consumer will read them.

use crate::{mat_over, FrameError};
use harness::{Bus, BusError, FramePublisher};
use opencv::core::{Mat, Size};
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

/// Publishes images as frames of one geometry.
pub struct FrameWriter {
    publisher: FramePublisher,
    geometry: FrameGeometry,
}

impl FrameWriter {
    /// A frame publisher on `bus` whose slices are sized for `geometry`.
    pub fn open(bus: &Bus, geometry: FrameGeometry) -> Result<Self, BusError> {
        Ok(Self {
            publisher: bus.frame_publisher(geometry.bytes())?,
            geometry,
        })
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
        write_into(image, g, loan.pixels_mut())?;
        Ok(loan.send(g.header(t_capture_ns, source_index))?)
    }
}

/// Resizes (and converts) the 8-bit BGR or grey image `src` into `dst`, the pixel bytes of one
/// frame of `geometry`.
///
/// Fails rather than leave pixels outside `dst`: if OpenCV ever allocated a new buffer for the
/// output (a source of another depth makes it), the check on the data pointer catches it.
pub fn write_into(src: &Mat, geometry: FrameGeometry, dst: &mut [u8]) -> Result<(), FrameError> {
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
    let interpolation = if src.cols() > size.width {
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
        None if src.size()? == size => src.copy_to(&mut out)?,
        None => imgproc::resize(src, &mut out, size, 0.0, 0.0, interpolation)?,
        Some(code) if src.size()? == size => imgproc::cvt_color_def(src, &mut out, code)?,
        Some(code) => {
            let mut resized = Mat::default();
            imgproc::resize(src, &mut resized, size, 0.0, 0.0, interpolation)?;
            imgproc::cvt_color_def(&resized, &mut out, code)?;
        }
    }
    if out.data() != ptr.cast_const() {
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
}
