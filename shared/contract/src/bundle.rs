//! The framing of gcnloc's versioned files (the map bundle): a magic, a format version, the
//! payload's length and CRC-32, then the payload — any serde value, encoded with bincode.
//!
//! ```text
//! offset  size  field
//! 0       8     magic "GCNLOCMB"
//! 8       4     format version, u32 little endian
//! 12      8     payload length in bytes, u64 little endian
//! 20      4     CRC-32 (IEEE) of the payload, u32 little endian
//! 24      n     payload: bincode 2 (standard configuration) of the value
//! ```
//!
//! Reading checks all of it before decoding, so a file that is not a bundle, of another
//! version, truncated, or damaged is refused with the reason, and the decoder never sees
//! bytes that were not written by [`encode`].
//!
//! ```
//! use gcnloc_contract::bundle::{decode, encode, BundleError};
//! let bytes = encode(&vec![1.5f32, 2.5]).unwrap();
//! assert_eq!(decode::<Vec<f32>>(&bytes).unwrap(), [1.5, 2.5]);
//! assert!(matches!(decode::<Vec<f32>>(&bytes[..30]), Err(BundleError::Truncated { .. })));
//! ```

use serde::{de::DeserializeOwned, Serialize};
use std::path::Path;

pub const MAGIC: &[u8; 8] = b"GCNLOCMB";
/// Bumped whenever the payload's layout changes; older files are refused, not misread.
pub const FORMAT_VERSION: u32 = 8;
const HEADER: usize = 24;
/// The most the decoder will allocate for one file (a 50,000-image map of 3780-value
/// descriptors in three attributes is about 2.3 GB).
const LIMIT: usize = 4 << 30;

#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("not a gcnloc bundle (the file does not start with {:?})", std::str::from_utf8(MAGIC).unwrap_or(""))]
    Magic,
    #[error("bundle format version {found}; this gcnloc reads version {FORMAT_VERSION} (rebuild the bundle)")]
    Version { found: u32 },
    #[error("truncated: {actual} bytes, the header announces {expected}")]
    Truncated { expected: u64, actual: u64 },
    #[error("damaged: the payload's CRC-32 is {actual:08x}, the header says {expected:08x}")]
    Checksum { expected: u32, actual: u32 },
    #[error("cannot decode the payload: {0}")]
    Decode(String),
    #[error("cannot encode: {0}")]
    Encode(String),
    #[error("{path}: {source}")]
    File {
        path: std::path::PathBuf,
        source: Box<BundleError>,
    },
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<LIMIT>()
}

/// The bytes of a bundle holding `value`.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, BundleError> {
    let payload = bincode::serde::encode_to_vec(value, config())
        .map_err(|e| BundleError::Encode(e.to_string()))?;
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The value in a bundle's bytes, after checking magic, version, length and checksum.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, BundleError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(BundleError::Magic);
    }
    if bytes.len() < HEADER {
        return Err(BundleError::Truncated {
            expected: HEADER as u64,
            actual: bytes.len() as u64,
        });
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(BundleError::Version { found: version });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let expected_total = (HEADER as u64).saturating_add(len);
    if bytes.len() as u64 != expected_total {
        return Err(BundleError::Truncated {
            expected: expected_total,
            actual: bytes.len() as u64,
        });
    }
    let payload = &bytes[HEADER..];
    let (expected, actual) = (u32_at(20), crc32fast::hash(payload));
    if expected != actual {
        return Err(BundleError::Checksum { expected, actual });
    }
    let (value, used) = bincode::serde::decode_from_slice(payload, config())
        .map_err(|e| BundleError::Decode(e.to_string()))?;
    if used != payload.len() {
        return Err(BundleError::Decode(format!(
            "{} bytes left over after the value",
            payload.len() - used
        )));
    }
    Ok(value)
}

/// Writes `value` to `path` (through a temporary file, renamed: a crash never leaves half a
/// bundle under the final name).
pub fn write<T: Serialize>(path: &Path, value: &T) -> Result<(), BundleError> {
    let io = |source| BundleError::Io {
        path: path.to_path_buf(),
        source,
    };
    let bytes = encode(value)?;
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads the value of the bundle at `path`; errors name the file.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, BundleError> {
    let bytes = std::fs::read(path).map_err(|source| BundleError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes).map_err(|e| BundleError::File {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcnloc_truth::rng::Rng;

    #[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq, Clone)]
    struct Sample {
        name: String,
        classes: Vec<u32>,
        descriptors: Vec<f32>,
        student: Option<Vec<u8>>,
    }

    fn sample() -> Sample {
        Sample {
            name: "hog".into(),
            classes: vec![0, 0, 1, 2],
            descriptors: (0..40).map(|i| i as f32 * 0.25).collect(),
            student: None,
        }
    }

    #[test]
    fn every_kind_of_damage_is_named() {
        let good = encode(&sample()).unwrap();
        assert_eq!(decode::<Sample>(&good).unwrap(), sample());
        let mut bad = good.clone();
        bad[0] = b'X';
        assert!(matches!(decode::<Sample>(&bad), Err(BundleError::Magic)));
        let mut bad = good.clone();
        bad[8] = 9;
        let e = decode::<Sample>(&bad).unwrap_err();
        assert!(matches!(e, BundleError::Version { found: 9 }), "{e}");
        assert!(e.to_string().contains("rebuild"));
        assert!(matches!(
            decode::<Sample>(&good[..good.len() - 1]),
            Err(BundleError::Truncated { .. })
        ));
        assert!(matches!(
            decode::<Sample>(&good[..10]),
            Err(BundleError::Truncated { .. })
        ));
        let mut bad = good.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0x40;
        assert!(matches!(
            decode::<Sample>(&bad),
            Err(BundleError::Checksum { .. })
        ));
        // A payload of another type, correctly framed: a decode error, not a panic.
        let other = encode(&(1u8, 2u8)).unwrap();
        assert!(matches!(
            decode::<Sample>(&other),
            Err(BundleError::Decode(_))
        ));
    }

    #[test]
    fn files_round_trip_and_errors_name_the_file() {
        let dir = std::env::temp_dir().join(format!("gcnloc-bundle-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("map.gcnloc");
        write(&p, &sample()).unwrap();
        assert_eq!(read::<Sample>(&p).unwrap(), sample());
        std::fs::write(&p, b"GCNLOCMB\x01\x00").unwrap();
        let e = read::<Sample>(&p).unwrap_err().to_string();
        assert!(e.contains("map.gcnloc") && e.contains("truncated"), "{e}");
    }

    /// Runs `case` on `n` seeded draws; a panic names the case (its seed), to run it again.
    fn cases(n: u64, case: impl Fn(&mut Rng) + std::panic::RefUnwindSafe) {
        for seed in 0..n {
            let run = std::panic::catch_unwind(|| case(&mut Rng::new(seed)));
            assert!(
                run.is_ok(),
                "case {seed} panicked: Rng::new({seed}) repeats it"
            );
        }
    }

    /// Any bytes at all: an error or a value, never a panic.
    #[test]
    fn arbitrary_bytes_never_panic() {
        cases(2000, |rng| {
            let len = rng.below(200);
            let bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            let _ = decode::<Sample>(&bytes);
        });
        // And the beginnings of a real bundle, cut at every length.
        let good = encode(&sample()).unwrap();
        for n in 0..good.len() {
            let _ = decode::<Sample>(&good[..n]);
        }
    }

    /// A real bundle with its payload damaged and the checksum fixed up, so the bytes reach
    /// the decoder: an error or a value, never a panic or a runaway allocation.
    #[test]
    fn damaged_payloads_behind_a_valid_frame_never_panic() {
        cases(2000, |rng| {
            let mut bytes = encode(&sample()).unwrap();
            for _ in 0..1 + rng.below(7) {
                let i = HEADER + rng.below(bytes.len() - HEADER);
                bytes[i] ^= rng.next_u64() as u8;
            }
            let cut = rng.below(64);
            let keep = bytes.len().saturating_sub(cut).max(HEADER);
            bytes.truncate(keep);
            let len = (bytes.len() - HEADER) as u64;
            bytes[12..20].copy_from_slice(&len.to_le_bytes());
            let crc = crc32fast::hash(&bytes[HEADER..]);
            bytes[20..24].copy_from_slice(&crc.to_le_bytes());
            let _ = decode::<Sample>(&bytes);
        });
    }
}
