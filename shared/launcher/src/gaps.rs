//! What the viewer should have taken of the topics carried once per view sequence (`graph`,
//! `localization`, `pose`: each message known by the id of its sequence's newest frame, so
//! their ids have gaps by design and a gap says nothing), by the dataflow's expectation:
//! every sequence the graph service makes has its graph, its localization and its pose.
//! The sequences the viewer knows of are those whose message it took on any of these
//! topics, and, given the graph service's sequence rule, those the rule makes of the frames
//! it took (`frame/rgb`, with the launcher's own counter). A sequence a topic should carry
//! is skipped once that topic carries a newer one, and counted back if it comes late (a
//! scaled-out stage answers out of order).
//!
//! What it counts is what the viewer expected and did not get: its own loss, or the
//! pipeline's (a graph the student refused); the launcher's summary says which. It never
//! over-counts from its own loss of frames: a frame it missed makes it forget the frames
//! before, so that it expects only sequences of frames it saw, all of which the graph
//! service made too.

use crate::monitor::{SeenFrame, SequenceCounter};
use gcnloc_contract::dataflow::{Counting, SequenceRule};
use gcnloc_contract::messages::FrameHeader;
use gcnloc_contract::topics::Topic;
use std::collections::BTreeSet;

/// Sequence ids remembered per topic (and known ones), for late messages and for the
/// expectation of topics behind the others.
const REMEMBERED: usize = 4096;

/// The sequences one topic should carry, matched against what the viewer took of it.
#[derive(Debug, Default)]
struct Expected {
    /// Expected and not taken yet.
    waiting: BTreeSet<u64>,
    /// Counted as skipped; taken late, they are counted back.
    missing: BTreeSet<u64>,
    skipped: u64,
}

impl Expected {
    fn expect(&mut self, id: u64) {
        self.waiting.insert(id);
        // A topic that carries nothing (no writer) is not held to what it never carried.
        while self.waiting.len() > REMEMBERED {
            self.waiting.pop_last();
        }
    }

    fn take(&mut self, id: u64) {
        if !self.waiting.remove(&id) && self.missing.remove(&id) {
            self.skipped -= 1;
        }
        // Every sequence expected before this one went by.
        let passed: Vec<u64> = self.waiting.range(..id).copied().collect();
        for p in passed {
            self.waiting.remove(&p);
            self.missing.insert(p);
            self.skipped += 1;
        }
        while self.missing.len() > REMEMBERED {
            self.missing.pop_first();
        }
    }
}

/// The viewer's expectation on its topics carried per view sequence.
pub struct Gaps {
    rule: Option<SequenceRule>,
    /// The rule over the frames taken since the last one missed.
    counter: Option<SequenceCounter>,
    last_frame: Option<u64>,
    /// Sequences known, newest kept.
    known: BTreeSet<u64>,
    topics: Vec<(Topic, Expected)>,
}

impl Gaps {
    /// For the per-sequence ones among `topics`, with the graph service's sequence rule if
    /// known (without it, sequences are known only from their messages).
    pub fn new(topics: &[Topic], rule: Option<SequenceRule>) -> Self {
        Self {
            rule,
            counter: None,
            last_frame: None,
            known: BTreeSet::new(),
            topics: topics
                .iter()
                .filter(|&&t| Counting::of(t) == Counting::PerSequence)
                .map(|&t| (t, Expected::default()))
                .collect(),
        }
    }

    /// A message the viewer took on `topic`.
    pub fn take(&mut self, topic: Topic, h: &FrameHeader) {
        if Counting::of(topic) == Counting::PerSequence {
            self.know(h.frame_id);
            if let Some((_, e)) = self.topics.iter_mut().find(|(t, _)| *t == topic) {
                e.take(h.frame_id);
            }
            return;
        }
        let (Some(rule), Topic::FrameRgb) = (self.rule, topic) else {
            return;
        };
        // A frame missed (or ids from the start again): the sequences across it are not
        // this counter's to know.
        if self.last_frame.is_none_or(|last| h.frame_id != last + 1) {
            self.counter = Some(SequenceCounter::new(rule));
        }
        self.last_frame = Some(h.frame_id);
        let frame = SeenFrame {
            id: h.frame_id,
            odometry_m: h.odometry_m,
            class: h.class(),
        };
        let ending = self.counter.as_mut().map(|c| c.push(frame));
        for id in ending.into_iter().flatten() {
            self.know(id);
        }
    }

    /// Sequence `id` exists: every per-sequence topic should carry it.
    fn know(&mut self, id: u64) {
        if !self.known.insert(id) {
            return;
        }
        while self.known.len() > REMEMBERED {
            self.known.pop_first();
        }
        for (_, e) in &mut self.topics {
            e.expect(id);
        }
    }

    /// What the viewer expected on `topic` and did not take, for a per-sequence topic.
    pub fn skipped(&self, topic: Topic) -> Option<u64> {
        self.topics
            .iter()
            .find(|(t, _)| *t == topic)
            .map(|(_, e)| e.skipped)
    }

    /// Everything it counted as skipped, on every per-sequence topic.
    pub fn total_skipped(&self) -> u64 {
        self.topics.iter().map(|(_, e)| e.skipped).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(id: u64) -> FrameHeader {
        FrameHeader {
            frame_id: id,
            odometry_m: f64::NAN,
            class_id: gcnloc_contract::messages::NO_CLASS,
            ..FrameHeader::default()
        }
    }

    const SPARSE: [Topic; 3] = [Topic::Graph, Topic::Localization, Topic::Pose];

    #[test]
    fn a_sequence_taken_on_one_topic_is_expected_on_the_others() {
        let mut g = Gaps::new(&SPARSE, None);
        for id in [4, 5, 6] {
            g.take(Topic::Graph, &frame(id));
        }
        // The localization of 5 went by: 6 came after 4.
        g.take(Topic::Localization, &frame(4));
        g.take(Topic::Localization, &frame(6));
        // The pose of 7 came although its graph did not.
        g.take(Topic::Pose, &frame(7));
        g.take(Topic::Graph, &frame(8));
        assert_eq!(g.skipped(Topic::Localization), Some(1));
        assert_eq!(g.skipped(Topic::Graph), Some(1)); // 7
                                                      // Poses: 4, 5 and 6 went by before 7.
        assert_eq!(g.skipped(Topic::Pose), Some(3));
        // A late one is counted back.
        g.take(Topic::Localization, &frame(5));
        assert_eq!(g.skipped(Topic::Localization), Some(0));
        assert_eq!(g.skipped(Topic::FrameRgb), None);
        assert_eq!(g.total_skipped(), 4);
    }

    #[test]
    fn the_rule_over_the_frames_taken_expects_graphs_and_forgets_across_a_missed_frame() {
        // W = 3 without odometry: a sequence ends at every frame with two before it.
        let rule = SequenceRule {
            window: 3,
            spacing_m: 1.0,
        };
        let mut g = Gaps::new(&[Topic::FrameRgb, Topic::Graph], Some(rule));
        for id in 0..6 {
            g.take(Topic::FrameRgb, &frame(id));
        }
        // Graphs 2, 3, 4 and 5 expected; 3 and 4 went by.
        g.take(Topic::Graph, &frame(2));
        g.take(Topic::Graph, &frame(5));
        assert_eq!(g.skipped(Topic::Graph), Some(2));
        // Frame 6 missed: the sequences across it, 7's and 8's, are not the viewer's to
        // know; 9's (7, 8, 9) is.
        for id in 7..10 {
            g.take(Topic::FrameRgb, &frame(id));
        }
        g.take(Topic::Graph, &frame(9));
        assert_eq!(g.skipped(Topic::Graph), Some(2));
        g.take(Topic::FrameRgb, &frame(10));
        g.take(Topic::FrameRgb, &frame(11));
        g.take(Topic::Graph, &frame(11));
        assert_eq!(g.skipped(Topic::Graph), Some(3)); // 10
    }

    #[test]
    fn without_a_rule_frames_expect_nothing() {
        let mut g = Gaps::new(&[Topic::FrameRgb, Topic::Graph], None);
        for id in 0..10 {
            g.take(Topic::FrameRgb, &frame(id));
        }
        g.take(Topic::Graph, &frame(9));
        assert_eq!(g.skipped(Topic::Graph), Some(0));
    }
}
