//! A GPS track: positions by time, from a GPX file, NMEA sentences or a CSV of
//! `time,latitude,longitude`, and the position at any time inside it (linear between the two
//! fixes around it). What a camera's or a video's frames are placed by when all that is known
//! of them is when they were taken (`gcnloc-source --camera … --track`).
//!
//! ```
//! use gcnloc_truth::track::{parse_iso8601_ns, Track};
//! let gpx = r#"<gpx><trk><trkseg>
//!   <trkpt lat="63.0" lon="10.0"><time>2026-06-01T10:00:00Z</time></trkpt>
//!   <trkpt lat="63.001" lon="10.0"><time>2026-06-01T10:00:10Z</time></trkpt>
//! </trkseg></trk></gpx>"#;
//! let t = Track::parse("drive.gpx", gpx).unwrap();
//! let mid = t.at(parse_iso8601_ns("2026-06-01T10:00:05Z").unwrap()).unwrap();
//! assert!((mid.latitude - 63.0005).abs() < 1e-12);
//! assert!(t.at(parse_iso8601_ns("2026-06-01T10:00:11Z").unwrap()).is_none());
//! ```

use crate::geo::LatLon;

/// Fixes sorted by time.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// (ns since the Unix epoch, position), strictly increasing in time.
    pub fixes: Vec<(u64, LatLon)>,
}

/// A track that cannot be read: the file and line (0 for the whole file) and why.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{file}{}: {reason}", if *.line > 0 { format!(", line {}", .line) } else { String::new() })]
pub struct TrackError {
    pub file: String,
    pub line: usize,
    pub reason: String,
}

impl TrackError {
    fn at(file: &str, line: usize, reason: String) -> Self {
        Self {
            file: file.into(),
            line,
            reason,
        }
    }
}

impl Track {
    /// Reads the track file `path`: GPX (`.gpx`), NMEA (`.nmea`, `.log`, or text of `$`
    /// sentences) or CSV (`time,latitude,longitude`; time in ISO 8601 or seconds since the
    /// Unix epoch).
    pub fn read(path: &std::path::Path) -> Result<Self, TrackError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| TrackError {
            file: name.clone(),
            line: 0,
            reason: e.to_string(),
        })?;
        Self::parse(&name, &text)
    }

    /// Parses `text`, of the format `name`'s extension says (else by its first character).
    pub fn parse(name: &str, text: &str) -> Result<Self, TrackError> {
        let lower = name.to_ascii_lowercase();
        let first = text.trim_start().chars().next();
        let fixes = if lower.ends_with(".gpx") || first == Some('<') {
            parse_gpx(name, text)?
        } else if lower.ends_with(".nmea") || first == Some('$') {
            parse_nmea(name, text)?
        } else {
            parse_csv(name, text)?
        };
        Self::from_fixes(name, fixes)
    }

    fn from_fixes(name: &str, mut fixes: Vec<(u64, LatLon)>) -> Result<Self, TrackError> {
        if fixes.len() < 2 {
            return Err(TrackError {
                file: name.into(),
                line: 0,
                reason: format!("{} timed positions; a track needs at least 2", fixes.len()),
            });
        }
        fixes.sort_by_key(|f| f.0);
        // Two fixes at one time: the first is kept (a receiver's repeat).
        fixes.dedup_by_key(|f| f.0);
        Ok(Self { fixes })
    }

    /// The first and last fix's time, ns.
    pub fn span_ns(&self) -> (u64, u64) {
        (self.fixes[0].0, self.fixes[self.fixes.len() - 1].0)
    }

    /// The position at `t_ns`, linear between the fixes around it; `None` outside the track.
    pub fn at(&self, t_ns: u64) -> Option<LatLon> {
        let (first, last) = self.span_ns();
        if t_ns < first || t_ns > last {
            return None;
        }
        let i = self.fixes.partition_point(|f| f.0 <= t_ns);
        let (t1, p1) = self.fixes[i.saturating_sub(1)];
        let Some(&(t2, p2)) = self.fixes.get(i) else {
            return Some(p1);
        };
        let w = (t_ns - t1) as f64 / (t2 - t1) as f64;
        Some(LatLon::new(
            p1.latitude + w * (p2.latitude - p1.latitude),
            p1.longitude + w * (p2.longitude - p1.longitude),
        ))
    }
}

/// Days from 1970-01-01 to a civil date (Howard Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// `YYYY-MM-DDTHH:MM:SS[.fff…][Z|±HH:MM]` (a space for the `T` too; no zone is UTC) to ns
/// since the Unix epoch.
pub fn parse_iso8601_ns(s: &str) -> Result<u64, String> {
    let bad = || format!("{s:?} is not an ISO 8601 time (2026-06-01T10:00:00Z)");
    let s = s.trim();
    let (date, rest) = s.split_at_checked(10).ok_or_else(bad)?;
    let d: Vec<i64> = date
        .split('-')
        .map(|p| p.parse::<i64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let [year, month, day] = d[..] else {
        return Err(bad());
    };
    let rest = rest
        .strip_prefix('T')
        .or_else(|| rest.strip_prefix(' '))
        .ok_or_else(bad)?;
    let (time, offset_s) = if let Some(t) = rest.strip_suffix('Z') {
        (t, 0i64)
    } else if let Some(at) = rest.rfind(['+', '-']).filter(|&i| i >= 8) {
        let (t, zone) = rest.split_at(at);
        let sign = if zone.starts_with('-') { -1 } else { 1 };
        let z: Vec<i64> = zone[1..]
            .split(':')
            .map(|p| p.parse::<i64>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let (zh, zm) = match z[..] {
            [hm] if zone.len() == 5 => (hm / 100, hm % 100),
            [h] => (h, 0),
            [h, m] => (h, m),
            _ => return Err(bad()),
        };
        (t, sign * (zh * 3600 + zm * 60))
    } else {
        (rest, 0)
    };
    let (hms, frac) = time.split_once('.').unwrap_or((time, ""));
    let t: Vec<i64> = hms
        .split(':')
        .map(|p| p.parse::<i64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let [h, mi, sec] = t[..] else {
        return Err(bad());
    };
    let ok = (1..=12).contains(&month)
        && (1..=31).contains(&day)
        && (0..24).contains(&h)
        && (0..60).contains(&mi)
        && (0..=60).contains(&sec)
        && frac.chars().all(|c| c.is_ascii_digit());
    if !ok {
        return Err(bad());
    }
    let frac_ns: i64 = format!("{frac:0<9}")[..9].parse().map_err(|_| bad())?;
    let secs = days_from_civil(year, month, day) * 86_400 + h * 3600 + mi * 60 + sec - offset_s;
    u64::try_from(secs * 1_000_000_000 + frac_ns).map_err(|_| bad())
}

/// The value of `name="…"` (or `'…'`) in an XML tag's text.
fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let mut at = 0;
    while let Some(i) = tag[at..].find(name) {
        let start = at + i;
        let before_ok = start == 0 || tag.as_bytes()[start - 1].is_ascii_whitespace();
        let rest = tag[start + name.len()..].trim_start();
        if before_ok {
            if let Some(rest) = rest.strip_prefix('=') {
                let rest = rest.trim_start();
                let quote = rest.chars().next()?;
                if quote == '"' || quote == '\'' {
                    let end = rest[1..].find(quote)?;
                    return Some(&rest[1..1 + end]);
                }
            }
        }
        at = start + name.len();
    }
    None
}

/// The line of byte offset `at` in `text` (1-based).
fn line_of(text: &str, at: usize) -> usize {
    text[..at].matches('\n').count() + 1
}

/// GPX 1.0/1.1: every `<trkpt lat=… lon=…>` with its `<time>`; points without a time are
/// refused (a track to align by time needs them).
fn parse_gpx(name: &str, text: &str) -> Result<Vec<(u64, LatLon)>, TrackError> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(i) = text[at..].find("<trkpt") {
        let start = at + i;
        let err = |reason: String| TrackError::at(name, line_of(text, start), reason);
        let tag_end = start
            + text[start..]
                .find('>')
                .ok_or_else(|| err("an unclosed <trkpt".into()))?;
        let tag = &text[start + "<trkpt".len()..tag_end];
        let body_end = if tag.ends_with('/') {
            tag_end
        } else {
            start
                + text[start..]
                    .find("</trkpt>")
                    .ok_or_else(|| err("<trkpt> without </trkpt>".into()))?
        };
        let number = |what: &str| -> Result<f64, TrackError> {
            let v = attribute(tag, what).ok_or_else(|| err(format!("a trkpt without {what}")))?;
            v.trim()
                .parse::<f64>()
                .map_err(|_| err(format!("{what}={v:?} is not a number")))
        };
        let p = LatLon::new(number("lat")?, number("lon")?);
        if !p.is_valid() {
            return Err(err(format!(
                "{}, {} is not a WGS84 position",
                p.latitude, p.longitude
            )));
        }
        let body = &text[tag_end..body_end];
        let time = body
            .find("<time>")
            .and_then(|t| {
                let rest = &body[t + "<time>".len()..];
                rest.find("</time>").map(|e| &rest[..e])
            })
            .ok_or_else(|| {
                err("a trkpt without <time>: a track aligned by time needs one".into())
            })?;
        out.push((parse_iso8601_ns(time).map_err(err)?, p));
        at = body_end.max(tag_end) + 1;
    }
    if out.is_empty() {
        return Err(TrackError {
            file: name.into(),
            line: 0,
            reason: "no <trkpt> in the GPX file".into(),
        });
    }
    Ok(out)
}

/// `ddmm.mmmm` + hemisphere to degrees.
fn nmea_angle(v: &str, hemisphere: &str, degree_digits: usize) -> Option<f64> {
    if v.len() < degree_digits + 2 {
        return None;
    }
    let deg: f64 = v[..degree_digits].parse().ok()?;
    let min: f64 = v[degree_digits..].parse().ok()?;
    let a = deg + min / 60.0;
    match hemisphere {
        "N" | "E" => Some(a),
        "S" | "W" => Some(-a),
        _ => None,
    }
}

/// NMEA 0183: `RMC` sentences (any talker: `$GPRMC`, `$GNRMC`, …) with a valid fix give time,
/// date and position; a sentence whose checksum is wrong is refused naming its line; other
/// sentences are skipped.
fn parse_nmea(name: &str, text: &str) -> Result<Vec<(u64, LatLon)>, TrackError> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        let err = |reason: String| TrackError::at(name, n + 1, reason);
        let Some(sentence) = line.strip_prefix('$') else {
            continue;
        };
        let (body, sum) = match sentence.split_once('*') {
            Some((b, s)) => (b, Some(s)),
            None => (sentence, None),
        };
        if let Some(sum) = sum {
            let want = body.bytes().fold(0u8, |a, b| a ^ b);
            if u8::from_str_radix(sum.trim(), 16).ok() != Some(want) {
                return Err(err(format!(
                    "checksum {sum} does not match (want {want:02X})"
                )));
            }
        }
        let f: Vec<&str> = body.split(',').collect();
        if f[0].len() != 5 || !f[0].ends_with("RMC") {
            continue;
        }
        // RMC: time, status, lat, N/S, lon, E/W, speed, course, date (ddmmyy).
        if f.len() < 10 || f[2] != "A" {
            continue;
        }
        let (time, date) = (f[1], f[9]);
        if time.len() < 6 || date.len() != 6 {
            return Err(err(format!(
                "time {time:?} or date {date:?} is not hhmmss / ddmmyy"
            )));
        }
        let iso = format!(
            "20{}-{}-{}T{}:{}:{}Z",
            &date[4..6],
            &date[2..4],
            &date[0..2],
            &time[0..2],
            &time[2..4],
            &time[4..]
        );
        let t = parse_iso8601_ns(&iso).map_err(err)?;
        let lat = nmea_angle(f[3], f[4], 2)
            .ok_or_else(|| err(format!("latitude {:?} {:?}", f[3], f[4])))?;
        let lon = nmea_angle(f[5], f[6], 3)
            .ok_or_else(|| err(format!("longitude {:?} {:?}", f[5], f[6])))?;
        out.push((t, LatLon::new(lat, lon)));
    }
    Ok(out)
}

/// `time,latitude,longitude` per line (a header line allowed); time in ISO 8601 or seconds
/// since the Unix epoch.
fn parse_csv(name: &str, text: &str) -> Result<Vec<(u64, LatLon)>, TrackError> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        let err = |reason: String| TrackError::at(name, n + 1, reason);
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if n == 0 && f.get(1).is_some_and(|x| x.eq_ignore_ascii_case("latitude")) {
            continue;
        }
        let [time, lat, lon] = f[..] else {
            return Err(err(format!(
                "expected time,latitude,longitude, found {} fields",
                f.len()
            )));
        };
        let t = match time.parse::<f64>() {
            Ok(s) if s.is_finite() && s >= 0.0 => (s * 1e9).round() as u64,
            _ => parse_iso8601_ns(time).map_err(err)?,
        };
        let num = |what: &str, v: &str| {
            v.parse::<f64>()
                .map_err(|_| err(format!("{what} {v:?} is not a number")))
        };
        let p = LatLon::new(num("latitude", lat)?, num("longitude", lon)?);
        if !p.is_valid() {
            return Err(err(format!("{lat},{lon} is not a WGS84 position")));
        }
        out.push((t, p));
    }
    Ok(out)
}

/// The creation time of an MP4 / QuickTime file (its `moov/mvhd` box), ns since the Unix
/// epoch; `None` when the file is not one or says 0 (unset).
pub fn mp4_creation_ns(path: &std::path::Path) -> Option<u64> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let end = f.metadata().ok()?.len();
    // The boxes from `from` to `to`: (type, start of its content, end).
    let mut find = |from: u64, to: u64, want: &[u8; 4]| -> Option<(u64, u64)> {
        let mut at = from;
        while at + 8 <= to {
            f.seek(SeekFrom::Start(at)).ok()?;
            let mut h = [0u8; 8];
            f.read_exact(&mut h).ok()?;
            let mut size = u64::from(u32::from_be_bytes(h[..4].try_into().ok()?));
            let mut content = at + 8;
            if size == 1 {
                let mut large = [0u8; 8];
                f.read_exact(&mut large).ok()?;
                size = u64::from_be_bytes(large);
                content += 8;
            } else if size == 0 {
                size = to - at;
            }
            if size < 8 || at + size > to {
                return None;
            }
            if &h[4..] == want {
                return Some((content, at + size));
            }
            at += size;
        }
        None
    };
    let (moov, moov_end) = find(0, end, b"moov")?;
    let (mvhd, _) = find(moov, moov_end, b"mvhd")?;
    f.seek(SeekFrom::Start(mvhd)).ok()?;
    let mut v = [0u8; 12];
    f.read_exact(&mut v).ok()?;
    let secs_1904 = match v[0] {
        0 => u64::from(u32::from_be_bytes(v[4..8].try_into().ok()?)),
        _ => u64::from_be_bytes(v[4..12].try_into().ok()?),
    };
    // 1904-01-01 to 1970-01-01.
    const TO_UNIX: u64 = 2_082_844_800;
    (secs_1904 > TO_UNIX).then(|| (secs_1904 - TO_UNIX) * 1_000_000_000)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_times_with_fractions_and_zones() {
        assert_eq!(parse_iso8601_ns("1970-01-01T00:00:01Z"), Ok(1_000_000_000));
        assert_eq!(
            parse_iso8601_ns("1970-01-01T01:00:00.25+01:00"),
            Ok(250_000_000)
        );
        // 2026-06-01 is day 20605 since the epoch (date -d 2026-06-01 +%s = 1780272000).
        assert_eq!(
            parse_iso8601_ns("2026-06-01 00:00:00"),
            Ok(1_780_272_000_000_000_000)
        );
        assert!(parse_iso8601_ns("2026-13-01T00:00:00Z").is_err());
        assert!(parse_iso8601_ns("yesterday").is_err());
    }

    #[test]
    fn nmea_rmc_sentences_give_the_fixes_and_a_bad_checksum_names_its_line() {
        // Checksums computed by the XOR of the bytes between $ and *.
        let line = |body: &str| format!("${body}*{:02X}", body.bytes().fold(0u8, |a, b| a ^ b));
        let text = [
            line("GPGGA,100000.00,6300.000,N,01000.000,E,1,08,0.9,10.0,M,,M,,"),
            line("GPRMC,100000.00,A,6300.000,N,01000.000,E,0.0,0.0,010626,,"),
            line("GNRMC,100001.50,A,6300.060,N,01000.000,W,0.0,0.0,010626,,"),
            line("GPRMC,100002.00,V,,,,,,,010626,,"),
        ]
        .join("\n");
        let t = Track::parse("drive.nmea", &text).unwrap();
        assert_eq!(t.fixes.len(), 2);
        assert_eq!(t.fixes[0].0, 1_780_308_000_000_000_000);
        assert_eq!(t.fixes[1].0 - t.fixes[0].0, 1_500_000_000);
        assert!((t.fixes[1].1.latitude - 63.001).abs() < 1e-12);
        assert_eq!(t.fixes[1].1.longitude, -10.0);
        // Line 3 changed after its checksum was made.
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        lines[2] = lines[2].replace(",W,", ",E,");
        let e = Track::parse("drive.nmea", &lines.join("\n")).unwrap_err();
        assert_eq!((e.line, e.file.as_str()), (3, "drive.nmea"), "{e}");
    }

    #[test]
    fn csv_tracks_take_epoch_seconds_or_iso_and_name_bad_lines() {
        let t = Track::parse(
            "t.csv",
            "time,latitude,longitude\n10,63.0,10.0\n2026-06-01T00:00:00Z,63.1,10.0\n",
        )
        .unwrap();
        assert_eq!(t.fixes[0].0, 10_000_000_000);
        assert!(t.at(5_000_000_000).is_none());
        let e = Track::parse("t.csv", "10,63.0,10.0\n11,north,10.0\n").unwrap_err();
        assert!(
            e.to_string().contains("t.csv, line 2") && e.to_string().contains("north"),
            "{e}"
        );
        let e = Track::parse("t.csv", "10,63.0,10.0\n").unwrap_err();
        assert!(e.to_string().contains("at least 2"), "{e}");
    }

    #[test]
    fn gpx_points_need_a_time_and_a_valid_position() {
        let e = Track::parse(
            "a.gpx",
            "<gpx>\n<trkpt lat=\"63\" lon=\"10\"></trkpt></gpx>",
        )
        .unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.reason.contains("<time>"), "{e}");
        let e = Track::parse(
            "a.gpx",
            "<gpx><trkpt lat='93' lon='10'><time>2026-06-01T00:00:00Z</time></trkpt></gpx>",
        )
        .unwrap_err();
        assert!(e.reason.contains("WGS84"), "{e}");
    }
}
