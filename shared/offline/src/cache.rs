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
//! model's hash and percentiles) — and the version of each step that makes it: the teacher's
//! ([`gcnloc_teacher::Teacher::version`]), the attribute filter's (`gcnloc_canny::VERSION`,
//! …) and the change chain's ([`crate::augment::VERSION`]), so a step changed under the same
//! id never reuses stale descriptors (tests/golden.rs ties each version to its output). An
//! entry lives at `<dir>/<teacher>/<2 hex digits>/<key>.desc` (`<teacher>` the short id:
//! `hog`, `netvlad`, `hog+pca=256`). The file is
//!
//! ```text
//! b"GCNLDSC1" | key (16 bytes) | n (u32 LE) | n × f32 LE | CRC-32 of all before (u32 LE)
//! ```
//!
//! written to a temporary name and renamed, so a reader never sees half an entry. The slow
//! attribute images (segmentation, depth) are kept the same way in their own folder
//! ([`IMAGES`], magic `GCNLIMG1`, n bytes of RGB8), keyed by the pixels they are made from
//! (a changed copy's, changed), the sizes and the maker's settings, not the teacher: every teacher of an eval (a learned teacher's five models, say) reads the
//! images the first one made. An entry
//! that is short, has another magic, another key (a foreign file under this name), a wrong
//! length for the teacher or a bad CRC is counted as bad, recomputed and overwritten —
//! never used.
//!
//! Eval, train and build-map open it from their options (`--cache DIR`, `--no-cache`,
//! `--cache-max-size`) and pass it to what describes frames: a build-map run again after an
//! interruption describes only the frames it had not reached. A hit marks its entry used
//! (its modification time); when a command ends, the least recently used entries are removed
//! until the cache is under its size cap ([`DEFAULT_MAX_SIZE`]); `gcnloc cache info` and
//! `gcnloc cache prune` look at and trim it by hand. The cache only saves time: a folder it
//! cannot make or an entry it cannot write (a full disk) is a warning, never a failed command.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

const MAGIC: &[u8; 8] = b"GCNLDSC1";
const IMAGE_MAGIC: &[u8; 8] = b"GCNLIMG1";

/// The cache folder of the attribute images ([`DescriptorCache::get_image`]), beside the
/// teachers' folders.
pub const IMAGES: &str = "attribute-images";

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
    /// Warned once that an entry could not be written.
    write_warned: std::sync::Once,
}

impl DescriptorCache {
    /// A cache in `dir` (made if missing).
    pub fn open(dir: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("cache {}: {e}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            counts: Counts::default(),
            write_warned: std::sync::Once::new(),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, group: &str, key: &Key) -> PathBuf {
        let h = key.hex();
        self.dir.join(group).join(&h[..2]).join(format!("{h}.desc"))
    }

    /// The descriptor under `key` in `group` (the teacher's short id), if a good entry of
    /// `dim` values is there; a hit marks the entry used.
    pub fn get(&self, group: &str, key: &Key, dim: usize) -> Option<Vec<f32>> {
        let Some(bytes) = self.read(group, key) else {
            self.counts.misses.fetch_add(1, Ordering::Relaxed);
            return None;
        };
        let d = decode(&bytes, key, dim);
        match d {
            Some(_) => self.counts.hits.fetch_add(1, Ordering::Relaxed),
            None => self.counts.bad.fetch_add(1, Ordering::Relaxed),
        };
        d
    }

    /// Stores a descriptor. An entry that cannot be written (a full disk) is warned about
    /// once and otherwise ignored: the cache only saves time.
    pub fn put(&self, group: &str, key: &Key, descriptor: &[f32]) {
        self.write(group, key, &encode(key, descriptor));
    }

    /// An attribute image of `len` bytes under `key` (in [`IMAGES`]), if a good entry is
    /// there: a segmentation or depth image, the slow part of describing, made once for
    /// every teacher that describes it. Not counted in the hits and misses, which are the
    /// descriptors'.
    pub fn get_image(&self, key: &Key, len: usize) -> Option<Vec<u8>> {
        let bytes = self.read(IMAGES, key)?;
        unframe(&bytes, IMAGE_MAGIC, key, len, 1).map(<[u8]>::to_vec)
    }

    /// Stores an attribute image (as [`DescriptorCache::put`]).
    pub fn put_image(&self, key: &Key, image: &[u8]) {
        self.write(IMAGES, key, &frame(IMAGE_MAGIC, key, image.len(), image));
    }

    /// The entry under `key` in `group`, marked used (least recently used goes first when
    /// the cache is trimmed).
    fn read(&self, group: &str, key: &Key) -> Option<Vec<u8>> {
        let path = self.path(group, key);
        let bytes = std::fs::read(&path).ok()?;
        let _ = std::fs::File::options()
            .write(true)
            .open(&path)
            .and_then(|f| f.set_modified(std::time::SystemTime::now()));
        Some(bytes)
    }

    fn write(&self, group: &str, key: &Key, entry: &[u8]) {
        let path = self.path(group, key);
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(path.parent().expect("entries sit in a sub-folder"))?;
            let tmp = path.with_extension(format!(
                "tmp{}-{:?}",
                std::process::id(),
                std::thread::current().id()
            ));
            let written = std::fs::write(&tmp, entry);
            if written.is_err() {
                let _ = std::fs::remove_file(&tmp);
            }
            written?;
            std::fs::rename(&tmp, &path)
        };
        if let Err(e) = write() {
            self.write_warned.call_once(|| {
                eprintln!(
                    "cache: warning: cannot write {}: {e}; going on without caching what is \
                     left (`gcnloc cache prune` frees space)",
                    path.display()
                )
            });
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

/// What a cache folder holds: entries and bytes in all, and per group (teacher).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CacheInfo {
    pub dir: PathBuf,
    pub entries: usize,
    pub bytes: u64,
    /// (group, entries, bytes), by group name; `(other)` for files outside a group folder
    /// (an older cache layout).
    pub groups: Vec<(String, usize, u64)>,
}

/// One entry file found in a cache folder.
struct Entry {
    path: PathBuf,
    group: String,
    bytes: u64,
    used: std::time::SystemTime,
}

/// Every entry file (`*.desc`) under `dir`, with its group: the first folder under `dir`
/// when the entry sits two levels down (`<group>/<hh>/<key>.desc`), else `(other)`.
fn entries(dir: &Path) -> Result<Vec<Entry>, String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let list = std::fs::read_dir(&d).map_err(|e| format!("cache {}: {e}", d.display()))?;
        for item in list.flatten() {
            let Ok(meta) = item.metadata() else { continue };
            let path = item.path();
            if meta.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|x| x == "desc") {
                let parts: Vec<_> = path
                    .strip_prefix(dir)
                    .map(|r| r.components().collect())
                    .unwrap_or_default();
                let group = match parts.len() {
                    3 => parts[0].as_os_str().to_string_lossy().into_owned(),
                    _ => "(other)".to_string(),
                };
                out.push(Entry {
                    path,
                    group,
                    bytes: meta.len(),
                    used: meta.modified().unwrap_or(std::time::UNIX_EPOCH),
                });
            }
        }
    }
    Ok(out)
}

/// What the cache folder `dir` holds.
pub fn info(dir: &Path) -> Result<CacheInfo, String> {
    let all = entries(dir)?;
    let mut groups: std::collections::BTreeMap<String, (usize, u64)> = Default::default();
    for e in &all {
        let g = groups.entry(e.group.clone()).or_default();
        g.0 += 1;
        g.1 += e.bytes;
    }
    Ok(CacheInfo {
        dir: dir.to_path_buf(),
        entries: all.len(),
        bytes: all.iter().map(|e| e.bytes).sum(),
        groups: groups.into_iter().map(|(g, (n, b))| (g, n, b)).collect(),
    })
}

/// What a prune removed and what is left.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Pruned {
    pub removed: usize,
    pub removed_bytes: u64,
    pub left: usize,
    pub left_bytes: u64,
}

/// Removes the least recently used entries under `dir` until at most `max_bytes` are left.
pub fn prune(dir: &Path, max_bytes: u64) -> Result<Pruned, String> {
    let mut all = entries(dir)?;
    let mut total: u64 = all.iter().map(|e| e.bytes).sum();
    all.sort_by_key(|e| e.used);
    let mut p = Pruned::default();
    for e in &all {
        if total <= max_bytes {
            break;
        }
        if std::fs::remove_file(&e.path).is_ok() {
            total -= e.bytes;
            p.removed += 1;
            p.removed_bytes += e.bytes;
        }
    }
    p.left = all.len() - p.removed;
    p.left_bytes = total;
    Ok(p)
}

/// The size a cache is trimmed to when a command ends, unless `--cache-max-size` says: 2 GiB
/// (the descriptors of the two Nordland halves with every attribute and teacher gcnloc eval
/// runs are about 0.9 GB).
pub const DEFAULT_MAX_SIZE: u64 = 2 << 30;

/// Parses a size: bytes, or with K, M, G (powers of 1024; `2G`, `500M`).
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (number, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&t[..i], t[i..].to_ascii_uppercase()),
        None => (t, String::new()),
    };
    let scale: u64 = match unit.trim_end_matches(['B', 'I']) {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => {
            return Err(format!(
                "{s:?} is not a size (bytes, or with K, M, G: 500M, 2G)"
            ))
        }
    };
    let n: f64 = number
        .trim()
        .parse()
        .ok()
        .filter(|n: &f64| n.is_finite() && *n >= 0.0)
        .ok_or_else(|| format!("{s:?} is not a size (bytes, or with K, M, G: 500M, 2G)"))?;
    Ok((n * scale as f64) as u64)
}

/// A size for people: `1.2 GB`, `340 MB`.
pub fn show_size(bytes: u64) -> String {
    let b = bytes as f64;
    match bytes {
        0..1_000_000 => format!("{:.0} kB", b / 1e3),
        1_000_000..1_000_000_000 => format!("{:.0} MB", b / 1e6),
        _ => format!("{:.2} GB", b / 1e9),
    }
}

pub fn encode(key: &Key, descriptor: &[f32]) -> Vec<u8> {
    let payload: Vec<u8> = descriptor.iter().flat_map(|v| v.to_le_bytes()).collect();
    frame(MAGIC, key, descriptor.len(), &payload)
}

/// `magic | key | n (u32 LE) | payload | CRC-32 of all before (u32 LE)`.
fn frame(magic: &[u8; 8], key: &Key, n: usize, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(32 + payload.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&key.0);
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// The payload of an entry framed by [`frame`] with `magic` and `key`, holding `n` values of
/// `width` bytes; None for anything else (short, foreign, damaged).
fn unframe<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    key: &Key,
    n: usize,
    width: usize,
) -> Option<&'a [u8]> {
    let body = 8 + 16 + 4 + n * width;
    if bytes.len() != body + 4 || &bytes[..8] != magic || bytes[8..24] != key.0 {
        return None;
    }
    if u32::from_le_bytes(bytes[24..28].try_into().ok()?) as usize != n {
        return None;
    }
    let crc = u32::from_le_bytes(bytes[body..].try_into().ok()?);
    (crc32fast::hash(&bytes[..body]) == crc).then_some(&bytes[28..body])
}

fn decode(bytes: &[u8], key: &Key, dim: usize) -> Option<Vec<f32>> {
    let d: Vec<f32> = unframe(bytes, MAGIC, key, dim, 4)?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    d.iter().all(|v| v.is_finite()).then_some(d)
}

/// The cache options of the commands that describe frames (eval, train).
#[derive(Debug, Clone, Default)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct CacheArgs {
    /// Keep the teacher's descriptor of every (frame, view) here and reuse it: a second
    /// run, and every pair and row of one, describes each frame once. Keyed by the frame's
    /// pixels and every setting that changes a descriptor; a damaged or foreign entry is
    /// recomputed. Default: $XDG_CACHE_HOME/gcnloc/descriptors (else ~/.cache/…).
    #[cfg_attr(feature = "cli", arg(long, conflicts_with = "no_cache"))]
    pub cache: Option<PathBuf>,
    /// Describe everything afresh, reading and writing no cache.
    #[cfg_attr(feature = "cli", arg(long))]
    pub no_cache: bool,
    /// When the command ends, the least recently used entries are removed until the cache
    /// is at most this big (bytes, or 500M, 2G, …; default 2G).
    #[cfg_attr(feature = "cli", arg(long, value_parser = parse_size))]
    pub cache_max_size: Option<u64>,
}

impl CacheArgs {
    /// The cache the options say (`None` with --no-cache, without a home folder, or when
    /// its folder cannot be made: then a warning says so and the command goes on without).
    pub fn open(&self) -> Option<DescriptorCache> {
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
        match DescriptorCache::open(&dir?) {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!("{e}: warning: describing without a cache");
                None
            }
        }
    }

    /// The size cap (`--cache-max-size`, else [`DEFAULT_MAX_SIZE`]).
    pub fn max_size(&self) -> u64 {
        self.cache_max_size.unwrap_or(DEFAULT_MAX_SIZE)
    }

    /// At the end of a command: trims `cache` to the cap, saying what it removed (a failure
    /// to read the folder is a warning).
    pub fn finish(&self, cache: Option<&DescriptorCache>, command: &str) {
        let Some(c) = cache else { return };
        eprintln!("{command}: cache: {}", c.summary());
        match prune(c.dir(), self.max_size()) {
            Ok(p) if p.removed > 0 => eprintln!(
                "{command}: cache: removed the {} least recently used entries ({}) to stay \
                 under {}",
                p.removed,
                show_size(p.removed_bytes),
                show_size(self.max_size())
            ),
            Ok(_) => {}
            Err(e) => eprintln!("{command}: cache: warning: {e}"),
        }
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
        assert_eq!(c.get("hog", &key, 3), None);
        c.put("hog", &key, &[1.0, 2.5, -3.0]);
        assert_eq!(c.get("hog", &key, 3), Some(vec![1.0, 2.5, -3.0]));
        // Another teacher's length: bad.
        assert_eq!(c.get("hog", &key, 4), None);
        // A flipped bit: bad.
        let path = c.path("hog", &key);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[30] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(c.get("hog", &key, 3), None);
        // Another key's entry under this name: bad.
        std::fs::write(&path, encode(&Key::of(&[b"other"]), &[1.0, 2.5, -3.0])).unwrap();
        assert_eq!(c.get("hog", &key, 3), None);
        assert_eq!(c.counts.hits.load(Ordering::Relaxed), 1);
        assert_eq!(c.counts.misses.load(Ordering::Relaxed), 1);
        assert_eq!(c.counts.bad.load(Ordering::Relaxed), 3);
        // An attribute image: its own folder and magic, refused at another length, flipped
        // or as a descriptor entry; not counted with the descriptors.
        let image = [7u8, 0, 255, 9, 9, 9];
        assert_eq!(c.get_image(&key, 6), None);
        c.put_image(&key, &image);
        assert_eq!(c.get_image(&key, 6).as_deref(), Some(&image[..]));
        assert_eq!(c.get_image(&key, 3), None);
        let path = c.path(IMAGES, &key);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[29] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(c.get_image(&key, 6), None);
        std::fs::write(&path, encode(&key, &[1.0, 2.0])).unwrap();
        assert_eq!(c.get_image(&key, 8), None);
        assert_eq!(c.counts.hits.load(Ordering::Relaxed), 1);
        assert_eq!(c.counts.misses.load(Ordering::Relaxed), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn info_counts_by_teacher_and_prune_removes_the_least_recently_used_first() {
        let dir = std::env::temp_dir().join(format!("gcnloc-cache-prune-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let c = DescriptorCache::open(&dir).unwrap();
        let keys: Vec<Key> = (0..4u8).map(|i| Key::of(&[&[i]])).collect();
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        for (i, k) in keys.iter().enumerate() {
            c.put(if i < 3 { "hog" } else { "netvlad" }, k, &[i as f32; 10]);
            // Entries 0..3 written an hour ago, in order; entry 3 now.
            let when = old + std::time::Duration::from_secs(i as u64);
            if i < 3 {
                std::fs::File::options()
                    .write(true)
                    .open(c.path("hog", k))
                    .unwrap()
                    .set_modified(when)
                    .unwrap();
            }
        }
        // Reading entry 0 makes it the most recently used of the three.
        assert!(c.get("hog", &keys[0], 10).is_some());
        std::fs::write(dir.join("stray.desc"), b"x").unwrap();
        let i = info(&dir).unwrap();
        let entry = encode(&keys[0], &[0.0; 10]).len() as u64;
        assert_eq!(i.entries, 5);
        assert_eq!(
            i.groups,
            vec![
                ("(other)".to_string(), 1, 1),
                ("hog".to_string(), 3, 3 * entry),
                ("netvlad".to_string(), 1, entry)
            ]
        );
        // Room for two entries and the stray byte (its time now, not old): 1 and 2, the least
        // recently used, go; 0 (just read), 3 and the stray file stay.
        let p = prune(&dir, 2 * entry + 1).unwrap();
        assert_eq!((p.removed, p.left), (2, 3), "{p:?}");
        assert!(!c.path("hog", &keys[1]).exists() && !c.path("hog", &keys[2]).exists());
        assert!(c.path("hog", &keys[0]).exists() && c.path("netvlad", &keys[3]).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sizes_parse_with_units_and_bad_ones_are_named() {
        assert_eq!(parse_size("2G").unwrap(), 2 << 30);
        assert_eq!(parse_size("500M").unwrap(), 500 << 20);
        assert_eq!(parse_size("1.5k").unwrap(), 1536);
        assert_eq!(parse_size("123").unwrap(), 123);
        assert_eq!(parse_size("2GiB").unwrap(), 2 << 30);
        let e = parse_size("lots").unwrap_err();
        assert!(e.contains("\"lots\" is not a size"), "{e}");
        assert!(parse_size("-1G").is_err());
    }
}
