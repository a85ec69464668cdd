//! What a run counts: the frames the source published, each process's work, and what each
//! topic should have carried (frames from the source's ids, graphs and localizations from the
//! graph rule over those frames), all from the plan, the processes' reports and the
//! launcher's own monitors.

use crate::instance::Instance;
use crate::monitor::{Monitor, Tally};
use crate::plan::Plan;
use gcnloc_contract::dataflow::Counting;
use gcnloc_contract::topics::Topic;

/// The run's processes and monitors, read for counting.
pub(crate) struct Accounts<'a> {
    pub(crate) plan: &'a Plan,
    pub(crate) instances: &'a [Instance<'a>],
    pub(crate) monitors: &'a [Monitor],
    /// While the run goes on: a message counts as lost only once a later one of its topic
    /// arrived (what is younger may still be on its way).
    pub(crate) running: bool,
    /// While the run goes on: it is younger than its stall window, so a topic that has
    /// carried nothing yet is not called silent — its first message may be on its way (a
    /// graph waits for W frames, a model's first frame takes seconds), and a writer that
    /// says nothing for longer is the stall check's to judge.
    pub(crate) settling: bool,
}

impl Accounts<'_> {
    /// Frames the source published (ids 0..n): the newest id any reader saw, or what the
    /// source's last process says it published after its first id (with, for a bridge in,
    /// the far source's frames it knows were lost on the link), whichever is more.
    pub(crate) fn source_frames(&self) -> u64 {
        let seen = self
            .monitors
            .iter()
            .filter(|m| m.topic == Topic::FrameRgb)
            .filter_map(|m| m.read(|t| t.newest))
            .map(|(id, _)| id + 1)
            .max()
            .unwrap_or(0);
        let reported = self
            .instances
            .iter()
            .filter(|i| i.role().source)
            .flat_map(|i| &i.incarnations)
            // A bridge in counts as dropped the far source's frames that never arrived.
            .filter_map(|c| {
                c.last
                    .as_ref()
                    .map(|s| c.first_id + s.published + s.dropped)
            })
            .max()
            .unwrap_or(0);
        seen.max(reported)
    }

    /// (processed, published) of an instance over all its processes: each process's own final
    /// report, or for one that died before it, the messages the monitor got from it on the
    /// topics that count its work (each one input processed). Also how many were counted so.
    pub(crate) fn counters(&self, inst: &Instance) -> (u64, u64, u32) {
        let (mut processed, mut published, mut by_launcher) = (0, 0, 0);
        for inc in &inst.incarnations {
            if inc.reported_to_the_end() {
                let s = inc
                    .last
                    .as_ref()
                    .map_or((0, 0), |s| (s.processed, s.published));
                processed += s.0;
                published += s.1;
            } else {
                let n: u64 = self
                    .monitors
                    .iter()
                    .filter(|m| self.plan.counted_on(inst.node).contains(&m.topic))
                    .map(|m| m.read(|t| t.sent_by(inc.pid)))
                    .sum();
                processed += n;
                published += n;
                by_launcher += 1;
            }
        }
        (processed, published, by_launcher)
    }

    /// Messages a topic should carry (see [`TopicSummary::expected`]) and the ids that never
    /// arrived, where they are known.
    pub(crate) fn expected(&self, topic: Topic, tally: &Tally) -> (u64, Vec<(u64, u64)>) {
        // While running: up to the topic's newest message.
        let settled = |id: u64| !self.running || tally.newest.is_some_and(|(n, _)| id <= n);
        if self.plan.counting(topic) == Counting::PerFrame {
            let mut n = self.source_frames();
            if self.running {
                n = n.min(tally.newest.map_or(0, |(newest, _)| newest + 1));
            }
            return (n, tally.missing(n));
        }
        // Graphs and their answers: the sequences the graph service's own rule makes of the
        // frames that arrived, whatever the graph service itself did.
        if let Some(mut ids) = self.expected_sequences() {
            ids.retain(|&id| settled(id));
            return (ids.len() as u64, tally.missing_among(&ids));
        }
        // No rule declared (graphs from an outside program): an answer per graph seen, and as
        // many graphs as their writer published.
        let graphs = self.monitors.iter().find(|m| m.topic == Topic::Graph);
        match (topic, graphs) {
            (Topic::Localization, Some(g)) => {
                let asked = g.snapshot();
                (asked.received, tally.missing_of(&asked))
            }
            _ => {
                let n = self
                    .instances
                    .iter()
                    .filter(|i| Some(i.node) == self.plan.writer(topic))
                    .map(|i| self.counters(i).1)
                    .sum::<u64>();
                (n.max(tally.received), Vec::new())
            }
        }
    }

    /// The ids of the graphs the run should have: the sequence rule the graph entry declared
    /// over the camera frames that arrived (`None` without such an entry or frames topic).
    fn expected_sequences(&self) -> Option<Vec<u64>> {
        self.plan.sequence_rule()?;
        let frames = self.monitors.iter().find(|m| m.topic == Topic::FrameRgb)?;
        Some(frames.read(|t| t.expected_graphs.to_vec()))
    }
}
