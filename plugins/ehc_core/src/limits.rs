//! Limits on what ehc reads, checked before the work that a hostile or broken input would make
//! unbounded: the size of a text file read whole, and the pixels of an image, from its header,
//! before a decoder allocates them.
//!
//! The figures fit a Jetson with 4 GB: a configuration is a few tens of kilobytes, a frame of the
//! drone's camera 1280×720 (0.9 Mpx); a 50 Mpx frame is 150 MB as RGB8, the most one image may
//! take.
use std::io::Read;
use std::path::Path;

/// Largest configuration or scenario file, bytes.
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;

/// Largest text input read whole (detections, seqinfo.ini), bytes.
pub const MAX_TEXT_BYTES: u64 = 256 << 20;

/// Most pixels one image may have (width × height).
pub const MAX_IMAGE_PIXELS: u64 = 50_000_000;

/// Why an input was refused.
#[derive(Debug, thiserror::Error)]
pub enum LimitError {
    /// It could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// It is larger than allowed.
    #[error("{path} is larger than {max} bytes: refused")]
    TooLarge {
        /// The file.
        path: String,
        /// The limit, bytes.
        max: u64,
    },
    /// It is not UTF-8 text.
    #[error("{path} is not UTF-8 text")]
    NotText {
        /// The file.
        path: String,
    },
    /// An image with too many pixels.
    #[error("{path} is a {width}x{height} image ({} Mpx): more than {} Mpx, refused before decoding", (*width as u64 * *height as u64) / 1_000_000, MAX_IMAGE_PIXELS / 1_000_000)]
    TooManyPixels {
        /// The file.
        path: String,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
}

/// Read `path` whole as UTF-8 text, refusing more than `max` bytes (a device such as
/// `/dev/zero` is read only up to the limit).
pub fn read_text_bounded(path: &Path, max: u64) -> Result<String, LimitError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| LimitError::Read { path: name.clone(), source })?;
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|source| LimitError::Read { path: name.clone(), source })?;
    if bytes.len() as u64 > max {
        return Err(LimitError::TooLarge { path: name, max });
    }
    String::from_utf8(bytes).map_err(|_| LimitError::NotText { path: name })
}

/// Width and height from the header of a PNG, JPEG, BMP or binary/ASCII PNM image (`None`: not
/// one of those, or a header cut short).
pub fn image_dimensions(header: &[u8]) -> Option<(u32, u32)> {
    let be32 = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    if header.len() >= 24 && header.starts_with(b"\x89PNG\r\n\x1a\n") && &header[12..16] == b"IHDR" {
        return Some((be32(&header[16..20]), be32(&header[20..24])));
    }
    if header.len() >= 26 && header.starts_with(b"BM") {
        let le32 = |b: &[u8]| i32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        return Some((le32(&header[18..22]).unsigned_abs(), le32(&header[22..26]).unsigned_abs()));
    }
    if header.starts_with(&[0xFF, 0xD8]) {
        return jpeg_dimensions(header);
    }
    if header.len() > 2 && header[0] == b'P' && (b'1'..=b'6').contains(&header[1]) {
        let text = String::from_utf8_lossy(&header[2..header.len().min(512)]).into_owned();
        let mut fields =
            text.lines().map(|l| l.split('#').next().unwrap_or("")).flat_map(str::split_whitespace);
        let w = fields.next()?.parse().ok()?;
        let h = fields.next()?.parse().ok()?;
        return Some((w, h));
    }
    None
}

/// The frame size of a JPEG: its first start-of-frame segment (SOF0..SOF15 but DHT, JPG, DAC).
fn jpeg_dimensions(b: &[u8]) -> Option<(u32, u32)> {
    let mut i = 2;
    while i + 4 <= b.len() {
        if b[i] != 0xFF {
            return None;
        }
        let marker = b[i + 1];
        if marker == 0xFF {
            i += 1;
            continue;
        }
        let len = usize::from(u16::from_be_bytes([b[i + 2], b[i + 3]]));
        if (0xC0..=0xCF).contains(&marker) && !matches!(marker, 0xC4 | 0xC8 | 0xCC) {
            if i + 9 > b.len() {
                return None;
            }
            let h = u16::from_be_bytes([b[i + 5], b[i + 6]]);
            let w = u16::from_be_bytes([b[i + 7], b[i + 8]]);
            return Some((u32::from(w), u32::from(h)));
        }
        i += 2 + len;
    }
    None
}

/// Refuse an image file whose header says it has more than [`MAX_IMAGE_PIXELS`] pixels. Formats
/// whose header is not read here pass (the decoder's own limit applies to them).
pub fn check_image_pixels(path: &Path) -> Result<(), LimitError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| LimitError::Read { path: name.clone(), source })?;
    // A JPEG's frame header follows its EXIF and tables: 256 KiB covers them.
    let mut header = Vec::new();
    file.take(256 << 10)
        .read_to_end(&mut header)
        .map_err(|source| LimitError::Read { path: name.clone(), source })?;
    match image_dimensions(&header) {
        Some((width, height)) if u64::from(width) * u64::from(height) > MAX_IMAGE_PIXELS => {
            Err(LimitError::TooManyPixels { path: name, width, height })
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_header(w: u32, h: u32) -> Vec<u8> {
        let mut b = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        b.extend(w.to_be_bytes());
        b.extend(h.to_be_bytes());
        b.extend([8, 2, 0, 0, 0]);
        b
    }

    #[test]
    fn headers_give_the_dimensions() {
        assert_eq!(image_dimensions(&png_header(30000, 30000)), Some((30000, 30000)));
        let mut jpeg = vec![0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x04, 0, 0];
        jpeg.extend([0xFF, 0xC0, 0x00, 0x11, 8, 0x02, 0xD0, 0x05, 0x00]);
        assert_eq!(image_dimensions(&jpeg), Some((1280, 720)));
        assert_eq!(image_dimensions(b"P6\n# a comment\n640 480\n255\n"), Some((640, 480)));
        let mut bmp = vec![0u8; 26];
        bmp[..2].copy_from_slice(b"BM");
        bmp[18..22].copy_from_slice(&100i32.to_le_bytes());
        bmp[22..26].copy_from_slice(&(-50i32).to_le_bytes());
        assert_eq!(image_dimensions(&bmp), Some((100, 50)));
        assert_eq!(image_dimensions(b"not an image"), None);
        assert_eq!(image_dimensions(&png_header(1, 1)[..20]), None);
    }

    #[test]
    fn a_huge_png_is_refused_from_its_header_and_a_device_is_read_to_the_limit_only() {
        let dir = std::env::temp_dir().join(format!("ehc-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let huge = dir.join("huge.png");
        std::fs::write(&huge, png_header(30000, 30000)).unwrap();
        let err = check_image_pixels(&huge).unwrap_err().to_string();
        assert!(err.contains("huge.png") && err.contains("30000x30000"), "{err}");
        let small = dir.join("small.png");
        std::fs::write(&small, png_header(1280, 720)).unwrap();
        assert!(check_image_pixels(&small).is_ok());
        if Path::new("/dev/zero").exists() {
            let err = read_text_bounded(Path::new("/dev/zero"), 1 << 20).unwrap_err().to_string();
            assert!(err.contains("/dev/zero") && err.contains("larger than"), "{err}");
        }
        let text = dir.join("a.toml");
        std::fs::write(&text, "a = 1\n").unwrap();
        assert_eq!(read_text_bounded(&text, 100).unwrap(), "a = 1\n");
        assert!(read_text_bounded(&text, 3).is_err());
    }
}
