//! Reading and writing RGB8 images: PNG (through the `png` crate) and binary PPM (P6).
//!
//! PPM is written by hand: it is a 3-line header and raw bytes, simpler than a
//! dependency, and what `tools/` reads without any Python imaging library.

use std::io::{BufRead, BufReader, Cursor, Read, Write};
use std::path::{Path, PathBuf};

/// Why an image could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImageError {
    /// The file could not be opened, read or written.
    #[error("image {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a readable image.
    #[error("image {path}: not a readable PNG or PPM image: {what}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// The extension is neither `.png` nor `.ppm`.
    #[error("image {path}: unknown format; use a .png or .ppm file")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}

/// An RGB8 image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width × height × 3` bytes.
    pub data: Vec<u8>,
}

/// Largest accepted image (px), against decompression bombs.
const MAX_PIXELS: u64 = 64 * 1024 * 1024;

fn corrupt(path: &Path, what: impl Into<String>) -> ImageError {
    ImageError::Corrupt {
        path: path.to_path_buf(),
        what: what.into(),
    }
}

/// Reads a PNG or PPM file, chosen by its first bytes.
pub fn read_image(path: &Path) -> Result<RgbImage, ImageError> {
    let bytes = std::fs::read(path).map_err(|source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_image(&bytes, path)
}

/// Decodes PNG or PPM bytes; `path` only names the source in errors.
pub fn decode_image(bytes: &[u8], path: &Path) -> Result<RgbImage, ImageError> {
    if bytes.starts_with(b"\x89PNG") {
        decode_png(bytes, path)
    } else if bytes.starts_with(b"P6") {
        decode_ppm(bytes, path)
    } else {
        Err(corrupt(path, "neither a PNG signature nor a P6 PPM header"))
    }
}

fn decode_png(bytes: &[u8], path: &Path) -> Result<RgbImage, ImageError> {
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .map_err(|e| corrupt(path, e.to_string()))?;
    let (w, h) = (reader.info().width, reader.info().height);
    if u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(corrupt(path, format!("{w}×{h} is larger than allowed")));
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| corrupt(path, "image too large"))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| corrupt(path, e.to_string()))?;
    buf.truncate(info.buffer_size());
    let n = w as usize * h as usize;
    let data = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => buf
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0]])
            .collect(),
        png::ColorType::Indexed => return Err(corrupt(path, "palette image was not expanded")),
    };
    if data.len() != n * 3 {
        return Err(corrupt(path, "pixel data does not match the header's size"));
    }
    Ok(RgbImage {
        width: w,
        height: h,
        data,
    })
}

fn decode_ppm(bytes: &[u8], path: &Path) -> Result<RgbImage, ImageError> {
    let mut r = BufReader::new(bytes);
    // Header: "P6", width, height, maxval, separated by whitespace and # comments.
    let mut fields = Vec::new();
    let mut token = Vec::new();
    let mut byte = [0u8; 1];
    while fields.len() < 4 {
        if r.read(&mut byte)
            .map_err(|e| corrupt(path, e.to_string()))?
            == 0
        {
            return Err(corrupt(path, "PPM header ends early"));
        }
        match byte[0] {
            b'#' if token.is_empty() => {
                let mut skip = Vec::new();
                r.read_until(b'\n', &mut skip)
                    .map_err(|e| corrupt(path, e.to_string()))?;
            }
            c if c.is_ascii_whitespace() => {
                if !token.is_empty() {
                    fields.push(String::from_utf8_lossy(&token).into_owned());
                    token.clear();
                }
            }
            c => {
                if token.len() > 16 {
                    return Err(corrupt(path, "PPM header field too long"));
                }
                token.push(c);
            }
        }
    }
    if fields[0] != "P6" {
        return Err(corrupt(path, "not a binary P6 PPM"));
    }
    let num = |s: &str, what: &str| {
        s.parse::<u32>()
            .map_err(|_| corrupt(path, format!("PPM {what} `{s}` is not a number")))
    };
    let (w, h, max) = (
        num(&fields[1], "width")?,
        num(&fields[2], "height")?,
        num(&fields[3], "maxval")?,
    );
    if w == 0 || h == 0 || u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(corrupt(path, format!("PPM size {w}×{h} is not allowed")));
    }
    if max != 255 {
        return Err(corrupt(
            path,
            format!("PPM maxval {max}; only 255 is supported"),
        ));
    }
    let n = w as usize * h as usize * 3;
    let mut data = vec![0; n];
    r.read_exact(&mut data)
        .map_err(|_| corrupt(path, format!("PPM pixel data shorter than {w}×{h}×3 bytes")))?;
    Ok(RgbImage {
        width: w,
        height: h,
        data,
    })
}

/// Writes RGB8 pixels as PNG or PPM, chosen by the extension.
pub fn write_image(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ImageError> {
    let io = |source| ImageError::Io {
        path: path.to_path_buf(),
        source,
    };
    if rgb.len() != width as usize * height as usize * 3 {
        return Err(corrupt(
            path,
            "pixel buffer does not match width × height × 3",
        ));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mut bytes = Vec::with_capacity(rgb.len() / 2 + 64);
    match ext.as_deref() {
        Some("ppm") => {
            bytes.extend_from_slice(format!("P6\n{width} {height}\n255\n").as_bytes());
            bytes.extend_from_slice(rgb);
        }
        Some("png") => {
            let mut enc = png::Encoder::new(&mut bytes, width, height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc
                .write_header()
                .map_err(|e| corrupt(path, e.to_string()))?;
            writer
                .write_image_data(rgb)
                .map_err(|e| corrupt(path, e.to_string()))?;
            writer.finish().map_err(|e| corrupt(path, e.to_string()))?;
        }
        _ => {
            return Err(ImageError::UnknownFormat {
                path: path.to_path_buf(),
            });
        }
    }
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(&bytes).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        (0..5 * 3 * 3).map(|i| (i * 7 % 256) as u8).collect()
    }

    #[test]
    fn png_and_ppm_round_trip() {
        let dir = tempfile::tempdir().expect("tempdir");
        for name in ["a.png", "a.ppm"] {
            let p = dir.path().join(name);
            write_image(&p, 5, 3, &sample()).expect("write");
            let img = read_image(&p).expect("read");
            assert_eq!((img.width, img.height), (5, 3));
            assert_eq!(img.data, sample());
        }
    }

    #[test]
    fn corrupt_and_truncated_files_are_named_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("bad.png");
        std::fs::write(&p, b"\x89PNG\r\n\x1a\nthis is not a png").expect("write");
        let e = read_image(&p).unwrap_err();
        assert!(matches!(e, ImageError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains("bad.png"));

        let p = dir.path().join("short.ppm");
        std::fs::write(&p, b"P6\n4 4\n255\nabc").expect("write");
        assert!(matches!(
            read_image(&p).unwrap_err(),
            ImageError::Corrupt { .. }
        ));

        let p = dir.path().join("huge.ppm");
        std::fs::write(&p, b"P6\n99999999 99999999\n255\n").expect("write");
        assert!(matches!(
            read_image(&p).unwrap_err(),
            ImageError::Corrupt { .. }
        ));

        // A PNG cut in half.
        let good = dir.path().join("good.png");
        write_image(&good, 5, 3, &sample()).expect("write");
        let bytes = std::fs::read(&good).expect("read");
        let p = dir.path().join("cut.png");
        std::fs::write(&p, &bytes[..bytes.len() / 2]).expect("write");
        assert!(matches!(
            read_image(&p).unwrap_err(),
            ImageError::Corrupt { .. }
        ));

        let e = read_image(&dir.path().join("missing.png")).unwrap_err();
        assert!(matches!(e, ImageError::Io { .. }));
        let e = write_image(&dir.path().join("x.bmp"), 5, 3, &sample()).unwrap_err();
        assert!(matches!(e, ImageError::UnknownFormat { .. }));
    }

    #[test]
    fn ppm_comments_are_skipped() {
        let mut bytes = b"P6 # made by hand\n2 1\n255\n".to_vec();
        bytes.extend_from_slice(&[1, 2, 3, 4, 5, 6]);
        let img = decode_image(&bytes, Path::new("x.ppm")).expect("decodes");
        assert_eq!(img.data, vec![1, 2, 3, 4, 5, 6]);
    }
}
