//! JPEG encoding of side-by-side frames through libjpeg-turbo.

use crate::RenderError;

/// A reusable JPEG encoder (one libjpeg-turbo handle).
pub struct JpegEncoder {
    compressor: turbojpeg::Compressor,
}

impl std::fmt::Debug for JpegEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JpegEncoder").finish_non_exhaustive()
    }
}

impl JpegEncoder {
    /// An encoder at `quality` (1–100) with 4:2:0 chroma subsampling.
    pub fn new(quality: i32) -> Result<Self, RenderError> {
        let mut compressor = turbojpeg::Compressor::new().map_err(RenderError::Jpeg)?;
        compressor.set_quality(quality.clamp(1, 100));
        compressor.set_subsamp(turbojpeg::Subsamp::Sub2x2);
        Ok(Self { compressor })
    }

    /// Encodes tightly packed RGBA8 (alpha ignored) of `width_px`×`height_px`.
    pub fn encode(
        &mut self,
        rgba: &[u8],
        width_px: u32,
        height_px: u32,
    ) -> Result<Vec<u8>, RenderError> {
        let (w, h) = (width_px as usize, height_px as usize);
        if rgba.len() != w * h * 4 {
            return Err(RenderError::ImageSize {
                bytes: rgba.len(),
                width_px,
                height_px,
            });
        }
        let image = turbojpeg::Image {
            pixels: rgba,
            width: w,
            pitch: w * 4,
            height: h,
            format: turbojpeg::PixelFormat::RGBX,
        };
        self.compressor
            .compress_to_vec(image)
            .map_err(RenderError::Jpeg)
    }
}

/// Decodes a JPEG into tightly packed RGB8: (pixels, width, height).
pub fn decode_rgb(jpeg: &[u8]) -> Result<(Vec<u8>, u32, u32), RenderError> {
    let image =
        turbojpeg::decompress(jpeg, turbojpeg::PixelFormat::RGB).map_err(RenderError::Jpeg)?;
    Ok((image.pixels, image.width as u32, image.height as u32))
}
