//! A ROS 2 bag as a dataset: `rosbag2:<bag folder | .mcap | .db3>[,image=<topic>][,gps=<topic> |
//! odom=<topic>]`.
//!
//! The images of one topic of a rosbag2 bag stored as MCAP (profile `ros2`, schemas
//! `ros2msg`, messages `cdr`: what `ros2 bag record` writes since Iron) or sqlite3 (`.db3`,
//! Humble's default; read through the system's libsqlite3): `sensor_msgs/msg/Image`
//! (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`, and the four `bayer_*8` demosaiced as RobotCar's
//! are) or
//! `sensor_msgs/msg/CompressedImage` (JPEG, PNG). Each frame is placed at its header's stamp
//! (the message's log time when the stamp is zero) on the positions of a
//! `sensor_msgs/msg/NavSatFix` topic (linear between the fixes around it; frames outside the
//! fixes' span are skipped and counted) or travels along a `nav_msgs/msg/Odometry` topic (its
//! distance along the odometry's path, no latitude/longitude). The topics are named by the
//! options, or found when the bag has one of the kind; a bag with several image topics and
//! none named is refused listing them with their types and counts.
//!
//! As for `video:`, the frames are written once as PNG into a cache folder
//! (`$XDG_CACHE_HOME/gcnloc/rosbag2/<name>-<key>`, the key hashing the bag's files as they are
//! on disk and the options), so that every reader of a dataset reads files. A truncated or
//! damaged bag, a message that does not decode, an unknown encoding: an error naming the bag,
//! the topic and the message, and nothing left in the cache.

use super::{extracted, odometry_from_positions, DatasetError, FrameReader, FrameRecord, Skipped};
use crate::geo::LatLon;
use crate::ros2::msg::{
    decode_fix, decode_image, decode_odometry, COMPRESSED_IMAGE, IMAGE, NAV_SAT_FIX, ODOMETRY,
};
use crate::track::Track;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The options of a `rosbag2:` spec.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rosbag2Options {
    pub image: Option<String>,
    pub gps: Option<String>,
    pub odom: Option<String>,
}

/// What frames without a position were outside of.
const POSITIONS_SPAN: &str = "the positions' time span";

impl Rosbag2Options {
    pub fn parse(options: &[&str]) -> Result<Self, String> {
        let mut o = Self::default();
        for opt in options {
            let (key, value) = opt.split_once('=').unwrap_or((opt, ""));
            let slot = match key {
                "image" => &mut o.image,
                "gps" => &mut o.gps,
                "odom" => &mut o.odom,
                _ => {
                    return Err(format!(
                        "unknown rosbag2 option {opt:?} (image=<topic>, gps=<topic>, odom=<topic>)"
                    ))
                }
            };
            if value.is_empty() {
                return Err(format!("{key}= needs a topic name"));
            }
            *slot = Some(value.to_string());
        }
        if o.gps.is_some() && o.odom.is_some() {
            return Err("gps= and odom= place the frames two ways: give one".into());
        }
        Ok(o)
    }
}

/// The MCAP files of a bag: the file itself, or a bag folder's `.mcap` files in name order.
fn bag_files(path: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    if !path.exists() {
        return Err(DatasetError::NotFound(path.to_path_buf()));
    }
    if path.is_file() {
        return match path.extension().and_then(|e| e.to_str()) {
            Some("mcap" | "db3") => Ok(vec![path.to_path_buf()]),
            _ => Err(DatasetError::Invalid {
                path: path.to_path_buf(),
                reason: "not a bag: give its folder, its .mcap or its .db3".into(),
            }),
        };
    }
    let files = super::list_dir(path)?;
    let of = |ext: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = files
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == ext))
            .cloned()
            .collect();
        v.sort();
        v
    };
    let (mcap, db3) = (of("mcap"), of("db3"));
    match (mcap.is_empty(), db3.is_empty()) {
        (false, true) => Ok(mcap),
        (true, false) => Ok(db3),
        (false, false) => Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            reason: "the folder holds both .mcap and .db3 files: give the bag file to read".into(),
        }),
        (true, true) => Err(DatasetError::Empty {
            path: path.to_path_buf(),
            what: "bag files (.mcap, .db3)",
        }),
    }
}

/// What takes each message of a bag: its topic, type, log time (ns) and CDR bytes; whether
/// to go on reading.
pub type OnMessage<'f> = dyn FnMut(&str, &str, u64, &[u8]) -> Result<bool, String> + 'f;

/// Every message of the bag's files in order, to `each`.
fn each_message(files: &[PathBuf], each: &mut OnMessage<'_>) -> Result<(), DatasetError> {
    for file in files {
        if file.extension().is_some_and(|e| e == "db3") {
            each_sqlite_message(file, each)?;
            continue;
        }
        let f = std::fs::File::open(file).map_err(DatasetError::read(file))?;
        let reader = mcap::io::MessageReader::new(std::io::BufReader::with_capacity(1 << 20, f));
        for (n, m) in reader.enumerate() {
            let invalid = |reason: String| DatasetError::Invalid {
                path: file.clone(),
                reason,
            };
            let m = m.map_err(|e| match e {
                mcap::McapError::UnsupportedCompression(c) => invalid(format!(
                    "its chunks are {c}-compressed, which this build does not read (the \
                     `gcnloc` crate's default `zstd` feature reads zstd)"
                )),
                e => invalid(format!(
                    "after {n} messages: {e} (a truncated or damaged bag)"
                )),
            })?;
            let schema = m.channel.schema.as_ref();
            let type_name = schema.map_or("", |s| s.name.as_str());
            if m.channel.message_encoding != "cdr" {
                continue;
            }
            let go_on =
                each(&m.channel.topic, type_name, m.log_time, &m.data).map_err(|reason| {
                    invalid(format!("message {n} on {}: {reason}", m.channel.topic))
                })?;
            if !go_on {
                return Ok(());
            }
        }
    }
    Ok(())
}

/// Every message of a bag file stored as sqlite3 (rosbag2's `topics` and `messages` tables,
/// Humble's default storage), in time order, to `each`.
fn each_sqlite_message(file: &Path, each: &mut OnMessage<'_>) -> Result<(), DatasetError> {
    let invalid = |reason: String| DatasetError::Invalid {
        path: file.to_path_buf(),
        reason,
    };
    let sql = |e: rusqlite::Error| invalid(format!("not a readable rosbag2 sqlite3 file: {e}"));
    let db =
        rusqlite::Connection::open_with_flags(file, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .map_err(sql)?;
    let mut topics: BTreeMap<i64, (String, String, String)> = BTreeMap::new();
    let mut q = db
        .prepare("SELECT id, name, type, serialization_format FROM topics")
        .map_err(sql)?;
    let rows = q
        .query_map([], |r| {
            Ok((r.get::<_, i64>(0)?, (r.get(1)?, r.get(2)?, r.get(3)?)))
        })
        .map_err(sql)?;
    for row in rows {
        let (id, topic) = row.map_err(sql)?;
        topics.insert(id, topic);
    }
    let mut q = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(sql)?;
    let mut rows = q.query([]).map_err(sql)?;
    let mut n = 0u64;
    while let Some(row) = rows.next().map_err(sql)? {
        let (id, stamp): (i64, i64) = (row.get(0).map_err(sql)?, row.get(1).map_err(sql)?);
        let data = row
            .get_ref(2)
            .map_err(sql)?
            .as_blob()
            .map_err(|e| sql(e.into()))?;
        let Some((topic, type_name, format)) = topics.get(&id) else {
            return Err(invalid(format!(
                "message {n} names topic id {id}, which is not in its topics table"
            )));
        };
        if format == "cdr" {
            let go_on = each(topic, type_name, stamp.max(0) as u64, data)
                .map_err(|reason| invalid(format!("message {n} on {topic}: {reason}")))?;
            if !go_on {
                return Ok(());
            }
        }
        n += 1;
    }
    Ok(())
}

pub struct Rosbag2Dataset {
    spec: String,
    frames: Vec<FrameRecord>,
    skipped: Vec<Skipped>,
}

/// A ROS 2 bag opened for reading its messages in order: its files, and its topics with
/// their types and message counts (one pass over it).
pub struct Bag {
    path: PathBuf,
    files: Vec<PathBuf>,
    pub topics: BTreeMap<String, (String, u64)>,
}

impl Bag {
    /// The bag at `path` (a folder, an `.mcap` or a `.db3`).
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let files = bag_files(path)?;
        let mut topics: BTreeMap<String, (String, u64)> = BTreeMap::new();
        each_message(&files, &mut |topic, type_name, _, _| {
            let entry = topics
                .entry(topic.to_string())
                .or_insert_with(|| (type_name.to_string(), 0));
            entry.1 += 1;
            Ok(true)
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            files,
            topics,
        })
    }

    /// Its image topic (`Image` or `CompressedImage`): `named` (`how` says how a user names
    /// one), or its only one; an error listing them when there are several or none.
    pub fn image_topic(&self, named: Option<&str>, how: &str) -> Result<String, DatasetError> {
        image_topic(named, how, &self.topics, &self.path)
    }

    /// Every message in order, to `each` (topic, type, log time ns, CDR).
    pub fn each_message(&self, each: &mut OnMessage<'_>) -> Result<(), DatasetError> {
        each_message(&self.files, each)
    }
}

/// The image topic `named`, or the bag's only one (a gcnloc recording's camera frames,
/// `/gcnloc/frame/rgb`, among its attribute images), or an error listing them.
fn image_topic(
    named: Option<&str>,
    how: &str,
    topics: &BTreeMap<String, (String, u64)>,
    bag: &Path,
) -> Result<String, DatasetError> {
    let types = [IMAGE, COMPRESSED_IMAGE];
    // A gcnloc recording (`--format ros2`) holds its attribute images beside the camera's.
    let camera = crate::ros2::CAMERA_TOPIC;
    if named.is_none() && topics.get(camera).is_some_and(|(t, _)| t == IMAGE) {
        return Ok(camera.to_string());
    }
    pick_as(named, ("image", how), &types, topics, bag)?.ok_or_else(|| DatasetError::Invalid {
        path: bag.to_path_buf(),
        reason: format!(
            "no {IMAGE} or {COMPRESSED_IMAGE} topic; the bag has: {}",
            topics
                .iter()
                .map(|(n, (t, c))| format!("{n} ({t}, {c} messages)"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    })
}

/// The topic of `kind` a spec names, or the bag's only topic of one of `types`.
fn pick(
    named: Option<&str>,
    kind: &str,
    types: &[&str],
    topics: &BTreeMap<String, (String, u64)>,
    bag: &Path,
) -> Result<Option<String>, DatasetError> {
    pick_as(
        named,
        (kind, &format!("{kind}=<topic>")),
        types,
        topics,
        bag,
    )
}

/// [`pick`], the way to name a topic said as `how` (`image=<topic>`, `--image-topic T`).
fn pick_as(
    named: Option<&str>,
    (kind, how): (&str, &str),
    types: &[&str],
    topics: &BTreeMap<String, (String, u64)>,
    bag: &Path,
) -> Result<Option<String>, DatasetError> {
    let invalid = |reason: String| DatasetError::Invalid {
        path: bag.to_path_buf(),
        reason,
    };
    let listed = |only: bool| -> String {
        topics
            .iter()
            .filter(|(_, (t, _))| !only || types.contains(&t.as_str()))
            .map(|(name, (t, n))| format!("{name} ({t}, {n} messages)"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(name) = named {
        return match topics.get(name) {
            Some((t, _)) if types.contains(&t.as_str()) => Ok(Some(name.to_string())),
            Some((t, _)) => Err(invalid(format!(
                "{kind} topic {name} is a {t}, not a {}",
                types.join(" or ")
            ))),
            None => Err(invalid(format!(
                "no topic {name} in the bag; it has: {}",
                listed(false)
            ))),
        };
    }
    let found: Vec<&String> = topics
        .iter()
        .filter(|(_, (t, _))| types.contains(&t.as_str()))
        .map(|(name, _)| name)
        .collect();
    match found.as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(one.to_string())),
        _ => Err(invalid(format!(
            "{} {kind} topics and none named ({how}): {}",
            found.len(),
            listed(true)
        ))),
    }
}

impl Rosbag2Dataset {
    pub fn open(spec: &str, bag: &Path, options: &[&str]) -> Result<Self, DatasetError> {
        let o = Rosbag2Options::parse(options).map_err(|reason| DatasetError::BadOption {
            spec: spec.to_string(),
            reason,
        })?;
        let files = bag_files(bag)?;
        // The cache key: the bag's files as they are on disk, and the options.
        let mut h = crc32fast::Hasher::new();
        for f in &files {
            extracted::hash_file(&mut h, f)?;
        }
        h.update(format!("{o:?} v1").as_bytes());
        let root = extracted::cache_root("rosbag2").ok_or_else(|| DatasetError::Invalid {
            path: bag.to_path_buf(),
            reason: "no $XDG_CACHE_HOME or $HOME for the bag's frames".into(),
        })?;
        let name = bag.file_stem().and_then(|n| n.to_str()).unwrap_or("bag");
        let dir = root.join(format!("{name}-{:08x}", h.finalize()));
        let index = dir.join("frames.csv");
        let (frames, skipped) = match std::fs::read_to_string(&index) {
            Ok(text) => {
                let (mut frames, skipped) =
                    extracted::read_index(&dir, &index, &text, POSITIONS_SPAN)?;
                if frames.iter().any(|f| f.position.is_some()) {
                    odometry_from_positions(&mut frames);
                }
                (frames, skipped)
            }
            Err(_) => {
                let extracted = extract(bag, &files, &o, &dir, &index);
                if extracted.is_err() {
                    let _ = std::fs::remove_dir_all(&dir);
                }
                extracted?
            }
        };
        if frames.is_empty() {
            return Err(DatasetError::Invalid {
                path: bag.to_path_buf(),
                reason: "no frame of the image topic is inside the positions' time span".into(),
            });
        }
        Ok(Self {
            spec: spec.to_string(),
            frames,
            skipped,
        })
    }
}

/// Where the frames are: a track of fixes, or odometry's (stamp, distance along its path).
enum Placement {
    Fixes(Track),
    Odometry(Vec<(u64, f64)>),
    None,
}

impl Placement {
    /// The frame's position and distance along the route at `t` (None: outside the span).
    fn at(&self, t: u64) -> Option<(Option<LatLon>, f64)> {
        match self {
            Placement::Fixes(track) => track.at(t).map(|p| (Some(p), f64::NAN)),
            Placement::Odometry(path) => {
                let (first, last) = (path.first()?.0, path.last()?.0);
                if t < first || t > last {
                    return None;
                }
                let i = path.partition_point(|p| p.0 <= t);
                let (t1, d1) = path[i.saturating_sub(1)];
                let Some(&(t2, d2)) = path.get(i) else {
                    return Some((None, d1));
                };
                Some((None, d1 + (t - t1) as f64 / (t2 - t1) as f64 * (d2 - d1)))
            }
            Placement::None => Some((None, f64::NAN)),
        }
    }
}

/// Reads the bag twice: its topics and positions, then the images of the image topic, each
/// written as PNG into `dir`; the index is written last (a folder without one is an
/// extraction cut short: done again).
fn extract(
    bag: &Path,
    files: &[PathBuf],
    o: &Rosbag2Options,
    dir: &Path,
    index: &Path,
) -> Result<(Vec<FrameRecord>, Vec<Skipped>), DatasetError> {
    let topics = Bag::open(bag)?.topics;
    let image = image_topic(o.image.as_deref(), "image=<topic>", &topics, bag)?;
    let gps = match &o.odom {
        Some(_) => None,
        None => pick(o.gps.as_deref(), "gps", &[NAV_SAT_FIX], &topics, bag)?,
    };
    let odom = match &gps {
        Some(_) => None,
        None => pick(o.odom.as_deref(), "odom", &[ODOMETRY], &topics, bag)?,
    };
    // Pass 1: the positions.
    let (mut fixes, mut odometry) = (Vec::new(), Vec::new());
    each_message(files, &mut |topic, _, _, cdr| {
        if Some(topic) == gps.as_deref() {
            if let Some(fix) = decode_fix(cdr)? {
                fixes.push(fix);
            }
        } else if Some(topic) == odom.as_deref() {
            odometry.push(decode_odometry(cdr)?);
        }
        Ok(true)
    })?;
    let placement = match (&gps, &odom) {
        (Some(topic), _) => {
            fixes.sort_by_key(|f| f.0);
            fixes.dedup_by_key(|f| f.0);
            if fixes.len() < 2 {
                return Err(DatasetError::Invalid {
                    path: bag.to_path_buf(),
                    reason: format!("{topic} has {} fixes: not a route", fixes.len()),
                });
            }
            Placement::Fixes(Track { fixes })
        }
        (None, Some(_)) => {
            odometry.sort_by_key(|p| p.0);
            odometry.dedup_by_key(|p| p.0);
            let mut path = Vec::with_capacity(odometry.len());
            let mut travelled = 0.0;
            for (i, &(t, x, y)) in odometry.iter().enumerate() {
                if i > 0 {
                    let (_, px, py) = odometry[i - 1];
                    travelled += ((x - px).powi(2) + (y - py).powi(2)).sqrt();
                }
                path.push((t, travelled));
            }
            Placement::Odometry(path)
        }
        (None, None) => Placement::None,
    };
    // Pass 2: the images.
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).map_err(DatasetError::read(dir))?;
    let (mut frames, mut skipped) = (Vec::new(), Vec::new());
    let mut text = String::from(extracted::INDEX_HEADER);
    let (mut outside, mut failed) = (0u64, None::<String>);
    // The image's number among its topic's messages.
    let mut number = 0u64;
    each_message(files, &mut |topic, type_name, log_time, cdr| {
        if topic != image || failed.is_some() {
            return Ok(true);
        }
        let n = number;
        number += 1;
        let img = decode_image(type_name, cdr)?;
        let stamp = match img.stamp_ns {
            0 => log_time,
            s => s,
        };
        let Some((position, odometry_m)) = placement.at(stamp) else {
            outside += 1;
            return Ok(true);
        };
        let png = dir.join(format!("{:07}.png", frames.len()));
        if let Err(e) = img.rgb.save(&png) {
            failed = Some(format!("{}: {e}", png.display()));
            return Ok(true);
        }
        let record = FrameRecord {
            stamp_ns: Some(stamp),
            position,
            odometry_m,
            ..FrameRecord::at(frames.len(), png)
        };
        text += &extracted::index_line(&record, n);
        frames.push(record);
        Ok(true)
    })?;
    if let Some(reason) = failed {
        return Err(DatasetError::Invalid {
            path: dir.to_path_buf(),
            reason,
        });
    }
    if matches!(placement, Placement::Fixes(_)) {
        odometry_from_positions(&mut frames);
    }
    extracted::finish_index(
        index,
        text,
        !frames.is_empty(),
        (outside, POSITIONS_SPAN),
        format!("{} {image}", bag.display()),
        &mut skipped,
    )?;
    Ok((frames, skipped))
}

impl FrameReader for Rosbag2Dataset {
    fn describe(&self) -> String {
        self.spec.clone()
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
    fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_checked_and_name_what_is_wrong() {
        let o = Rosbag2Options::parse(&["image=/cam", "gps=/fix"]).unwrap();
        assert_eq!(
            (o.image.as_deref(), o.gps.as_deref(), o.odom),
            (Some("/cam"), Some("/fix"), None)
        );
        for (opts, want) in [
            (vec!["gps=/a", "odom=/b"], "give one"),
            (vec!["image="], "needs a topic"),
            (vec!["speed=3"], "speed=3"),
        ] {
            let e = Rosbag2Options::parse(&opts).unwrap_err();
            assert!(e.contains(want), "{opts:?}: {e}");
        }
    }
}
