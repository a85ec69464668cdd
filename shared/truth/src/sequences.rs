//! View sequences: the W frames a multi-view method sees (docs/method.md §2).
//!
//! From every start frame, the next frame is the first one more than `spacing_m` further
//! along the travelled distance (or simply the next frame, for [`Stepping::Consecutive`]);
//! W frames make a sequence. A sequence whose frames do not all share the start frame's
//! place is dropped, and so is one that runs off the end of the traversal. Single-view
//! methods are scored on the first frame of each sequence.
//!
//! ```
//! use gcnloc_truth::dataset::Stepping;
//! use gcnloc_truth::places::ClassKey;
//! use gcnloc_truth::sequences::view_sequences;
//! let odometry = [0.0, 1.0, 2.5, 3.0, 5.0, 6.0];
//! let keys = [ClassKey::Run(0); 6];
//! let s = view_sequences(&odometry, &keys, Stepping::Distance { spacing_m: 2.0 }, 3);
//! // From frame 0: 2.5 m is the first > 2 m on (frame 2), then 5.0 (frame 4).
//! assert_eq!(s.sequences[0].frames, [0, 2, 4]);
//! // From frame 1: 3.0 − 1.0 = 2.0 is not > 2, so 1 → 4, and nothing lies past 7 m.
//! assert_eq!((s.sequences.len(), s.incomplete), (1, 5));
//! ```

use crate::dataset::Stepping;
use crate::places::ClassKey;

/// Frames per sequence (the paper's W).
pub const WINDOW: usize = 10;
/// Metres between the frames of a sequence.
pub const SPACING_M: f64 = 2.0;

/// W frames of one place.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSequence {
    /// Indices into the traversal's frames, in order; the first is the start frame.
    pub frames: Vec<usize>,
    /// The place of every frame in it.
    pub key: ClassKey,
}

/// The sequences of a traversal, and how many starts gave none.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sequences {
    pub sequences: Vec<ViewSequence>,
    /// Starts whose sequence crossed a class boundary.
    pub crossing: usize,
    /// Starts too close to the end of the traversal for W frames.
    pub incomplete: usize,
}

/// The view sequence from every start frame. `odometry_m[i]` and `keys[i]` describe frame
/// i (odometry non-decreasing; only read for [`Stepping::Distance`]); `window` ≥ 1.
pub fn view_sequences(
    odometry_m: &[f64],
    keys: &[ClassKey],
    stepping: Stepping,
    window: usize,
) -> Sequences {
    let n = keys.len();
    let next = next_frames(odometry_m, n, stepping);
    let mut out = Sequences::default();
    for start in 0..n {
        match sequence_from(&next, start, window) {
            None => out.incomplete += 1,
            Some(frames) if frames.iter().any(|&j| keys[j] != keys[start]) => out.crossing += 1,
            Some(frames) => out.sequences.push(ViewSequence {
                frames,
                key: keys[start],
            }),
        }
    }
    out
}

/// The `window` frames of the sequence from `start`, stepping along `next` ([`next_frames`]);
/// None when it runs off the end. The live graph service steps the same way.
pub fn sequence_from(next: &[Option<usize>], start: usize, window: usize) -> Option<Vec<usize>> {
    let mut frames = Vec::with_capacity(window);
    frames.push(start);
    while frames.len() < window {
        frames.push(next[*frames.last()?]?);
    }
    Some(frames)
}

/// For each of `n` frames, the frame a sequence steps to from it (odometry non-decreasing;
/// only read for [`Stepping::Distance`]).
pub fn next_frames(odometry_m: &[f64], n: usize, stepping: Stepping) -> Vec<Option<usize>> {
    match stepping {
        Stepping::Consecutive => (0..n).map(|i| (i + 1 < n).then_some(i + 1)).collect(),
        Stepping::Distance { spacing_m } => {
            // Odometry never decreases, so the answer moves forward with i: two pointers.
            let mut out = vec![None; n];
            let mut j = 0;
            for (i, slot) in out.iter_mut().enumerate() {
                j = j.max(i + 1);
                // NaN odometry never counts as far enough.
                while j < n {
                    let far_enough = odometry_m[j] - odometry_m[i] > spacing_m;
                    if far_enough {
                        break;
                    }
                    j += 1;
                }
                if j < n {
                    *slot = Some(j);
                }
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ClassKey::Run;

    /// A window of one frame is that frame, whatever the odometry (known, unknown, going
    /// back) or the classes: the same answer the stepping gives, without the stepping.
    #[test]
    fn a_window_of_one_is_each_frame_alone() {
        let mut s = LiveSequences::new(1, 2.0);
        let f = |id: u64, odometry_m: f64, class: Option<u32>| SeenFrame {
            id,
            odometry_m,
            class,
        };
        for (frame, at) in [
            (f(0, 0.0, Some(0)), 0),
            (f(1, 0.5, Some(1)), 1),
            (f(3, f64::NAN, None), 2),
            (f(4, 1.0, Some(1)), 3),
            // Odometry back: a new pass.
            (f(5, 0.0, Some(2)), 0),
        ] {
            let id = frame.id;
            assert_eq!(s.release(frame, id), [vec![at]], "frame {id}");
            assert_eq!(s.item(at), &id);
        }
        assert_eq!((s.passes(), s.crossing()), (1, 0));
    }

    #[test]
    fn distance_stepping_worked_out_on_paper() {
        // 8 frames: a stop at 4 m (frames 3, 4, 5), class boundary before frame 6.
        let odo = [0.0, 1.5, 2.1, 4.0, 4.0, 4.0, 6.5, 9.0];
        let keys = [
            Run(0),
            Run(0),
            Run(0),
            Run(0),
            Run(0),
            Run(0),
            Run(1),
            Run(1),
        ];
        let s = view_sequences(&odo, &keys, Stepping::Distance { spacing_m: 2.0 }, 3);
        // 0 → 2 (2.1) → 6 (6.5 > 4.1): crosses into run 1.
        // 1 → 3 (4.0 > 3.5) → 6: crosses. 2 → 3 → 6: crosses.
        // 3 → 6 → 7 and 4, 5 likewise: cross. 6 → 7 → none, 7 → none: incomplete.
        assert_eq!(s.sequences, []);
        assert_eq!((s.crossing, s.incomplete), (6, 2));
        let s = view_sequences(&odo, &keys, Stepping::Distance { spacing_m: 1.0 }, 3);
        // 0 → 1 (1.5) → 3 (4.0 > 2.5); 1 → 2? 2.1 − 1.5 = 0.6, no: 1 → 3 → 6 crosses.
        assert_eq!(s.sequences[0].frames, [0, 1, 3]);
        assert_eq!(s.sequences.len(), 1);
        assert_eq!(s.crossing, 5); // starts 1..5 all reach run 1
        assert_eq!(s.incomplete, 2);
    }

    #[test]
    fn consecutive_stepping_and_boundaries() {
        let keys = [Run(0), Run(0), Run(0), Run(0), Run(1), Run(1), Run(1)];
        let s = view_sequences(&[], &keys, Stepping::Consecutive, 3);
        let starts: Vec<usize> = s.sequences.iter().map(|q| q.frames[0]).collect();
        assert_eq!(starts, [0, 1, 4]);
        assert_eq!(s.sequences[2].frames, [4, 5, 6]);
        assert_eq!(s.sequences[2].key, Run(1));
        assert_eq!((s.crossing, s.incomplete), (2, 2));
        // W = 1: every frame is its own sequence.
        assert_eq!(
            view_sequences(&[], &keys, Stepping::Consecutive, 1)
                .sequences
                .len(),
            7
        );
    }
}

/// A frame as the live sequence rule sees it: its id, odometry (NaN: unknown) and
/// ground-truth class (None: unknown).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenFrame {
    pub id: u64,
    pub odometry_m: f64,
    pub class: Option<u32>,
}

/// Frames kept for sequences that are still growing.
const LIVE_HISTORY: usize = 4096;

/// The sequence rule over frames that arrive one by one in id order, as the graph service
/// releases them — and as the launcher counts the graphs it expects, with the same code.
/// From every start frame the next frame is the first one more than `spacing_m` further by
/// odometry ([`next_frames`]), or the next frame id when any odometry is unknown (a missing
/// frame then breaks the sequences across it). A sequence whose frames do not all have the
/// start's class is dropped and counted, unless the classes are unknown. Odometry that goes
/// back starts a new traversal (a looping source's next pass): no sequence spans it.
///
/// ```
/// use gcnloc_truth::sequences::{LiveSequences, SeenFrame};
/// let mut s = LiveSequences::new(2, 2.0);
/// let f = |id: u64, odometry_m: f64| SeenFrame { id, odometry_m, class: Some(0) };
/// assert!(s.release(f(0, 0.0), ()).is_empty());
/// assert!(s.release(f(1, 1.0), ()).is_empty()); // 1 m is not more than 2 m on
/// assert_eq!(s.release(f(2, 2.5), ()), [vec![0, 2]]);
/// assert!(s.release(f(3, 0.0), ()).is_empty()); // odometry went back: a new pass
/// assert_eq!(s.passes(), 1);
/// ```
pub struct LiveSequences<T> {
    window: usize,
    spacing_m: f64,
    /// Released frames, oldest first (bounded), each with what its caller keeps of it.
    history: std::collections::VecDeque<(SeenFrame, T)>,
    passes: u64,
    crossing: u64,
}

impl<T> LiveSequences<T> {
    /// Sequences of `window` (≥ 1) frames `spacing_m` apart.
    pub fn new(window: usize, spacing_m: f64) -> Self {
        Self {
            window: window.max(1),
            spacing_m,
            history: std::collections::VecDeque::new(),
            passes: 0,
            crossing: 0,
        }
    }

    /// Takes the next frame (its id above every earlier one's) with `item`; returns the
    /// sequences whose W-th frame it is, each as the positions of its frames for
    /// [`Self::item`], oldest first.
    pub fn release(&mut self, frame: SeenFrame, item: T) -> Vec<Vec<usize>> {
        if self
            .history
            .back()
            .is_some_and(|(b, _)| frame.odometry_m < b.odometry_m)
        {
            self.history.clear();
            self.passes += 1;
        }
        self.history.push_back((frame, item));
        if self.history.len() > LIVE_HISTORY {
            self.history.pop_front();
        }
        let (n, w) = (self.history.len(), self.window);
        if n < w {
            return Vec::new();
        }
        let last = n - 1;
        if w == 1 {
            // The frame alone (SVSL's single views): nothing to step through or cross.
            return vec![vec![last]];
        }
        let mut chains: Vec<Vec<usize>> = Vec::new();
        if self.history.iter().all(|(f, _)| f.odometry_m.is_finite()) {
            let odometry: Vec<f64> = self.history.iter().map(|(f, _)| f.odometry_m).collect();
            let next = next_frames(
                &odometry,
                n,
                Stepping::Distance {
                    spacing_m: self.spacing_m,
                },
            );
            chains.extend(
                (0..n)
                    .filter_map(|start| sequence_from(&next, start, w))
                    .filter(|chain| chain[w - 1] == last),
            );
        } else {
            let start = n - w;
            let consecutive =
                (start + 1..n).all(|j| self.history[j].0.id == self.history[j - 1].0.id + 1);
            if consecutive {
                chains.push((start..n).collect());
            }
        }
        chains.retain(|chain| {
            let class = self.history[chain[0]].0.class;
            let crossing =
                class.is_some() && chain.iter().any(|&i| self.history[i].0.class != class);
            self.crossing += u64::from(crossing);
            !crossing
        });
        chains
    }

    /// What was released with the frame at `position` of a sequence [`Self::release`] gave.
    pub fn item(&self, position: usize) -> &T {
        &self.history[position].1
    }

    /// The newest frame's item.
    pub fn newest(&self) -> Option<&T> {
        self.history.back().map(|(_, item)| item)
    }

    /// New traversals begun (odometry that went back).
    pub fn passes(&self) -> u64 {
        self.passes
    }

    /// Sequences dropped because they crossed a class boundary.
    pub fn crossing(&self) -> u64 {
        self.crossing
    }
}
