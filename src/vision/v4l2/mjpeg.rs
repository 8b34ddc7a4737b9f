//! Decoding a webcam's MJPEG frame (a baseline JPEG, ITU-T T.81) to RGB8 with zune-jpeg.
//!
//! Steps: the frame must end with EOI (`FFD9`, after any zero padding) — a USB transfer cut
//! short loses its tail, and a decoder would otherwise fill the missing blocks silently;
//! the standard Huffman tables of T.81 Annex K.3 are inserted when the frame has none
//! ([`super::jpeg_tables`]); the header must give the negotiated size; then zune-jpeg
//! decodes (strict mode: corrupt entropy data is an error, not grey blocks) into the
//! frame buffer. zune-jpeg is pure Rust (no cmake/nasm, unlike libjpeg-turbo's bundled
//! build); DEPENDENCIES.md measured it at about 1 ms per 640×480 frame.
//!
//! Not caught: a frame that lost data inside its scan but still ends with EOI decodes,
//! with the missing blocks filled (a decoder cannot tell); uvcvideo flags buffers with
//! lost USB packets `V4L2_BUF_FLAG_ERROR`, which the camera checks before decoding.
//!
//! Every failure is a [`MjpegError`]: the caller drops that frame and counts it. A panic
//! inside the decoder (a bug there, on some corrupt frame) is caught and reported as an
//! error too, so a bad frame never ends the capture thread.

use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

use super::jpeg_tables::{self, JpegStructureError};

/// Why an MJPEG frame was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MjpegError {
    /// The marker structure is broken.
    #[error(transparent)]
    Structure(#[from] JpegStructureError),
    /// No EOI at the end: the frame was cut short.
    #[error("truncated JPEG frame: {len} bytes without the end-of-image marker FF D9")]
    NoEndOfImage {
        /// Frame length (bytes).
        len: usize,
    },
    /// The header gives another size than the stream's.
    #[error("JPEG frame is {got_w}×{got_h}, the stream was set up for {want_w}×{want_h}")]
    Size {
        /// Width in the frame.
        got_w: usize,
        /// Height in the frame.
        got_h: usize,
        /// Negotiated width.
        want_w: u32,
        /// Negotiated height.
        want_h: u32,
    },
    /// The decoder refused the frame.
    #[error("corrupt JPEG frame: {0}")]
    Decode(String),
}

/// Decodes `frame` into `out` (resized to `width·height·3` bytes of RGB8).
pub fn decode_mjpeg(
    frame: &[u8],
    width: u32,
    height: u32,
    out: &mut Vec<u8>,
) -> Result<(), MjpegError> {
    if !jpeg_tables::ends_with_eoi(frame) {
        return Err(MjpegError::NoEndOfImage { len: frame.len() });
    }
    let complete = jpeg_tables::insert_standard_tables(frame)?;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_strict_mode(true)
        .set_max_width(width as usize)
        .set_max_height(height as usize);
    // A decoder bug must not end the capture thread: the frame is dropped instead.
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut decoder = JpegDecoder::new_with_options(ZCursor::new(&complete[..]), options);
        decoder
            .decode_headers()
            .map_err(|e| MjpegError::Decode(format!("{e:?}")))?;
        let (w, h) = decoder.dimensions().unwrap_or((0, 0));
        if (w, h) != (width as usize, height as usize) {
            return Err(MjpegError::Size {
                got_w: w,
                got_h: h,
                want_w: width,
                want_h: height,
            });
        }
        out.clear();
        out.resize(w * h * 3, 0);
        decoder
            .decode_into(out)
            .map_err(|e| MjpegError::Decode(format!("{e:?}")))
    }));
    decoded.unwrap_or_else(|_| Err(MjpegError::Decode("the JPEG decoder panicked".into())))
}

#[cfg(test)]
mod tests {
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};

    use super::*;

    /// A 64×48 test image with gradients and edges, as 4:2:2 JPEG (what UVC cameras send).
    fn encoded(w: u16, h: u16) -> (Vec<u8>, Vec<u8>) {
        let mut rgb = Vec::with_capacity(usize::from(w) * usize::from(h) * 3);
        for y in 0..h {
            for x in 0..w {
                let edge = if (x / 8 + y / 8) % 2 == 0 { 40 } else { 0 };
                rgb.extend_from_slice(&[
                    (x * 255 / w) as u8,
                    (y * 255 / h) as u8,
                    (128 + edge) as u8,
                ]);
            }
        }
        let mut jpeg = Vec::new();
        let mut enc = Encoder::new(&mut jpeg, 85);
        enc.set_sampling_factor(SamplingFactor::F_2_1);
        enc.encode(&rgb, w, h, ColorType::Rgb).expect("encode");
        (jpeg, rgb)
    }

    fn decode(frame: &[u8], w: u32, h: u32) -> Result<Vec<u8>, MjpegError> {
        let mut out = Vec::new();
        decode_mjpeg(frame, w, h, &mut out).map(|()| out)
    }

    #[test]
    fn a_frame_without_tables_decodes_like_the_original() {
        let (jpeg, rgb) = encoded(64, 48);
        let with_tables = decode(&jpeg, 64, 48).expect("original");
        // The original decodes close to the source image (JPEG is lossy).
        let err: f64 = with_tables
            .iter()
            .zip(&rgb)
            .map(|(&a, &b)| f64::from(a.abs_diff(b)))
            .sum::<f64>()
            / rgb.len() as f64;
        assert!(err < 6.0, "mean abs error {err}");
        let stripped = jpeg_tables::strip_tables(&jpeg).expect("valid");
        assert!(
            stripped.len() < jpeg.len() - 400,
            "the DHT segments are gone"
        );
        // zune-jpeg alone refuses it (there is no AVI1 marker).
        let mut plain = JpegDecoder::new(ZCursor::new(&stripped[..]));
        assert!(plain.decode().is_err());
        // With the inserted K.3 tables: the same pixels, bit for bit.
        assert_eq!(decode(&stripped, 64, 48).expect("stripped"), with_tables);
    }

    #[test]
    fn the_inserted_tables_are_the_encoders_k3_tables() {
        // jpeg-encoder writes the Annex K.3 tables by default: its DHT payloads, joined,
        // equal the one segment inserted here.
        let (jpeg, _) = encoded(16, 16);
        let mut payload = Vec::new();
        let mut pos = 2;
        while jpeg[pos + 1] != 0xDA {
            let len = usize::from(u16::from_be_bytes([jpeg[pos + 2], jpeg[pos + 3]]));
            if jpeg[pos + 1] == 0xC4 {
                payload.extend_from_slice(&jpeg[pos + 4..pos + 2 + len]);
            }
            pos += 2 + len;
        }
        assert_eq!(payload, jpeg_tables::standard_dht_segment()[4..]);
    }

    #[test]
    fn truncated_corrupt_and_wrong_size_frames_are_named_errors() {
        let (jpeg, _) = encoded(64, 48);
        let stripped = jpeg_tables::strip_tables(&jpeg).expect("valid");
        for cut in [0, 1, 10, stripped.len() / 3, stripped.len() - 1] {
            let e = decode(&stripped[..cut], 64, 48).expect_err("truncated");
            assert!(
                matches!(e, MjpegError::NoEndOfImage { .. }),
                "cut {cut}: {e}"
            );
        }
        // Cut in the headers but ending in FF D9: the marker walk catches it. (Cut in the
        // scan and ending in FF D9, the decoder may fill the rest: see the module doc.)
        let mut cut = stripped[..40].to_vec();
        cut.extend_from_slice(&[0xFF, 0xD9]);
        assert!(matches!(
            decode(&cut, 64, 48),
            Err(MjpegError::Structure(_))
        ));
        // Garbage in the entropy-coded data.
        let mut bad = stripped.clone();
        let mid = bad.len() / 2;
        for b in &mut bad[mid..mid + 64] {
            *b = 0xFF;
        }
        let _ = decode(&bad, 64, 48); // any result but a panic
        assert!(matches!(
            decode(b"not a jpeg\xff\xd9", 64, 48),
            Err(MjpegError::Structure(JpegStructureError::NotJpeg(_)))
        ));
        assert!(matches!(
            decode(&stripped, 32, 48),
            Err(MjpegError::Size { got_w: 64, .. }) | Err(MjpegError::Decode(_))
        ));
    }

    /// The marker walk and the EOI check run outside the decoder's panic guard: damaged
    /// frames must not make them index out of bounds.
    #[test]
    fn random_damage_never_panics() {
        let (jpeg, _) = encoded(32, 32);
        let stripped = jpeg_tables::strip_tables(&jpeg).expect("valid");
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        for _ in 0..300 {
            let mut f = stripped.clone();
            for _ in 0..4 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let i = (state % f.len() as u64) as usize;
                f[i] = (state >> 32) as u8;
            }
            let _ = decode(&f, 32, 32);
        }
    }
}
