//! The replay of a dataset as a live camera: which frames, in which order, at what pace.
//!
//! ```
//! use gcnloc_source::Replay;
//! use std::time::Duration;
//! // Frames 2..5 of a 10-frame dataset, twice.
//! let replay = Replay::new(10, 2, Some(5), false).unwrap();
//! assert_eq!(replay.indices().collect::<Vec<_>>(), [2, 3, 4]);
//! assert_eq!(replay.total(), Some(3));
//! assert_eq!(gcnloc_source::period(Some(20.0)), Some(Duration::from_millis(50)));
//! ```

pub mod camera;
pub mod truth;

use gcnloc_contract::messages::FrameHeader;
use gcnloc_truth::geo::LatLon;
use std::time::{Duration, Instant};

/// What the source knows of one frame it publishes, beside its pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameFacts {
    pub frame_id: u64,
    pub stamp_ns: u64,
    /// Its position in the dataset, or its number in the file or stream.
    pub dataset_index: u64,
    pub position: Option<LatLon>,
    pub odometry_m: f64,
    pub class_id: u32,
}

impl FrameFacts {
    /// The `frame/rgb` header of a `width` × `height` RGB8 frame.
    pub fn header(&self, width: u32, height: u32) -> FrameHeader {
        FrameHeader {
            frame_id: self.frame_id,
            stamp_ns: self.stamp_ns,
            dataset_index: self.dataset_index,
            latitude: self.position.map_or(f64::NAN, |p| p.latitude),
            longitude: self.position.map_or(f64::NAN, |p| p.longitude),
            odometry_m: self.odometry_m,
            class_id: self.class_id,
            id_stride: 1,
            ..FrameHeader::rgb_frame(width, height)
        }
    }
}

/// A range of frames to replay, possibly looping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Replay {
    start: usize,
    end: usize,
    looping: bool,
}

/// A start/end range that does not fit the dataset.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RangeError {
    #[error("--start {start} is past the last frame (the dataset has {len} frames)")]
    StartPastEnd { start: usize, len: usize },
    #[error("--end {end} must be greater than --start {start}")]
    Empty { start: usize, end: usize },
}

impl Replay {
    /// Frames `start..end` (end exclusive, clamped to `len`; `None` = to the last frame).
    pub fn new(
        len: usize,
        start: usize,
        end: Option<usize>,
        looping: bool,
    ) -> Result<Self, RangeError> {
        if start >= len {
            return Err(RangeError::StartPastEnd { start, len });
        }
        let end = end.unwrap_or(len).min(len);
        if end <= start {
            return Err(RangeError::Empty { start, end });
        }
        Ok(Self {
            start,
            end,
            looping,
        })
    }

    /// Dataset indices in replay order (endless when looping).
    pub fn indices(self) -> Box<dyn Iterator<Item = usize>> {
        let range = self.start..self.end;
        if self.looping {
            Box::new(range.cycle())
        } else {
            Box::new(range)
        }
    }

    /// The rest of the replay after dataset index `index` was published (a restarted source
    /// goes on from there): the indices still to come and how many of this pass were done.
    /// An index outside the range starts from the beginning.
    pub fn resume_after(self, index: usize) -> (Box<dyn Iterator<Item = usize>>, u64) {
        if !(self.start..self.end).contains(&index) {
            return (self.indices(), 0);
        }
        let done = (index + 1 - self.start) as u64;
        let rest = index + 1..self.end;
        if self.looping {
            (Box::new(rest.chain((self.start..self.end).cycle())), done)
        } else {
            (Box::new(rest), done)
        }
    }

    /// Frames in one pass, or `None` when looping.
    pub fn total(&self) -> Option<u64> {
        (!self.looping).then_some((self.end - self.start) as u64)
    }
}

/// The frame period at `rate_hz`, or `None` (as fast as the readers allow).
pub fn period(rate_hz: Option<f64>) -> Option<Duration> {
    rate_hz
        .filter(|r| *r > 0.0)
        .map(|r| Duration::from_secs_f64(1.0 / r))
}

/// Keeps a fixed frame rate: frame k is due at `start + k × period`. A frame that comes late
/// (reading it took longer than a period) restarts the schedule from now instead of sending a
/// burst to catch up.
pub struct Pacer {
    period: Option<Duration>,
    next_due: Option<Instant>,
    late: u64,
}

impl Pacer {
    pub fn new(period: Option<Duration>) -> Self {
        Self {
            period,
            next_due: None,
            late: 0,
        }
    }

    /// How long to wait before the next frame is due (zero when it is due or late).
    pub fn wait(&mut self, now: Instant) -> Duration {
        match (self.period, self.next_due) {
            (None, _) | (_, None) => Duration::ZERO,
            (Some(_), Some(due)) => due.saturating_duration_since(now),
        }
    }

    /// Marks a frame as sent at `now`, and schedules the next.
    pub fn sent(&mut self, now: Instant) {
        let Some(period) = self.period else { return };
        let due = match self.next_due {
            Some(due) if now > due + period => {
                self.late += 1;
                now + period
            }
            Some(due) => due + period,
            None => now + period,
        };
        self.next_due = Some(due);
    }

    /// Frames that were more than a period late.
    pub fn late(&self) -> u64 {
        self.late
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_replay_goes_on_after_the_last_published_frame() {
        let r = Replay::new(10, 2, Some(6), false).unwrap();
        let (rest, done) = r.resume_after(3);
        assert_eq!((rest.collect::<Vec<_>>(), done), (vec![4, 5], 2));
        let (rest, done) = r.resume_after(5);
        assert_eq!((rest.count(), done), (0, 4));
        let (rest, done) = r.resume_after(8);
        assert_eq!((rest.collect::<Vec<_>>(), done), (vec![2, 3, 4, 5], 0));
        let looped = Replay::new(10, 2, Some(5), true).unwrap();
        let (rest, _) = looped.resume_after(3);
        assert_eq!(rest.take(5).collect::<Vec<_>>(), [4, 2, 3, 4, 2]);
    }

    #[test]
    fn ranges_are_checked() {
        assert_eq!(
            Replay::new(5, 5, None, false),
            Err(RangeError::StartPastEnd { start: 5, len: 5 })
        );
        assert_eq!(
            Replay::new(5, 3, Some(3), false),
            Err(RangeError::Empty { start: 3, end: 3 })
        );
        assert_eq!(Replay::new(5, 3, Some(99), false).unwrap().total(), Some(2));
        let looped: Vec<usize> = Replay::new(5, 3, None, true)
            .unwrap()
            .indices()
            .take(5)
            .collect();
        assert_eq!(looped, [3, 4, 3, 4, 3]);
    }

    #[test]
    fn the_pacer_keeps_the_rate_and_does_not_burst_after_a_late_frame() {
        let p = Duration::from_millis(100);
        let t0 = Instant::now();
        let mut pacer = Pacer::new(Some(p));
        assert_eq!(pacer.wait(t0), Duration::ZERO);
        pacer.sent(t0);
        assert_eq!(
            pacer.wait(t0 + Duration::from_millis(30)),
            Duration::from_millis(70)
        );
        pacer.sent(t0 + p);
        // The third frame was due at 200 ms but is sent at 500 ms: the next is due at 600.
        pacer.sent(t0 + Duration::from_millis(500));
        assert_eq!(pacer.late(), 1);
        assert_eq!(pacer.wait(t0 + Duration::from_millis(500)), p);
        let mut fast = Pacer::new(None);
        fast.sent(t0);
        assert_eq!(fast.wait(t0), Duration::ZERO);
    }
}
