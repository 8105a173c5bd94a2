//! A frame in shared memory seen as an OpenCV image, without copying its pixels.

use opencv::core::{Mat, CV_8UC1, CV_8UC3};
use shared_types::{FrameHeader, PixelFormat};

/// A frame that cannot be read as an image (the bus validates headers; this guards the rest).
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("frame header: {0}")]
    Header(String),
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Runs `f` on the pixels of a frame seen as a `Mat` (8-bit BGR or grey) that borrows them;
/// the `Mat` does not outlive the call.
pub fn with_frame_mat<R>(
    header: &FrameHeader,
    pixels: &[u8],
    f: impl FnOnce(&Mat) -> R,
) -> Result<R, FrameError> {
    header
        .validate(pixels.len())
        .map_err(|e| FrameError::Header(e.to_string()))?;
    let typ = match PixelFormat::from_u32(header.pixel_format) {
        Some(PixelFormat::Bgr8) => CV_8UC3,
        Some(PixelFormat::Mono8) => CV_8UC1,
        None => return Err(FrameError::Header("unknown pixel format".into())),
    };
    // SAFETY: `validate` checked that `pixels` holds stride*height bytes and that a row of
    // `width` pixels fits in `stride`; the Mat lives only during `f`, which gets it by shared
    // reference (OpenCV reads it, never writes or reallocates it).
    let mat = unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            header.height as i32,
            header.width as i32,
            typ,
            pixels.as_ptr() as *mut std::ffi::c_void,
            header.stride as usize,
        )?
    };
    Ok(f(&mat))
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;

    #[test]
    fn frame_pixels_are_read_in_place_and_bad_headers_refused() {
        let pixels = vec![7u8; 4 * 3 * 2];
        let header = FrameHeader {
            width: 4,
            height: 2,
            stride: 12,
            pixel_format: PixelFormat::Bgr8 as u32,
            ..FrameHeader::default()
        };
        let (size, data) =
            with_frame_mat(&header, &pixels, |m| ((m.cols(), m.rows()), m.data())).unwrap();
        assert_eq!(size, (4, 2));
        assert_eq!(data, pixels.as_ptr());
        let short = FrameHeader {
            height: 3,
            ..header
        };
        assert!(with_frame_mat(&short, &pixels, |_| ()).is_err());
    }
}
