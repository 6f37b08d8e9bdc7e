//! Reading a text input (scene, architecture, sweep file) with a size limit, as UTF-8 with
//! a located error, a byte-order mark accepted.
//!
//! Every config file vvsim reads goes through [`read_text`]: at most [`input_limit`] bytes
//! are read (default [`DEFAULT_INPUT_LIMIT`], `--max-input-mb` raises it), so `/dev/zero` or
//! `/dev/urandom` given as a scene is an error after a few milliseconds, not a machine out of
//! memory. A texture layer is limited the same way by its file size and its header's
//! dimensions before it is decoded (`validate::load_layers`).

use crate::SceneError;
use std::io::Read;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Largest input file read by default, bytes (16 MiB: the shipped scenes and architectures
/// are a few kB; a scene of 64 objects with every field written out is under 100 kB).
pub const DEFAULT_INPUT_LIMIT: u64 = 16 << 20;

static LIMIT: AtomicU64 = AtomicU64::new(DEFAULT_INPUT_LIMIT);

/// The input size limit in force for this process, bytes.
pub fn input_limit() -> u64 {
    LIMIT.load(Ordering::Relaxed)
}

/// Sets the input size limit of this process (`--max-input-mb`).
pub fn set_input_limit(bytes: u64) {
    LIMIT.store(bytes.max(1), Ordering::Relaxed);
}

/// Longest message excerpt kept from a parser (a 100 MB identifier must not become a 100 MB
/// error line), characters.
pub const MAX_EXCERPT: usize = 200;

/// `s` cut to [`MAX_EXCERPT`] characters, with `…` where it was cut.
pub fn truncate(s: &str) -> String {
    match s.char_indices().nth(MAX_EXCERPT) {
        None => s.to_string(),
        Some((i, _)) => format!("{}… ({} bytes in all)", &s[..i], s.len()),
    }
}

/// The limit as a human figure (MiB).
fn mib(bytes: u64) -> String {
    let m = bytes as f64 / (1u64 << 20) as f64;
    if m >= 10.0 || m.fract() == 0.0 {
        format!("{m:.0} MiB")
    } else {
        format!("{m:.2} MiB")
    }
}

/// Reads at most the input limit of `path` as text. Errors: the file cannot be read, it is
/// larger than the limit (`--max-input-mb`), or it is not UTF-8 (located at line:col of the
/// first bad byte, with its byte offset). A leading byte-order mark is dropped.
pub fn read_text(path: &Path) -> Result<String, SceneError> {
    let file = path.display().to_string();
    let io = |msg: String| SceneError::Io {
        file: file.clone(),
        msg,
    };
    let limit = input_limit();
    let f = std::fs::File::open(path).map_err(|e| io(e.to_string()))?;
    if let Ok(m) = f.metadata() {
        if m.is_dir() {
            return Err(io("is a directory, not a file".into()));
        }
        if m.is_file() && m.len() > limit {
            return Err(io(format!(
                "{} bytes, larger than the input limit of {} (--max-input-mb raises it)",
                m.len(),
                mib(limit)
            )));
        }
    }
    let mut bytes = Vec::new();
    f.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > limit {
        return Err(io(format!(
            "more than the input limit of {} (not a regular file, or still growing; \
             --max-input-mb raises it)",
            mib(limit)
        )));
    }
    text_of(bytes, &file)
}

/// Bytes as UTF-8 text without a leading byte-order mark; a bad byte is located.
pub fn text_of(bytes: Vec<u8>, file: &str) -> Result<String, SceneError> {
    match String::from_utf8(bytes) {
        Ok(mut s) => {
            if s.starts_with('\u{feff}') {
                s.drain(..'\u{feff}'.len_utf8());
            }
            Ok(s)
        }
        Err(e) => {
            let bytes = e.as_bytes();
            let at = e.utf8_error().valid_up_to();
            let good = std::str::from_utf8(&bytes[..at]).unwrap_or("");
            let line = good.matches('\n').count() + 1;
            let col = good.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            let hint = if bytes.starts_with(b"\x89PNG") {
                " (this is a PNG image, not a RON text file)"
            } else {
                " (not a RON text file?)"
            };
            Err(SceneError::Parse {
                file: file.to_string(),
                line,
                col,
                msg: format!(
                    "not valid UTF-8: byte 0x{:02x} at byte offset {at}{hint}",
                    bytes[at]
                ),
            })
        }
    }
}

/// `s` without its leading byte-order mark, if it has one.
pub fn strip_bom(s: &str) -> Option<&str> {
    s.strip_prefix('\u{feff}')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_utf8_is_located() {
        let e = text_of(b"(\n  ab\xffc".to_vec(), "f.ron").unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.ron:2:5: not valid UTF-8: byte 0xff at byte offset 6 (not a RON text file?)"
        );
        let e = text_of(b"\x89PNG\r\n".to_vec(), "f.ron").unwrap_err();
        assert!(e.to_string().starts_with("f.ron:1:1:"), "{e}");
        assert!(e.to_string().contains("PNG image"), "{e}");
    }

    #[test]
    fn bom_is_dropped_and_excerpts_are_short() {
        assert_eq!(text_of("\u{feff}(a)".into(), "f").unwrap(), "(a)");
        let long = "x".repeat(10_000);
        let t = truncate(&long);
        assert!(t.len() < 260 && t.contains("10000 bytes"), "{t}");
        assert_eq!(truncate("short"), "short");
    }

    #[test]
    fn endless_devices_stop_at_the_limit() {
        let t = std::time::Instant::now();
        if Path::new("/dev/zero").exists() {
            let e = read_text(Path::new("/dev/zero")).unwrap_err().to_string();
            assert!(e.contains("input limit"), "{e}");
        }
        assert!(t.elapsed().as_secs_f64() < 5.0);
    }
}
