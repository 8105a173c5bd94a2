//! A frame seen as an OpenCV `Mat` that borrows its pixels where they are (shared memory, or any
//! slice), checked against its header first. The view derefs to `&Mat` only, so every use of the
//! image is a borrow of the view, and the view itself holds the pixels (the bus sample) or a
//! borrow of them: the borrow checker, not a comment, keeps the `Mat` from outliving them.

use crate::{mat_over, validated_format, FrameError};
use harness::FrameSample;
use opencv::core::Mat;
use shared_types::FrameHeader;
use std::marker::PhantomData;
use std::ops::Deref;

/// A validated frame as a read-only `Mat` over its pixels (8-bit BGR or grey).
///
/// `'a` is the borrow of the pixels; a view that owns its bus sample is `FrameView<'static>`.
/// Build the view with [`FrameView::from_sample`] or [`FrameView::from_slice`]; read it through
/// `Deref` (`&*view` is the `&Mat`).
///
/// OpenCV functions that take the image as an input array read it during the call. A few
/// opencv-rust calls copy the `Mat` header, not the pixels, into a value with no lifetime
/// (`MatExpr` from `t()` or arithmetic); such a value must be evaluated before the view drops.
pub struct FrameView<'a> {
    /// Declared first, so it is dropped before the sample whose memory it points into.
    mat: Mat,
    header: FrameHeader,
    /// The bus sample that keeps the shared memory mapped and unreused, when the view owns it.
    _sample: Option<FrameSample>,
    _pixels: PhantomData<&'a [u8]>,
}

impl FrameView<'static> {
    /// The frame of a bus sample, owning the sample: the pixels stay in shared memory and stay
    /// reserved for this reader until the view drops.
    pub fn from_sample(sample: FrameSample) -> Result<Self, FrameError> {
        let header = *sample.header();
        let mat = new_mat(&header, sample.pixels())?;
        Ok(Self {
            mat,
            header,
            _sample: Some(sample),
            _pixels: PhantomData,
        })
    }
}

impl<'a> FrameView<'a> {
    /// The frame of `header` over `pixels`, borrowing them for `'a`.
    pub fn from_slice(header: &FrameHeader, pixels: &'a [u8]) -> Result<Self, FrameError> {
        Ok(Self {
            mat: new_mat(header, pixels)?,
            header: *header,
            _sample: None,
            _pixels: PhantomData,
        })
    }

    pub fn header(&self) -> &FrameHeader {
        &self.header
    }
}

impl Deref for FrameView<'_> {
    type Target = Mat;
    fn deref(&self) -> &Mat {
        &self.mat
    }
}

/// A read-only `Mat` over `pixels` as `header` describes them, once the header is checked.
fn new_mat(header: &FrameHeader, pixels: &[u8]) -> Result<Mat, FrameError> {
    header.validate(pixels.len())?;
    // SAFETY: `validate` checked that `pixels` holds stride*height bytes and that a row of
    // `width` pixels fits in `stride`. Both callers keep the bytes alive as long as the Mat:
    // `from_sample` moves the sample into the view beside the Mat (moving a sample does not move
    // its payload, which lies in the shared-memory segment), `from_slice` borrows `pixels` for
    // the view's lifetime. The view hands out `&Mat` only, through which OpenCV reads the
    // pixels but never writes or reallocates them, so casting away `const` writes nothing.
    Ok(unsafe {
        mat_over(
            pixels.as_ptr().cast_mut(),
            header.width,
            header.height,
            header.stride as usize,
            validated_format(header),
        )?
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;
    use shared_types::PixelFormat;

    fn bgr_header(width: u32, height: u32, stride: u32) -> FrameHeader {
        FrameHeader {
            width,
            height,
            stride,
            pixel_format: PixelFormat::Bgr8 as u32,
            ..FrameHeader::default()
        }
    }

    #[test]
    fn view_reads_the_pixels_in_place() {
        let pixels = vec![7u8; 4 * 3 * 2];
        let view = FrameView::from_slice(&bgr_header(4, 2, 12), &pixels).unwrap();
        assert_eq!((view.cols(), view.rows()), (4, 2));
        assert_eq!(view.data(), pixels.as_ptr());
    }

    #[test]
    fn padded_rows_are_read_at_the_header_stride() {
        // Two rows of two BGR pixels, each row padded to 8 bytes.
        let pixels = [1, 2, 3, 4, 5, 6, 0, 0, 11, 12, 13, 14, 15, 16, 0, 0];
        let view = FrameView::from_slice(&bgr_header(2, 2, 8), &pixels).unwrap();
        assert_eq!(view.mat_step().first(), Some(&8));
        let px = *view.at_2d::<opencv::core::Vec3b>(1, 1).unwrap();
        assert_eq!(px.0, [14, 15, 16]);
    }

    #[test]
    fn headers_that_disagree_with_the_pixels_are_refused() {
        let pixels = vec![0u8; 4 * 3 * 2];
        let too_tall = bgr_header(4, 3, 12);
        let short_stride = bgr_header(4, 2, 8);
        let unknown = FrameHeader {
            pixel_format: 99,
            ..bgr_header(4, 2, 12)
        };
        for bad in [too_tall, short_stride, unknown] {
            let err = FrameView::from_slice(&bad, &pixels).err();
            assert!(
                matches!(err, Some(FrameError::Header(_))),
                "{bad:?}: {err:?}"
            );
        }
    }
}
