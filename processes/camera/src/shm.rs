//! Writing an image into loaned shared memory: OpenCV resizes (and converts) directly into a
//! `Mat` header laid over the loaned bytes, so the frame's pixels are written exactly once, where
//! every consumer will read them.

use opencv::core::{Mat, Size, CV_8UC1, CV_8UC3};
use opencv::imgproc;
use opencv::prelude::*;
use shared_types::PixelFormat;

/// The size and format of frames on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameGeometry {
    pub width: u32,
    pub height: u32,
    pub format: PixelFormat,
}

impl FrameGeometry {
    pub fn stride(&self) -> usize {
        self.width as usize * self.format.bytes_per_pixel()
    }
    pub fn bytes(&self) -> usize {
        self.stride() * self.height as usize
    }
}

/// Resizes (and converts) the BGR image `src` into `dst`, the loaned pixel bytes of one frame.
///
/// Fails rather than publish pixels that are not in `dst`: if OpenCV ever allocated a new buffer
/// for the output, the check on the data pointer catches it.
pub fn write_into(src: &Mat, geometry: FrameGeometry, dst: &mut [u8]) -> opencv::Result<()> {
    let bytes = geometry.bytes();
    if dst.len() < bytes {
        return Err(opencv::Error::new(
            opencv::core::StsBadSize,
            format!(
                "loaned slice of {} bytes is smaller than a {bytes}-byte frame",
                dst.len()
            ),
        ));
    }
    let size = Size::new(geometry.width as i32, geometry.height as i32);
    let typ = match geometry.format {
        PixelFormat::Bgr8 => CV_8UC3,
        PixelFormat::Mono8 => CV_8UC1,
    };
    let ptr = dst.as_mut_ptr();
    // SAFETY: `dst` holds at least stride*height bytes and outlives `out`, which is dropped at
    // the end of this function; OpenCV writes only within rows*step bytes.
    let mut out = unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            size.height,
            size.width,
            typ,
            ptr.cast(),
            geometry.stride(),
        )?
    };
    let interpolation = if src.cols() > size.width {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_LINEAR
    };
    match geometry.format {
        PixelFormat::Bgr8 if src.size()? == size => src.copy_to(&mut out)?,
        PixelFormat::Bgr8 => imgproc::resize(src, &mut out, size, 0.0, 0.0, interpolation)?,
        PixelFormat::Mono8 => {
            let mut resized = Mat::default();
            imgproc::resize(src, &mut resized, size, 0.0, 0.0, interpolation)?;
            imgproc::cvt_color_def(&resized, &mut out, imgproc::COLOR_BGR2GRAY)?;
        }
    }
    if out.data() != ptr.cast_const() {
        return Err(opencv::Error::new(
            opencv::core::StsError,
            "OpenCV reallocated the output instead of writing into shared memory".to_string(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC3};

    #[test]
    fn resize_writes_into_the_given_bytes() {
        let src =
            Mat::new_rows_cols_with_default(576, 768, CV_8UC3, Scalar::new(10.0, 20.0, 30.0, 0.0))
                .unwrap();
        let g = FrameGeometry {
            width: 640,
            height: 480,
            format: PixelFormat::Bgr8,
        };
        let mut buf = vec![0u8; g.bytes()];
        write_into(&src, g, &mut buf).unwrap();
        assert_eq!(&buf[..3], &[10, 20, 30]);
        assert_eq!(&buf[buf.len() - 3..], &[10, 20, 30]);
    }

    #[test]
    fn mono_frames_are_grey() {
        let src = Mat::new_rows_cols_with_default(
            100,
            100,
            CV_8UC3,
            Scalar::new(255.0, 255.0, 255.0, 0.0),
        )
        .unwrap();
        let g = FrameGeometry {
            width: 50,
            height: 40,
            format: PixelFormat::Mono8,
        };
        let mut buf = vec![0u8; g.bytes()];
        write_into(&src, g, &mut buf).unwrap();
        assert!(buf.iter().all(|&b| b == 255));
    }

    #[test]
    fn too_small_slice_is_an_error() {
        let src = Mat::new_rows_cols_with_default(10, 10, CV_8UC3, Scalar::all(0.0)).unwrap();
        let g = FrameGeometry {
            width: 640,
            height: 480,
            format: PixelFormat::Bgr8,
        };
        let mut buf = vec![0u8; 100];
        assert!(write_into(&src, g, &mut buf).is_err());
    }
}
