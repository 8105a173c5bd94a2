//! The frame codec: the one place where a camera image becomes a frame in shared memory and a
//! frame in shared memory becomes an OpenCV image again, without a copy of the pixels on the
//! way. The camera writes with [`FrameWriter`]; the detector and the tracker read with
//! [`FrameReader`], which validates each frame against its [`FrameHeader`], hands it over as a
//! [`FrameView`] (a `Mat` laid over the shared memory), times the work done on it and counts the
//! frames it had to drop.
//!
//! - [`view`]: a `Mat` over borrowed pixels, whose lifetime the borrow checker ties to them.
//! - [`reader`]: the latest frame from a subscriber, timed and counted into a latency series.
//! - [`writer`]: an image resized and converted straight into a loan, then published.

pub mod reader;
pub mod view;
pub mod writer;

pub use reader::FrameReader;
pub use view::FrameView;
pub use writer::{write_fitted, write_into, Fit, FrameGeometry, FrameWriter};

use opencv::core::{Mat, CV_8UC1, CV_8UC3};
use shared_types::{FrameHeader, Invalid, PixelFormat};

/// A frame that cannot be written or read as an image.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The header disagrees with itself or with the pixels that came with it.
    #[error("frame header: {0}")]
    Header(#[from] Invalid),
    /// The loaned slice cannot hold the frame.
    #[error("loaned slice of {len} bytes is smaller than a {needed}-byte frame")]
    LoanTooSmall { len: usize, needed: usize },
    /// OpenCV wrote the image into a buffer of its own instead of into shared memory (a source
    /// image of an unexpected type makes it reallocate the output).
    #[error("OpenCV reallocated the output instead of writing into shared memory")]
    NotInPlace,
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("{0}")]
    Bus(#[from] harness::BusError),
}

/// The OpenCV element type of one pixel of `format`.
fn cv_type(format: PixelFormat) -> i32 {
    match format {
        PixelFormat::Bgr8 => CV_8UC3,
        PixelFormat::Mono8 => CV_8UC1,
    }
}

/// The pixel format of a header that passed [`FrameHeader::validate`].
fn validated_format(header: &FrameHeader) -> PixelFormat {
    PixelFormat::from_u32(header.pixel_format).expect("FrameHeader::validate checked the format")
}

/// A `Mat` header of `height` rows of `width` pixels of `format`, `stride` bytes apart, laid
/// over the bytes at `data`; it neither copies nor owns them (OpenCV never frees user data).
///
/// # Safety
/// `data` must point to at least `stride * height` bytes, with `stride` at least a row of
/// pixels, that stay valid for as long as the returned `Mat` (or any header sharing its data)
/// is used; if the `Mat` is written through, they must be writable and not read meanwhile.
unsafe fn mat_over(
    data: *mut u8,
    width: u32,
    height: u32,
    stride: usize,
    format: PixelFormat,
) -> opencv::Result<Mat> {
    // SAFETY: the caller vouches for the bytes behind `data` (see the function's contract).
    unsafe {
        Mat::new_rows_cols_with_data_unsafe(
            height as i32,
            width as i32,
            cv_type(format),
            data.cast(),
            stride,
        )
    }
}
