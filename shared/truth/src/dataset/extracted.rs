//! Frames extracted once from a container — a video ([`super::VideoDataset`]), a ROS 2 bag
//! ([`super::Rosbag2Dataset`]) — into a cache folder as PNG, so that every reader of the
//! dataset (build-map's workers, the descriptor cache, an outside teacher that opens a map's
//! frames) reads files as for any other dataset: where the folder is, the key that names it,
//! and its index of the kept frames, written last (a folder without one is an extraction cut
//! short: done again).

use super::{DatasetError, FrameRecord, Skipped};
use crate::geo::LatLon;
use std::path::{Path, PathBuf};

/// The cache folder of `kind`'s extractions: `$XDG_CACHE_HOME/gcnloc/<kind>`, else
/// `~/.cache/gcnloc/<kind>`.
pub(crate) fn cache_root(kind: &str) -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("gcnloc").join(kind))
}

/// Adds `file` as it is on disk (its absolute path, size and modification time) to a cache
/// key.
pub(crate) fn hash_file(h: &mut crc32fast::Hasher, file: &Path) -> Result<(), DatasetError> {
    let meta = std::fs::metadata(file).map_err(DatasetError::read(file))?;
    let absolute = std::path::absolute(file).unwrap_or_else(|_| file.to_path_buf());
    h.update(absolute.to_string_lossy().as_bytes());
    h.update(&meta.len().to_le_bytes());
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    h.update(&mtime.to_le_bytes());
    Ok(())
}

/// The index's first line.
pub(crate) const INDEX_HEADER: &str = "file,frame,stamp_ns,latitude,longitude,odometry_m\n";

/// The index's row of one kept frame: its file, its number in the container, and what is
/// known of it (empty where nothing is).
pub(crate) fn index_line(f: &FrameRecord, number: u64) -> String {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.10}"));
    format!(
        "{},{number},{},{},{},{}\n",
        f.path.file_name().and_then(|n| n.to_str()).unwrap_or(""),
        f.stamp_ns.map_or(String::new(), |s| s.to_string()),
        opt(f.position.map(|p| p.latitude)),
        opt(f.position.map(|p| p.longitude)),
        opt(Some(f.odometry_m).filter(|m| m.is_finite())),
    )
}

/// The end of an extraction: the frames left out for being `outside` `span` (the track's, the
/// positions' time span) said in `skipped` as `what`, and the index `text` (its frames' lines)
/// written with its last line, how many were outside — when any frame was extracted, so an
/// extraction that made nothing is not taken for done.
pub(crate) fn finish_index(
    index: &Path,
    mut text: String,
    extracted: bool,
    (outside, span): (u64, &str),
    what: String,
    skipped: &mut Vec<Skipped>,
) -> Result<(), DatasetError> {
    if outside > 0 {
        skipped.push(Skipped {
            what,
            reason: format!("{outside} frames outside {span}, skipped"),
        });
    }
    if extracted {
        text += &format!("# outside {outside}\n");
        std::fs::write(index, text).map_err(DatasetError::read(index))?;
    }
    Ok(())
}

/// The frames of an extraction done before, from its index; `outside` says what the frames
/// left out were outside of (the track's, the positions' time span).
pub(crate) fn read_index(
    dir: &Path,
    index: &Path,
    text: &str,
    outside: &str,
) -> Result<(Vec<FrameRecord>, Vec<Skipped>), DatasetError> {
    let (mut frames, mut skipped) = (Vec::new(), Vec::new());
    for (n, line) in text.lines().enumerate().skip(1) {
        let bad = || DatasetError::Malformed {
            path: index.to_path_buf(),
            line: n + 1,
            reason: format!("not {}", INDEX_HEADER.trim_end()),
        };
        if let Some(count) = line.strip_prefix("# outside ") {
            let count: u64 = count.trim().parse().map_err(|_| bad())?;
            if count > 0 {
                skipped.push(Skipped {
                    what: dir.display().to_string(),
                    reason: format!("{count} frames outside {outside}, skipped"),
                });
            }
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let [name, _, stamp, lat, lon, odometry] = f[..] else {
            return Err(bad());
        };
        let num = |v: &str| -> Result<Option<f64>, DatasetError> {
            match v {
                "" => Ok(None),
                v => v.parse().map(Some).map_err(|_| bad()),
            }
        };
        let position = match (num(lat)?, num(lon)?) {
            (Some(a), Some(b)) => Some(LatLon::new(a, b)),
            _ => None,
        };
        let stamp_ns = match stamp {
            "" => None,
            s => Some(s.parse().map_err(|_| bad())?),
        };
        frames.push(FrameRecord {
            stamp_ns,
            position,
            odometry_m: num(odometry)?.unwrap_or(f64::NAN),
            ..FrameRecord::at(frames.len(), dir.join(name))
        });
    }
    Ok((frames, skipped))
}
