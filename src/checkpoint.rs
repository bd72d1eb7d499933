//! Checkpoints: the complete accumulation state of a render, written atomically during it so
//! that an interrupted render can be resumed and give the image an uninterrupted one gives,
//! bit for bit.
//!
//! # File format (version 1)
//!
//! All integers and floats little-endian:
//!
//! ```text
//! magic      16 bytes  "ovcm checkpoint\n"
//! version    u32       1
//! header     u64 length, then that many bytes of JSON: scene, scene_path, scene_hash,
//!                      settings (those that change the image), width, height,
//!                      first_iteration, iterations, nonfinite, seconds, rays
//! sum        width × height × 3 f64   camera-path sums (R, G, B per pixel, row-major)
//! splat_sum  width × height × 3 f64   splat sums
//! sum_sq     width × height × 3 f64   sums of squares of the combined estimates
//! count      width × height u64       estimates per pixel
//! checksum   32 bytes  BLAKE3 of everything before it
//! ```
//!
//! The sums are the film's `f64`s exactly, so resuming continues the very same additions. A
//! truncated or damaged file fails its size or checksum test and is refused.

use crate::film::{Film, FilmParts};
use crate::identity::RenderIdentity;
use crate::image_io::{self, ImageError};
use crate::integrator::RayCounts;
use glam::DVec3;
use serde_json::{json, Value};
use std::fs::File;
use std::io::{self, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

const MAGIC: &[u8; 16] = b"ovcm checkpoint\n";
const VERSION: u32 = 1;
/// Largest header accepted.
const MAX_HEADER: u64 = 1 << 20;
/// Largest image side accepted (as the command line's).
const MAX_SIDE: u64 = 1 << 16;
/// Bytes per pixel: nine f64 sums and a u64 count.
const PIXEL_BYTES: u64 = 9 * 8 + 8;

/// Errors reading or writing a checkpoint; the message starts with the file.
#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("{}: {problem}", .path.display())]
    Invalid { path: PathBuf, problem: String },
    #[error("{}: {what}: {source}", .path.display())]
    Io { path: PathBuf, what: &'static str, source: io::Error },
    #[error(transparent)]
    Write(#[from] ImageError),
}

/// Everything in a checkpoint besides the film.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointMeta {
    pub identity: RenderIdentity,
    /// The scene file the render read (for messages).
    pub scene_path: String,
    /// The slice's first iteration; the film holds `first_iteration..+film.iterations()`.
    pub first_iteration: u32,
    /// Render time so far.
    pub seconds: f64,
    pub rays: RayCounts,
}

/// Feeds everything written through it into a hasher.
struct HashingWriter<'a, W: Write> {
    inner: &'a mut W,
    hasher: blake3::Hasher,
}

impl<W: Write> Write for HashingWriter<'_, W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Feeds everything read through it into a hasher.
struct HashingReader<R: Read> {
    inner: R,
    hasher: blake3::Hasher,
}

impl<R: Read> Read for HashingReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }
}

fn header_json(meta: &CheckpointMeta, film: &Film) -> Value {
    json!({
        "format": "ovcm checkpoint",
        "written_by": concat!("ovcm ", env!("CARGO_PKG_VERSION")),
        "scene": meta.identity.scene,
        "scene_path": meta.scene_path,
        "scene_hash": meta.identity.scene_hash,
        "settings": Value::Object(meta.identity.settings.clone()),
        "width": film.width(),
        "height": film.height(),
        "first_iteration": meta.first_iteration,
        "iterations": film.iterations(),
        "nonfinite": film.nonfinite_count(),
        "seconds": meta.seconds,
        "rays": meta.rays,
    })
}

/// Writes the checkpoint of `film` atomically (a temporary file renamed over `path`).
pub fn write(path: &Path, meta: &CheckpointMeta, film: &Film) -> Result<(), CheckpointError> {
    let header = header_json(meta, film).to_string();
    image_io::write_file_atomically(path, |file| {
        let mut w = HashingWriter { inner: file, hasher: blake3::Hasher::new() };
        w.write_all(MAGIC)?;
        w.write_all(&VERSION.to_le_bytes())?;
        w.write_all(&(header.len() as u64).to_le_bytes())?;
        w.write_all(header.as_bytes())?;
        for buffer in [film.sums(), film.splat_sums(), film.sums_of_squares()] {
            for v in buffer {
                for c in v.to_array() {
                    w.write_all(&c.to_le_bytes())?;
                }
            }
        }
        for c in film.sample_counts() {
            w.write_all(&c.to_le_bytes())?;
        }
        let checksum = w.hasher.finalize();
        w.inner.write_all(checksum.as_bytes())
    })?;
    Ok(())
}

/// Reads and verifies a checkpoint.
pub fn read(path: &Path) -> Result<(CheckpointMeta, Film), CheckpointError> {
    let invalid = |problem: String| CheckpointError::Invalid { path: path.to_path_buf(), problem };
    let io_err = |what: &'static str| {
        move |source: io::Error| CheckpointError::Io { path: path.to_path_buf(), what, source }
    };
    // Checked before opening: opening a FIFO blocks until something writes to it.
    crate::files::regular_file(path)
        .map_err(|e| invalid(format!("cannot open checkpoint: {e}")))?;
    let file = File::open(path).map_err(io_err("cannot open checkpoint"))?;
    let file_len = file.metadata().map_err(io_err("cannot read checkpoint"))?.len();
    let mut r = HashingReader { inner: BufReader::new(file), hasher: blake3::Hasher::new() };
    let truncated = |_| invalid("truncated: not a complete ovcm checkpoint".to_owned());

    let mut magic = [0u8; 16];
    r.read_exact(&mut magic).map_err(truncated)?;
    if &magic != MAGIC {
        return Err(invalid("not an ovcm checkpoint (wrong magic bytes)".to_owned()));
    }
    let mut word = [0u8; 4];
    r.read_exact(&mut word).map_err(truncated)?;
    let version = u32::from_le_bytes(word);
    if version != VERSION {
        return Err(invalid(format!(
            "checkpoint format version {version}; this ovcm reads version {VERSION}"
        )));
    }
    let mut long = [0u8; 8];
    r.read_exact(&mut long).map_err(truncated)?;
    let header_len = u64::from_le_bytes(long);
    if header_len > MAX_HEADER || header_len > file_len {
        return Err(invalid(format!("damaged: header length {header_len}")));
    }
    let mut header = vec![0u8; header_len as usize];
    r.read_exact(&mut header).map_err(truncated)?;
    let header: Value = serde_json::from_slice(&header)
        .map_err(|e| invalid(format!("damaged header (not JSON: {e})")))?;

    let field =
        |name: &str| header.get(name).ok_or_else(|| invalid(format!("header lacks {name}")));
    let number = |name: &str| {
        field(name)?.as_u64().ok_or_else(|| invalid(format!("header {name} is not an integer")))
    };
    let text = |name: &str| {
        field(name)?
            .as_str()
            .map(str::to_owned)
            .ok_or_else(|| invalid(format!("header {name} is not text")))
    };
    let (width, height) = (number("width")?, number("height")?);
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(invalid(format!("damaged header: size {width}x{height}")));
    }
    let pixels = width * height;
    let expected = 16 + 4 + 8 + header_len + pixels * PIXEL_BYTES + 32;
    if file_len != expected {
        return Err(invalid(format!(
            "{} ({file_len} bytes where a {width}x{height} checkpoint has {expected})",
            if file_len < expected { "truncated" } else { "damaged: trailing bytes" }
        )));
    }
    let settings = match field("settings")? {
        Value::Object(map) => map.clone(),
        _ => return Err(invalid("header settings is not an object".to_owned())),
    };
    let identity =
        RenderIdentity { scene: text("scene")?, scene_hash: text("scene_hash")?, settings };
    let first_iteration = u32::try_from(number("first_iteration")?)
        .map_err(|_| invalid("header first_iteration is too large".to_owned()))?;
    let iterations = number("iterations")?;
    let nonfinite = number("nonfinite")?;
    let seconds = field("seconds")?.as_f64().filter(|s| s.is_finite() && *s >= 0.0);
    let seconds = seconds.ok_or_else(|| invalid("header seconds is not a duration".to_owned()))?;
    let rays = field("rays")?;
    let ray = |name: &str| {
        rays.get(name).and_then(Value::as_u64).ok_or_else(|| invalid(format!("header rays.{name}")))
    };
    let rays =
        RayCounts { primary: ray("primary")?, bounce: ray("bounce")?, shadow: ray("shadow")? };

    let n = pixels as usize;
    let mut read_vectors = || -> io::Result<Vec<DVec3>> {
        let mut out = Vec::with_capacity(n);
        let mut buf = [0u8; 24];
        for _ in 0..n {
            r.read_exact(&mut buf)?;
            let c = |i: usize| f64::from_le_bytes(buf[i * 8..i * 8 + 8].try_into().unwrap());
            out.push(DVec3::new(c(0), c(1), c(2)));
        }
        Ok(out)
    };
    let sum = read_vectors().map_err(truncated)?;
    let splat_sum = read_vectors().map_err(truncated)?;
    let sum_sq = read_vectors().map_err(truncated)?;
    let mut count = Vec::with_capacity(n);
    for _ in 0..n {
        r.read_exact(&mut long).map_err(truncated)?;
        count.push(u64::from_le_bytes(long));
    }
    let computed = r.hasher.finalize();
    let mut stored = [0u8; 32];
    r.inner.read_exact(&mut stored).map_err(truncated)?;
    if computed.as_bytes() != &stored {
        return Err(invalid("damaged: checksum mismatch".to_owned()));
    }
    let film = Film::from_parts(FilmParts {
        width: width as u32,
        height: height as u32,
        sum,
        splat_sum,
        sum_sq,
        count,
        iterations,
        nonfinite,
    })
    .map_err(|e| invalid(e.to_string()))?;
    if u32::try_from(iterations).ok().and_then(|i| first_iteration.checked_add(i)).is_none() {
        return Err(invalid("iteration indices beyond u32".to_owned()));
    }
    let meta = CheckpointMeta {
        identity,
        scene_path: text("scene_path")?,
        first_iteration,
        seconds,
        rays,
    };
    Ok((meta, film))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spectrum::Rgb;

    fn sample() -> (CheckpointMeta, Film) {
        let mut film = Film::new(3, 2);
        let e: Vec<Rgb> = (0..6).map(|i| Rgb::new(0.1 * i as f32, 1.0 / 3.0, 1e-7)).collect();
        film.add_iteration(&e, None);
        let s = vec![Rgb::new(f32::NAN, 0.0, 0.0); 6];
        film.add_iteration(&e, Some(&s));
        film.add_iteration(&e, Some(&e));
        let meta = CheckpointMeta {
            identity: RenderIdentity {
                scene: "box".into(),
                scene_hash: "0f".repeat(32),
                settings: serde_json::from_str(r#"{"seed": 3, "radius": 0.003}"#).unwrap(),
            },
            scene_path: "/scenes/box/scene.toml".into(),
            first_iteration: 12,
            seconds: 1.25,
            rays: RayCounts { primary: 18, bounce: 40, shadow: 7 },
        };
        (meta, film)
    }

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.checkpoint");
        let (meta, film) = sample();
        write(&path, &meta, &film).unwrap();
        let (meta2, film2) = read(&path).unwrap();
        assert_eq!(meta2, meta);
        assert_eq!(film2, film);
        assert_eq!(film2.nonfinite_count(), 6);
    }

    #[test]
    fn truncated_damaged_and_foreign_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.checkpoint");
        let (meta, film) = sample();
        write(&path, &meta, &film).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let bad = dir.path().join("bad.checkpoint");
        let expect = |data: &[u8], needle: &str| {
            std::fs::write(&bad, data).unwrap();
            let msg = read(&bad).unwrap_err().to_string();
            assert!(msg.contains("bad.checkpoint") && msg.contains(needle), "{needle}: {msg}");
        };
        expect(&bytes[..bytes.len() - 1], "truncated");
        expect(&bytes[..10], "truncated");
        expect(&[], "truncated");
        let mut flipped = bytes.clone();
        let at = bytes.len() - 40;
        flipped[at] ^= 1;
        expect(&flipped, "checksum");
        let mut longer = bytes.clone();
        longer.push(0);
        expect(&longer, "trailing");
        expect(b"P6 this is a picture, not a checkpoint", "magic");
        let msg = read(&dir.path().join("absent")).unwrap_err().to_string();
        assert!(msg.contains("absent") && msg.contains("cannot open"), "{msg}");
    }
}
