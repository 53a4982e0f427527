//! Bounded reading of the files this crate reads: scenario and family files
//! (TOML), FCL rule bases and a sweep's rows (CSV). Each is refused above a
//! named limit before its text is read: the file's length is checked first,
//! and the read stops one byte past the limit, so that a pipe, a device or a
//! file that grows is bounded too. The limits are far above any file the
//! crate writes or ships, and keep a wrong path (a disk image, a log, a
//! fuzzer's mutant) from costing gigabytes of memory.

use std::io::Read as _;
use std::path::Path;

use crate::Error;

/// The largest scenario or scenario-family file read ([`crate::Scenario::load`],
/// [`crate::family::Family::load`] and a family's `base` file): 4 MiB. The
/// shipped scenarios are under 4 KiB; a polyline path of ten thousand
/// waypoints is about 400 KiB.
pub const MAX_SCENARIO_BYTES: u64 = 4 << 20;

/// The largest FCL rule base read ([`crate::RuleBase::load`]): fuzzy's own
/// limit on an FCL file.
pub const MAX_RULE_BASE_BYTES: u64 = fuzzy::limits::MAX_FCL_BYTES;

/// The largest rows file of a sweep read by a merge
/// (`sweep::read_rows`, `sweep::merge_files`): 256 MiB, about a million rows
/// of 250 bytes, each a closed loop of seconds (the text and the rows are
/// held in memory while merging).
pub const MAX_ROWS_BYTES: u64 = 256 << 20;

/// The text of the file at `path`, refused above `limit` bytes before it is
/// read; `what` says what the file is, for messages ("scenario", "rule
/// base", "rows").
///
/// # Errors
/// [`Error::TooLarge`] naming the file, its size and the limit;
/// [`Error::Io`] when the file cannot be opened or read, or is not UTF-8.
pub fn read_text(path: &Path, limit: u64, what: &'static str) -> Result<String, Error> {
    let file = path.display().to_string();
    let io = |source: std::io::Error| Error::Io {
        file: file.clone(),
        source,
    };
    let handle = std::fs::File::open(path).map_err(io)?;
    let len = handle.metadata().map_err(io)?.len();
    let too_large = |size| Error::TooLarge {
        file: file.clone(),
        what,
        size,
        limit,
    };
    if len > limit {
        return Err(too_large(Some(len)));
    }
    // A regular file's length sizes the buffer; a stream's is 0.
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    handle
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(None));
    }
    String::from_utf8(bytes)
        .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sparse(name: &str, len: u64) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("robot-arm-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::File::create(&path).unwrap().set_len(len).unwrap();
        path
    }

    #[test]
    fn a_file_one_byte_above_the_limit_is_refused_before_it_is_read() {
        let path = sparse("big.toml", 1001);
        let err = read_text(&path, 1000, "scenario").unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(
                err,
                Error::TooLarge {
                    size: Some(1001),
                    limit: 1000,
                    ..
                }
            ),
            "{text}"
        );
        for part in [
            &path.display().to_string(),
            "1001 bytes",
            "1000 bytes",
            "scenario",
        ] {
            assert!(text.contains(part), "{text} lacks {part}");
        }
        // At the limit it is read (1000 zero bytes are UTF-8).
        std::fs::remove_file(&path).unwrap();
        let path = sparse("at-limit.toml", 1000);
        assert_eq!(read_text(&path, 1000, "scenario").unwrap().len(), 1000);
        std::fs::remove_file(&path).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_stream_is_cut_one_byte_past_the_limit() {
        // A device reports no length: the read itself must stop.
        let err = read_text(Path::new("/dev/zero"), 4096, "rows").unwrap_err();
        assert!(
            matches!(
                err,
                Error::TooLarge {
                    size: None,
                    limit: 4096,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("/dev/zero"), "{err}");
    }

    #[test]
    fn a_missing_file_and_bad_utf8_are_io_errors_naming_the_file() {
        let missing = std::env::temp_dir().join("robot-arm-input-no-such-file.toml");
        let err = read_text(&missing, 1000, "scenario").unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
        assert!(err.to_string().contains("no-such-file"), "{err}");
        let path = sparse("latin1.toml", 0);
        std::fs::write(&path, b"name = \"caf\xe9\"").unwrap();
        let err = read_text(&path, 1000, "scenario").unwrap_err();
        assert!(matches!(err, Error::Io { .. }), "{err}");
        std::fs::remove_file(&path).unwrap();
    }
}
