//! The borrowed 8-bit image the tracker takes, and its conversion to an OpenCV grey `Mat`.
use opencv::boxed_ref::BoxedRef;
use opencv::core::{_InputArray, Mat, ToInputArray, Vec3b};
use opencv::imgproc;

/// A borrowed 8-bit image, row-major and tightly packed (no row padding).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GreyOrRgbImage<'a> {
    /// One byte per pixel: `data.len() == width * height`.
    Grey {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The pixels.
        data: &'a [u8],
    },
    /// Three bytes per pixel, R, G, B (as [`CameraFrame`](ehc_core::messages::CameraFrame)):
    /// `data.len() == width * height * 3`.
    Rgb {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The pixels.
        data: &'a [u8],
    },
}

/// Why an image cannot be tracked on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The buffer does not hold `width * height * channels` bytes.
    #[error("{width}x{height} image with {channels} channel(s) needs {expected} bytes, got {actual}")]
    WrongLength {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per pixel.
        channels: u32,
        /// Bytes needed.
        expected: u64,
        /// Bytes given.
        actual: usize,
    },
    /// Smaller than the Lucas-Kanade window (this includes empty images).
    #[error("{width}x{height} image is smaller than the {min_side}-pixel Lucas-Kanade window")]
    TooSmall {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Smallest side accepted, pixels.
        min_side: u32,
    },
}

impl<'a> GreyOrRgbImage<'a> {
    /// Width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        match *self {
            Self::Grey { width, height, .. } | Self::Rgb { width, height, .. } => (width, height),
        }
    }

    fn channels(&self) -> u32 {
        match self {
            Self::Grey { .. } => 1,
            Self::Rgb { .. } => 3,
        }
    }

    fn data(&self) -> &'a [u8] {
        match *self {
            Self::Grey { data, .. } | Self::Rgb { data, .. } => data,
        }
    }

    /// Check the buffer length and that both sides are at least `min_side` pixels.
    pub fn check(&self, min_side: u32) -> Result<(), ImageError> {
        let (width, height) = self.size();
        let channels = self.channels();
        let expected = u64::from(width) * u64::from(height) * u64::from(channels);
        let actual = self.data().len();
        if expected != actual as u64 {
            return Err(ImageError::WrongLength { width, height, channels, expected, actual });
        }
        // i32::MAX guards the casts to OpenCV's `int` sizes.
        let too_big = width > i32::MAX as u32 || height > i32::MAX as u32;
        if width < min_side || height < min_side || too_big {
            return Err(ImageError::TooSmall { width, height, min_side });
        }
        Ok(())
    }

    /// A grey `Mat` of this image: the image's own bytes when it is grey (no copy), otherwise
    /// `scratch`, reused across calls (no allocation while the size is unchanged).
    ///
    /// The image must have passed [`check`](Self::check).
    pub(crate) fn grey<'m>(&'m self, scratch: &'m mut Mat) -> opencv::Result<GreyMat<'m>> {
        let (width, height) = self.size();
        let (cols, rows) = (width as i32, height as i32);
        match *self {
            Self::Grey { data, .. } => Ok(GreyMat::Borrowed(Mat::new_rows_cols_with_data(rows, cols, data)?)),
            Self::Rgb { data, .. } => {
                let rgb = Mat::new_rows_cols_with_bytes::<Vec3b>(rows, cols, data)?;
                imgproc::cvt_color(&rgb, scratch, imgproc::COLOR_RGB2GRAY, 0)?;
                Ok(GreyMat::Converted(scratch))
            }
        }
    }
}

/// A grey 8-bit `Mat`, borrowed from the caller's bytes or converted into the tracker's buffer.
pub(crate) enum GreyMat<'a> {
    /// Over the caller's grey bytes.
    Borrowed(BoxedRef<'a, Mat>),
    /// The tracker's conversion buffer.
    Converted(&'a Mat),
}

impl ToInputArray for GreyMat<'_> {
    fn input_array(&self) -> opencv::Result<BoxedRef<'_, _InputArray>> {
        match self {
            Self::Borrowed(m) => m.input_array(),
            Self::Converted(m) => m.input_array(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::*;

    #[test]
    fn wrong_lengths_and_tiny_images_are_rejected() {
        let data = [0u8; 12];
        let rgb = GreyOrRgbImage::Rgb { width: 2, height: 2, data: &data };
        assert_eq!(rgb.check(1), Ok(()));
        let grey = GreyOrRgbImage::Grey { width: 2, height: 2, data: &data };
        assert!(matches!(grey.check(1), Err(ImageError::WrongLength { expected: 4, .. })));
        let empty = GreyOrRgbImage::Grey { width: 0, height: 0, data: &[] };
        assert!(matches!(empty.check(1), Err(ImageError::TooSmall { .. })));
        let one = GreyOrRgbImage::Grey { width: 1, height: 1, data: &data[..1] };
        assert!(matches!(one.check(21), Err(ImageError::TooSmall { .. })));
    }

    #[test]
    fn rgb_converts_to_grey_with_the_rgb_weights() {
        // Pure red, green and blue pixels: 0.299 R, 0.587 G, 0.114 B.
        let data = [255, 0, 0, 0, 255, 0, 0, 0, 255];
        let rgb = GreyOrRgbImage::Rgb { width: 3, height: 1, data: &data };
        let mut scratch = Mat::default();
        rgb.grey(&mut scratch).unwrap();
        assert_eq!(scratch.data_bytes().unwrap(), [76, 150, 29]);
    }
}
