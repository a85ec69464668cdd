//! The descriptor cache of `gcnloc eval` (`--cache DIR`, `--no-cache`): one file per (frame,
//! view) holding the teacher's descriptor, so a second eval — and every row and pair of one
//! eval — reuses what the first computed instead of making the attribute images and
//! describing them again.
//!
//! An entry's key is a 128-bit hash of everything that changes the descriptor: the frame's
//! decoded pixels (so a changed file, or a changed crop, misses), the change applied to it
//! and its seed (the default student's augmented map frames), the view (attribute or SVSL box), the
//! teacher's full id and its fitted state, and the settings of the attribute's maker (Canny
//! thresholds; the segmentation's working size and a hash of its model file; the depth
//! model's hash and percentiles). The file is
//!
//! ```text
//! b"GCNLDSC1" | key (16 bytes) | n (u32 LE) | n × f32 LE | CRC-32 of all before (u32 LE)
//! ```
//!
//! written to a temporary name and renamed, so a reader never sees half an entry. An entry
//! that is short, has another magic, another key (a foreign file under this name), a wrong
//! length for the teacher or a bad CRC is counted as bad, recomputed and overwritten —
//! never used.
//!
//! Eval, train and build-map open it from their options (`--cache DIR`, `--no-cache`) and
//! pass it to what describes frames: a build-map run again after an interruption describes
//! only the frames it had not reached.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

const MAGIC: &[u8; 8] = b"GCNLDSC1";

/// A 128-bit cache key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Key([u8; 16]);

impl Key {
    /// The key of `parts`, hashed in order (two SipHash passes with different prefixes).
    pub fn of(parts: &[&[u8]]) -> Self {
        let half = |prefix: u8| {
            let mut h = std::hash::DefaultHasher::new();
            prefix.hash(&mut h);
            for p in parts {
                p.hash(&mut h);
            }
            h.finish()
        };
        let mut k = [0u8; 16];
        k[..8].copy_from_slice(&half(0x5a).to_le_bytes());
        k[8..].copy_from_slice(&half(0xa5).to_le_bytes());
        Key(k)
    }

    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Hits, misses and bad entries since the process started.
#[derive(Debug, Default)]
pub struct Counts {
    pub hits: AtomicUsize,
    pub misses: AtomicUsize,
    pub bad: AtomicUsize,
}

pub struct DescriptorCache {
    dir: PathBuf,
    pub counts: Counts,
}

impl DescriptorCache {
    /// A cache in `dir` (made if missing).
    pub fn open(dir: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("cache {}: {e}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            counts: Counts::default(),
        })
    }

    fn path(&self, key: &Key) -> PathBuf {
        let h = key.hex();
        self.dir.join(&h[..2]).join(format!("{h}.desc"))
    }

    /// The descriptor under `key`, if a good entry of `dim` values is there.
    pub fn get(&self, key: &Key, dim: usize) -> Option<Vec<f32>> {
        let bytes = match std::fs::read(self.path(key)) {
            Ok(b) => b,
            Err(_) => {
                self.counts.misses.fetch_add(1, Ordering::Relaxed);
                return None;
            }
        };
        match decode(&bytes, key, dim) {
            Some(d) => {
                self.counts.hits.fetch_add(1, Ordering::Relaxed);
                Some(d)
            }
            None => {
                self.counts.bad.fetch_add(1, Ordering::Relaxed);
                None
            }
        }
    }

    /// Stores a descriptor (errors are reported once and otherwise ignored: the cache only
    /// saves time).
    pub fn put(&self, key: &Key, descriptor: &[f32]) {
        let path = self.path(key);
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(path.parent().expect("entries sit in a sub-folder"))?;
            let tmp = path.with_extension(format!(
                "tmp{}-{:?}",
                std::process::id(),
                std::thread::current().id()
            ));
            std::fs::write(&tmp, encode(key, descriptor))?;
            std::fs::rename(&tmp, &path)
        };
        if let Err(e) = write() {
            static ONCE: std::sync::Once = std::sync::Once::new();
            ONCE.call_once(|| eprintln!("cache: cannot write {}: {e}", path.display()));
        }
    }

    /// The counts and the folder, for a JSON report.
    pub fn report(&self) -> serde_json::Value {
        serde_json::json!({
            "dir": self.dir.display().to_string(),
            "hits": self.counts.hits.load(Ordering::Relaxed),
            "misses": self.counts.misses.load(Ordering::Relaxed),
            "bad": self.counts.bad.load(Ordering::Relaxed),
        })
    }

    pub fn summary(&self) -> String {
        format!(
            "{} hits, {} misses, {} bad entries recomputed ({})",
            self.counts.hits.load(Ordering::Relaxed),
            self.counts.misses.load(Ordering::Relaxed),
            self.counts.bad.load(Ordering::Relaxed),
            self.dir.display()
        )
    }
}

pub fn encode(key: &Key, descriptor: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(32 + descriptor.len() * 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&key.0);
    out.extend_from_slice(&(descriptor.len() as u32).to_le_bytes());
    for v in descriptor {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

fn decode(bytes: &[u8], key: &Key, dim: usize) -> Option<Vec<f32>> {
    let body = 8 + 16 + 4 + dim * 4;
    if bytes.len() != body + 4 || &bytes[..8] != MAGIC || bytes[8..24] != key.0 {
        return None;
    }
    if u32::from_le_bytes(bytes[24..28].try_into().ok()?) as usize != dim {
        return None;
    }
    let crc = u32::from_le_bytes(bytes[body..].try_into().ok()?);
    if crc32fast::hash(&bytes[..body]) != crc {
        return None;
    }
    let d: Vec<f32> = bytes[28..body]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    d.iter().all(|v| v.is_finite()).then_some(d)
}

/// The cache options of the commands that describe frames (eval, train).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CacheArgs {
    /// Keep the teacher's descriptor of every (frame, view) here and reuse it: a second
    /// run, and every pair and row of one, describes each frame once. Keyed by the frame's
    /// pixels and every setting that changes a descriptor; a damaged or foreign entry is
    /// recomputed. Default: $XDG_CACHE_HOME/gcnloc/descriptors (else ~/.cache/…).
    #[arg(long, conflicts_with = "no_cache")]
    pub cache: Option<PathBuf>,
    /// Describe everything afresh, reading and writing no cache.
    #[arg(long)]
    pub no_cache: bool,
}

impl CacheArgs {
    /// The cache the options say (`None` with --no-cache, or without a home folder).
    pub fn open(&self) -> Result<Option<DescriptorCache>, String> {
        let dir = match (&self.cache, self.no_cache) {
            (_, true) => None,
            (Some(d), false) => Some(d.clone()),
            (None, false) => {
                let d = default_dir();
                if d.is_none() {
                    eprintln!("no $XDG_CACHE_HOME or $HOME: describing without a cache");
                }
                d
            }
        };
        dir.map(|d| DescriptorCache::open(&d)).transpose()
    }
}

/// The default cache folder: `$XDG_CACHE_HOME/gcnloc/descriptors`, else
/// `$HOME/.cache/gcnloc/descriptors`.
pub fn default_dir() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("gcnloc").join("descriptors"))
}

/// A hash of a file's bytes (a model file, in keys), as 16 hex digits.
pub fn file_hash(path: &Path) -> Result<String, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let k = Key::of(&[&bytes]);
    Ok(k.hex()[..16].to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_good_entry_round_trips_and_a_damaged_one_is_refused() {
        let dir = std::env::temp_dir().join(format!("gcnloc-cache-unit-{}", std::process::id()));
        let c = DescriptorCache::open(&dir).unwrap();
        let key = Key::of(&[b"frame", b"rgb"]);
        assert_ne!(key, Key::of(&[b"frame", b"canny"]));
        assert_ne!(Key::of(&[b"ab", b"c"]), Key::of(&[b"a", b"bc"]));
        assert_eq!(c.get(&key, 3), None);
        c.put(&key, &[1.0, 2.5, -3.0]);
        assert_eq!(c.get(&key, 3), Some(vec![1.0, 2.5, -3.0]));
        // Another teacher's length: bad.
        assert_eq!(c.get(&key, 4), None);
        // A flipped bit: bad.
        let path = c.path(&key);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[30] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(c.get(&key, 3), None);
        // Another key's entry under this name: bad.
        std::fs::write(&path, encode(&Key::of(&[b"other"]), &[1.0, 2.5, -3.0])).unwrap();
        assert_eq!(c.get(&key, 3), None);
        assert_eq!(c.counts.hits.load(Ordering::Relaxed), 1);
        assert_eq!(c.counts.misses.load(Ordering::Relaxed), 1);
        assert_eq!(c.counts.bad.load(Ordering::Relaxed), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
