//! Reading FCL files: the size limit is checked before the text is read
//! (a sparse file one byte above it costs nothing), a stream is cut one byte
//! past it, and a large file within it reads as its text does.

use fuzzy::limits::MAX_FCL_BYTES;
use fuzzy::{Error, fcl};
use std::path::PathBuf;

const ARM_FCL: &str = include_str!("../../../robot-arm/systems/arm_weights.fcl");

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fuzzy-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn a_file_one_byte_above_the_limit_is_refused_by_its_length() {
    let path = temp("big.fcl");
    std::fs::File::create(&path)
        .unwrap()
        .set_len(MAX_FCL_BYTES + 1)
        .unwrap();
    for err in [
        fcl::read_file(&path).unwrap_err(),
        fcl::load_file(&path).unwrap_err(),
    ] {
        assert_eq!(
            err,
            Error::TooLarge {
                file: path.display().to_string(),
                size: Some(MAX_FCL_BYTES + 1),
                limit: MAX_FCL_BYTES,
            }
        );
        let text = err.to_string();
        for part in [
            path.display().to_string(),
            format!("{} bytes", 64 * 1024 * 1024 + 1),
            format!("limit of {} bytes", 64 * 1024 * 1024),
            "MAX_FCL_BYTES".to_string(),
        ] {
            assert!(text.contains(&part), "`{text}` lacks `{part}`");
        }
    }
    std::fs::remove_file(&path).unwrap();
}

#[cfg(unix)]
#[test]
fn a_stream_is_cut_one_byte_past_the_limit() {
    // A device has no length to check: the read itself stops.
    let err = fcl::read_file("/dev/zero").unwrap_err();
    assert_eq!(
        err,
        Error::TooLarge {
            file: "/dev/zero".into(),
            size: None,
            limit: MAX_FCL_BYTES,
        }
    );
    assert!(err.to_string().contains("read past the limit"), "{err}");
}

#[test]
fn a_large_file_within_the_limit_reads_as_its_text() {
    // The rule base after 16 MiB of comment lines: a quarter of the limit.
    let line = format!("// {}\n", "-".repeat(1020));
    let mut text = line.repeat(16 << 10);
    text.push_str(ARM_FCL);
    assert!(text.len() as u64 > 16 << 20 && (text.len() as u64) < MAX_FCL_BYTES);
    let path = temp("large.fcl");
    std::fs::write(&path, &text).unwrap();
    assert_eq!(fcl::read_file(&path).unwrap(), text);
    assert_eq!(fcl::load_file(&path).unwrap(), fcl::load(ARM_FCL).unwrap());
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn unreadable_files_are_named() {
    let missing = temp("no-such-system.fcl");
    let err = fcl::load_file(&missing).unwrap_err();
    assert!(matches!(err, Error::Read { .. }), "{err}");
    assert!(err.to_string().contains("no-such-system.fcl"), "{err}");
    let latin1 = temp("latin1.fcl");
    std::fs::write(&latin1, b"FUNCTION_BLOCK caf\xe9").unwrap();
    let err = fcl::read_file(&latin1).unwrap_err();
    assert!(err.to_string().contains("not UTF-8"), "{err}");
    std::fs::remove_file(&latin1).unwrap();
}
