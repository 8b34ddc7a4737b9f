//! The standard Huffman tables of ITU-T T.81 Annex K.3, and their insertion into MJPEG
//! frames that leave them out.
//!
//! A webcam's MJPEG stream is a sequence of baseline JPEG frames. To save bandwidth most
//! UVC cameras omit the Define-Huffman-Table segment (DHT, marker `FFC4`, T.81 §B.2.4.2):
//! they all use the "typical" tables of T.81 Annex K.3 (Tables K.3–K.6), and the AVI
//! MJPEG format (OpenDML) says a decoder must assume those. Generic JPEG decoders do not
//! (zune-jpeg fills them in only when an `AVI1` APP0 segment is present, which many
//! cameras do not send), so [`insert_standard_tables`] walks the marker segments up to the
//! first Start-of-Scan (`FFDA`) and, when none of them is a DHT, inserts one DHT segment
//! holding the four K.3 tables right before the SOS.
//!
//! Each table is written as in T.81 §B.2.4.2: `Tc·16 + Th` (class 0 = DC, 1 = AC; id 0 =
//! luminance, 1 = chrominance), then `BITS` (16 bytes: number of codes of each length
//! 1–16), then `HUFFVAL` (the symbols in code order, `Σ BITS` bytes).
//!
//! Written here rather than taken from a crate: no decoder crate exposes this as a
//! function, and it is four constant tables plus a marker walk.

use std::borrow::Cow;

/// A Huffman table of T.81 Annex K.3: class, id, `BITS`, `HUFFVAL`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StandardTable {
    /// 0 = DC, 1 = AC (`Tc`).
    pub class: u8,
    /// 0 = luminance, 1 = chrominance (`Th`).
    pub id: u8,
    /// Number of codes of length 1..=16.
    pub bits: [u8; 16],
    /// The symbols, in order of increasing code length.
    pub values: &'static [u8],
}

/// Table K.3: luminance DC differences.
const LUMA_DC_BITS: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
/// Table K.4: chrominance DC differences.
const CHROMA_DC_BITS: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
/// The DC symbols (categories 0–11) of Tables K.3 and K.4.
const DC_VALUES: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];

/// Table K.5: luminance AC coefficients.
const LUMA_AC_BITS: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d];
#[rustfmt::skip]
const LUMA_AC_VALUES: [u8; 162] = [
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07,
    0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52, 0xd1, 0xf0,
    0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25, 0x26, 0x27, 0x28,
    0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49,
    0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69,
    0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89,
    0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7,
    0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5,
    0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2,
    0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
    0xf9, 0xfa,
];

/// Table K.6: chrominance AC coefficients.
const CHROMA_AC_BITS: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
#[rustfmt::skip]
const CHROMA_AC_VALUES: [u8; 162] = [
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71,
    0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33, 0x52, 0xf0,
    0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18, 0x19, 0x1a, 0x26,
    0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48,
    0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68,
    0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87,
    0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5,
    0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3,
    0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda,
    0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8,
    0xf9, 0xfa,
];

/// The four tables of T.81 Annex K.3 (Tables K.3, K.5, K.4, K.6).
pub const STANDARD_TABLES: [StandardTable; 4] = [
    StandardTable {
        class: 0,
        id: 0,
        bits: LUMA_DC_BITS,
        values: &DC_VALUES,
    },
    StandardTable {
        class: 1,
        id: 0,
        bits: LUMA_AC_BITS,
        values: &LUMA_AC_VALUES,
    },
    StandardTable {
        class: 0,
        id: 1,
        bits: CHROMA_DC_BITS,
        values: &DC_VALUES,
    },
    StandardTable {
        class: 1,
        id: 1,
        bits: CHROMA_AC_BITS,
        values: &CHROMA_AC_VALUES,
    },
];

/// Why the marker segments of a frame could not be walked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum JpegStructureError {
    /// The frame does not start with SOI (`FFD8`).
    #[error("not a JPEG frame: it starts with {0:02X?} instead of FF D8 (SOI)")]
    NotJpeg(Vec<u8>),
    /// The frame ends inside a marker segment or before its first scan.
    #[error("truncated JPEG frame: it ends at byte {len} before its first scan (SOS)")]
    Truncated {
        /// Length of the frame (bytes).
        len: usize,
    },
    /// A byte that should start a marker (`FF`) does not.
    #[error("corrupt JPEG frame: expected a marker at byte {offset}, found {found:#04X}")]
    NoMarker {
        /// Where the marker should be.
        offset: usize,
        /// The byte found there.
        found: u8,
    },
    /// A segment length below 2 (the length counts its own two bytes).
    #[error("corrupt JPEG frame: marker FF{marker:02X} at byte {offset} has length {length}")]
    BadLength {
        /// Where the marker is.
        offset: usize,
        /// The marker's second byte.
        marker: u8,
        /// Its length field.
        length: u16,
    },
}

/// Marker bytes (after `FF`) of T.81 Table B.1 used here.
const SOI: u8 = 0xD8;
const SOS: u8 = 0xDA;
const DHT: u8 = 0xC4;
const EOI: u8 = 0xD9;

/// The marker segments before the first scan.
#[derive(Debug, Clone, PartialEq, Eq)]
struct HeaderWalk {
    /// Offset of the `FF` of the first SOS marker.
    sos_offset: usize,
    /// Whether any DHT segment precedes it.
    has_dht: bool,
    /// `(start, end, marker)` of every segment after SOI and before SOS.
    segments: Vec<(usize, usize, u8)>,
}

fn walk_headers(frame: &[u8]) -> Result<HeaderWalk, JpegStructureError> {
    if frame.len() < 2 || frame[0] != 0xFF || frame[1] != SOI {
        return Err(JpegStructureError::NotJpeg(
            frame.iter().take(2).copied().collect(),
        ));
    }
    let truncated = JpegStructureError::Truncated { len: frame.len() };
    let mut pos = 2;
    let mut has_dht = false;
    let mut segments = Vec::new();
    loop {
        let &first = frame.get(pos).ok_or_else(|| truncated.clone())?;
        if first != 0xFF {
            return Err(JpegStructureError::NoMarker {
                offset: pos,
                found: first,
            });
        }
        let start = pos;
        // Any number of FF fill bytes may precede a marker (T.81 §B.1.1.2).
        while frame.get(pos) == Some(&0xFF) {
            pos += 1;
        }
        let &marker = frame.get(pos).ok_or_else(|| truncated.clone())?;
        pos += 1;
        match marker {
            SOS => {
                return Ok(HeaderWalk {
                    sos_offset: start,
                    has_dht,
                    segments,
                });
            }
            // Markers without a length: TEM and RSTm (T.81 Table B.1).
            0x01 | 0xD0..=0xD7 => {
                segments.push((start, pos, marker));
                continue;
            }
            EOI | SOI => return Err(truncated),
            _ => {}
        }
        has_dht |= marker == DHT;
        let hi = *frame.get(pos).ok_or_else(|| truncated.clone())?;
        let lo = *frame.get(pos + 1).ok_or_else(|| truncated.clone())?;
        let length = u16::from_be_bytes([hi, lo]);
        if length < 2 {
            return Err(JpegStructureError::BadLength {
                offset: start,
                marker,
                length,
            });
        }
        pos += usize::from(length);
        if pos > frame.len() {
            return Err(truncated);
        }
        segments.push((start, pos, marker));
    }
}

/// The DHT segment (marker, length, four tables) holding [`STANDARD_TABLES`].
pub fn standard_dht_segment() -> Vec<u8> {
    let body: usize = STANDARD_TABLES.iter().map(|t| 17 + t.values.len()).sum();
    let length = body + 2;
    let mut out = Vec::with_capacity(length + 2);
    out.extend_from_slice(&[0xFF, DHT]);
    // 2 + 4·17 + 12 + 162 + 12 + 162 = 418: fits the 16-bit length field.
    out.extend_from_slice(&u16::try_from(length).unwrap_or(u16::MAX).to_be_bytes());
    for t in &STANDARD_TABLES {
        out.push((t.class << 4) | t.id);
        out.extend_from_slice(&t.bits);
        out.extend_from_slice(t.values);
    }
    out
}

/// The frame unchanged when it defines Huffman tables before its first scan, else a copy
/// with the standard tables inserted right before the SOS marker.
pub fn insert_standard_tables(frame: &[u8]) -> Result<Cow<'_, [u8]>, JpegStructureError> {
    let walk = walk_headers(frame)?;
    if walk.has_dht {
        return Ok(Cow::Borrowed(frame));
    }
    let dht = standard_dht_segment();
    let mut out = Vec::with_capacity(frame.len() + dht.len());
    out.extend_from_slice(&frame[..walk.sos_offset]);
    out.extend_from_slice(&dht);
    out.extend_from_slice(&frame[walk.sos_offset..]);
    Ok(Cow::Owned(out))
}

/// Whether the frame ends with EOI (`FFD9`), after any zero padding a camera appends.
/// A UVC transfer cut short loses its end, so this finds most truncated frames.
pub fn ends_with_eoi(frame: &[u8]) -> bool {
    let end = frame.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    end >= 2 && frame[end - 2] == 0xFF && frame[end - 1] == EOI
}

/// Removes every DHT segment before the first scan (what a webcam sends); for tests and
/// benches that make such frames from an ordinary JPEG.
pub fn strip_tables(frame: &[u8]) -> Result<Vec<u8>, JpegStructureError> {
    let walk = walk_headers(frame)?;
    let mut out = Vec::with_capacity(frame.len());
    out.extend_from_slice(&frame[..2]);
    for &(start, end, marker) in &walk.segments {
        if marker != DHT {
            out.extend_from_slice(&frame[start..end]);
        }
    }
    out.extend_from_slice(&frame[walk.sos_offset..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SOI, an APP0 of 4 bytes, a DQT stand-in, SOS header, one entropy byte, EOI.
    fn tiny_frame(with_dht: bool) -> Vec<u8> {
        let mut f = vec![0xFF, SOI, 0xFF, 0xE0, 0x00, 0x04, b'h', b'i'];
        f.extend_from_slice(&[0xFF, 0xDB, 0x00, 0x03, 0x00]);
        if with_dht {
            f.extend_from_slice(&[0xFF, DHT, 0x00, 0x02]);
        }
        f.extend_from_slice(&[0xFF, SOS, 0x00, 0x03, 0x00, 0x55, 0xFF, EOI]);
        f
    }

    #[test]
    fn every_table_has_as_many_symbols_as_codes() {
        for t in &STANDARD_TABLES {
            let codes: usize = t.bits.iter().map(|&b| usize::from(b)).sum();
            assert_eq!(codes, t.values.len(), "table class {} id {}", t.class, t.id);
        }
        // The segment length: 2 + 4·(1 + 16) + 12 + 162 + 12 + 162.
        assert_eq!(standard_dht_segment().len(), 2 + 418);
    }

    #[test]
    fn inserts_the_tables_right_before_the_scan() {
        let frame = tiny_frame(false);
        let out = insert_standard_tables(&frame).expect("valid");
        let sos = frame.len() - 8;
        assert_eq!(&out[..sos], &frame[..sos]);
        assert_eq!(&out[sos..sos + 420], standard_dht_segment().as_slice());
        assert_eq!(&out[sos + 420..], &frame[sos..]);
        assert_eq!(strip_tables(&out).expect("valid"), frame);
    }

    #[test]
    fn leaves_a_frame_with_tables_alone() {
        let frame = tiny_frame(true);
        assert!(matches!(
            insert_standard_tables(&frame),
            Ok(Cow::Borrowed(_))
        ));
    }

    #[test]
    fn broken_frames_are_named_errors() {
        assert!(matches!(
            insert_standard_tables(b"GIF89a"),
            Err(JpegStructureError::NotJpeg(_))
        ));
        assert!(matches!(
            insert_standard_tables(&[]),
            Err(JpegStructureError::NotJpeg(_))
        ));
        let frame = tiny_frame(false);
        for cut in 2..frame.len() - 8 {
            let e = insert_standard_tables(&frame[..cut]).expect_err("cut");
            assert!(
                matches!(e, JpegStructureError::Truncated { .. }),
                "cut at {cut}: {e}"
            );
        }
        let mut bad = frame.clone();
        bad[2] = 0x12;
        assert!(matches!(
            insert_standard_tables(&bad),
            Err(JpegStructureError::NoMarker { offset: 2, .. })
        ));
        let mut bad = frame;
        bad[5] = 1;
        assert!(matches!(
            insert_standard_tables(&bad),
            Err(JpegStructureError::BadLength { length: 1, .. })
        ));
    }

    #[test]
    fn finds_the_end_of_image_behind_padding() {
        assert!(ends_with_eoi(&[0xFF, SOI, 0x12, 0xFF, EOI]));
        assert!(ends_with_eoi(&[0xFF, SOI, 0x12, 0xFF, EOI, 0, 0, 0]));
        assert!(!ends_with_eoi(&[0xFF, SOI, 0x12, 0x34]));
        assert!(!ends_with_eoi(&[0, 0]));
    }
}
