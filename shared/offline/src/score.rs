//! Scoring: a method's ranked classes per query sequence against the truth (top-1,
//! recall@5), and with its confidence into a [`Row`] (AP, recall at 99 % and 100 %
//! precision, ECE); the rankings of the teacher alone and of the students that the rows
//! score; the wall time per stage.

use crate::query::QuerySet;
use crate::BoxError;
use gcnloc_contract::graph::SceneGraph;
use gcnloc_gcn::confidence::{assess, Answer, Assessment};
use gcnloc_gcn::student::Classifier;
use gcnloc_teacher::ranking::reciprocal_ranks;
use serde::Serialize;
use std::time::Instant;

/// Top-1, recall@5 and count of predictions against truths.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Score {
    pub top1: f64,
    pub recall5: f64,
    pub n: usize,
}

/// Scores `ranked` (per sequence: class ids, best first) against `truth`.
pub fn score(ranked: &[Vec<u32>], truth: &[Option<u32>]) -> Score {
    let (mut t1, mut t5) = (0, 0);
    for (r, t) in ranked.iter().zip(truth) {
        if let Some(t) = t {
            t1 += (r.first() == Some(t)) as usize;
            t5 += r.iter().take(5).any(|c| c == t) as usize;
        }
    }
    let n = ranked.len().max(1) as f64;
    Score {
        top1: t1 as f64 / n,
        recall5: t5 as f64 / n,
        n: ranked.len(),
    }
}

/// Class ids by decreasing value of `v` (ties by id).
pub fn order_desc(v: &[f32]) -> Vec<u32> {
    let mut o: Vec<u32> = (0..v.len() as u32).collect();
    o.sort_by(|&a, &b| v[b as usize].total_cmp(&v[a as usize]).then(a.cmp(&b)));
    o
}

/// The student's ranked classes for graphs.
pub fn student_ranked(c: &Classifier, graphs: &[SceneGraph]) -> Result<Vec<Vec<u32>>, BoxError> {
    let mut out = Vec::with_capacity(graphs.len());
    for chunk in graphs.chunks(256) {
        let refs: Vec<&SceneGraph> = chunk.iter().collect();
        for p in c.classify(&refs)? {
            out.push(p.top5.iter().map(|(k, _)| *k).collect());
        }
    }
    Ok(out)
}

/// The student's ranked classes for graphs, and its probability of the first.
pub fn student_ranked_with_confidence(
    c: &Classifier,
    graphs: &[SceneGraph],
) -> Result<(Vec<Vec<u32>>, Vec<f64>), BoxError> {
    let (mut ranked, mut sure) = (Vec::with_capacity(graphs.len()), Vec::new());
    for chunk in graphs.chunks(256) {
        let refs: Vec<&SceneGraph> = chunk.iter().collect();
        for p in c.classify(&refs)? {
            ranked.push(p.top5.iter().map(|(k, _)| *k).collect());
            sure.push(p.probability as f64);
        }
    }
    Ok((ranked, sure))
}

/// The confidences of [`teacher_ranked`]'s answers: for the single view, 1 − d₁/d₂ between
/// its best and second class distances; for the vote, the winner's share of the summed
/// reciprocal ranks.
pub fn teacher_confidences(q: &QuerySet) -> (Vec<f64>, Vec<f64>) {
    let mut nn = Vec::new();
    let mut vote = Vec::new();
    for (frames, _) in &q.sequences {
        let (d1, d2) = gcnloc_gcn::confidence::two_lowest(&q.rgb_distances[&frames[0]]);
        nn.push(gcnloc_gcn::confidence::ratio_confidence(d1, d2));
        let mut sum = vec![0f64; q.classes];
        for k in frames {
            for (s, r) in sum.iter_mut().zip(reciprocal_ranks(&q.rgb_distances[k])) {
                *s += r as f64;
            }
        }
        let total: f64 = sum.iter().sum();
        let top = sum.iter().copied().fold(0.0, f64::max);
        vote.push(if total > 0.0 { top / total } else { 0.0 });
    }
    (nn, vote)
}

/// The teacher's single-view ranking (RGB, first frame) and its vote over the W RGB frames.
pub fn teacher_ranked(q: &QuerySet) -> (Vec<Vec<u32>>, Vec<Vec<u32>>) {
    let mut nn = Vec::new();
    let mut vote = Vec::new();
    for (frames, _) in &q.sequences {
        let d = &q.rgb_distances[&frames[0]];
        nn.push(order_desc(&reciprocal_ranks(d)));
        let mut sum = vec![0f32; q.classes];
        for k in frames {
            for (s, r) in sum.iter_mut().zip(reciprocal_ranks(&q.rgb_distances[k])) {
                *s += r;
            }
        }
        vote.push(order_desc(&sum));
    }
    (nn, vote)
}

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub method: String,
    pub teacher: String,
    pub map: String,
    pub query: String,
    pub top1: f64,
    pub recall5: f64,
    pub n: usize,
    /// Average precision of its answers ranked by its confidence (gcnloc_gcn::confidence).
    pub ap: f64,
    /// The highest recall at 99 % and at 100 % precision.
    pub recall_at_p99: f64,
    pub recall_at_p100: f64,
    /// Expected calibration error of its confidence (15 bins).
    pub ece: f64,
    /// For a method with an abstention threshold chosen on the map (the default student):
    /// how often it says "I don't know", for queries of places in the map and not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abstention: Option<crate::student_data::Abstention>,
    /// Inference per query sequence, from its frames' descriptors (describing the images is
    /// common to all methods and not counted).
    pub ms_per_query: f64,
    /// With `--folds K`: the row's scores on each of the route's K stretches.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub folds: Option<Folds>,
}

/// A row's scores per route fold (`gcnloc eval --folds K`): the route cut into K contiguous
/// stretches of place classes, each fold its stretch's query sequences.
#[derive(Debug, Clone, Serialize)]
pub struct Folds {
    pub top1: Vec<f64>,
    pub ap: Vec<f64>,
    pub recall_at_p99: Vec<f64>,
    /// Query sequences per fold.
    pub n: Vec<usize>,
    /// Whether what the method fits was fitted without each fold's frames (the default
    /// student, and methods that fit nothing), or on the whole map (the paper's students,
    /// whose output layer needs every place's map images: in-sample).
    pub held_out: bool,
}

impl Folds {
    pub fn mean_top1(&self) -> f64 {
        self.top1.iter().sum::<f64>() / self.top1.len().max(1) as f64
    }

    pub fn min_top1(&self) -> f64 {
        self.top1.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

/// The fold of each query sequence when the route is cut into `k` contiguous stretches of
/// its `classes` place classes (class ids run along the route; a class is never cut): the
/// fold of its true class, or for a sequence of a place the map lacks, the fold of the
/// sequence before it (they are in route order).
pub fn fold_of_sequences(truth: &[Option<u32>], classes: usize, k: usize) -> Vec<usize> {
    let mut last = 0;
    truth
        .iter()
        .map(|t| {
            if let Some(c) = t {
                last = fold_of_class(*c, classes, k);
            }
            last
        })
        .collect()
}

/// The fold of place class `c` of `classes` when the route is cut into `k` stretches.
pub fn fold_of_class(c: u32, classes: usize, k: usize) -> usize {
    let k = k.max(1);
    (c as usize * k / classes.max(1)).min(k - 1)
}

impl Ranked<'_> {
    /// The scores of the sequences of each of `k` folds (`fold` per sequence).
    pub fn folds(&self, fold: &[usize], k: usize) -> Folds {
        let mut out = Folds {
            top1: Vec::new(),
            ap: Vec::new(),
            recall_at_p99: Vec::new(),
            n: Vec::new(),
            held_out: true,
        };
        for f in 0..k {
            let pick = |i: &usize| fold[*i] == f;
            let idx: Vec<usize> = (0..self.ranked.len()).filter(pick).collect();
            let ranked: Vec<Vec<u32>> = idx.iter().map(|&i| self.ranked[i].clone()).collect();
            let sure: Vec<f64> = idx.iter().map(|&i| self.sure[i]).collect();
            let truth: Vec<Option<u32>> = idx.iter().map(|&i| self.truth[i]).collect();
            let part = Ranked {
                ranked: &ranked,
                sure: &sure,
                truth: &truth,
            };
            let (s, c) = (score(&ranked, &truth), part.assessment());
            out.top1.push(s.top1);
            out.ap.push(c.ap);
            out.recall_at_p99.push(c.recall_at_p99);
            out.n.push(idx.len());
        }
        out
    }
}

/// What a row is scored from: one method's ranked classes per query sequence, its
/// confidence in each first answer, and the truths.
pub struct Ranked<'a> {
    pub ranked: &'a [Vec<u32>],
    pub sure: &'a [f64],
    pub truth: &'a [Option<u32>],
}

impl Ranked<'_> {
    /// How far its answers can be trusted (gcnloc_gcn::confidence).
    pub fn assessment(&self) -> Assessment {
        let answers: Vec<Answer> = self
            .ranked
            .iter()
            .zip(self.sure)
            .zip(self.truth)
            .map(|((r, &confidence), t)| Answer {
                correct: t.is_some() && r.first() == t.as_ref(),
                confidence,
                seen: t.is_some(),
            })
            .collect();
        assess(&answers)
    }

    /// Per query sequence: (truth, predicted class).
    pub fn answers(&self) -> Vec<(Option<u32>, u32)> {
        self.truth
            .iter()
            .zip(self.ranked)
            .map(|(t, r)| (*t, r.first().copied().unwrap_or(u32::MAX)))
            .collect()
    }
}

/// Per query sequence of one method: (truth, predicted class), and its confidence.
pub struct Detail {
    pub method: String,
    pub teacher: String,
    pub map: String,
    pub query: String,
    pub answers: Vec<(Option<u32>, u32)>,
    /// Per query sequence: the method's confidence in its answer.
    pub sure: Vec<f64>,
    /// Per query sequence: its first query frame (an index into the query's frames).
    pub first_frames: Vec<usize>,
    /// Per query sequence, with `--folds`: its route fold.
    pub fold_of: Option<Vec<usize>>,
    pub confidence: gcnloc_gcn::confidence::Assessment,
    pub classes: usize,
}

impl Detail {
    /// The header of [`Detail::write_csv`]'s lines.
    pub const CSV_HEADER: &'static str =
        "map,query,method,teacher,sequence,first_frame,fold,truth,answer,right,confidence";

    /// One line per query sequence (after [`Detail::CSV_HEADER`]): the sequence's index and
    /// first query frame, its route fold (empty without folds), the true place class (empty
    /// for a place the map lacks), the method's answer (empty for none), whether it is right
    /// (1 or 0), its confidence. Fields holding a comma or a quote are quoted.
    pub fn write_csv(&self, out: &mut impl std::io::Write) -> std::io::Result<()> {
        let field = gcnloc_truth::dataset::csv_field;
        let (map, query, method, teacher) = (
            field(&self.map),
            field(&self.query),
            field(&self.method),
            field(&self.teacher),
        );
        let some = |v: Option<u32>| v.map_or(String::new(), |v| v.to_string());
        for (i, &(truth, answer)) in self.answers.iter().enumerate() {
            let answer = (answer != u32::MAX).then_some(answer);
            let fold = self
                .fold_of
                .as_ref()
                .map_or(String::new(), |f| f[i].to_string());
            writeln!(
                out,
                "{map},{query},{method},{teacher},{i},{},{fold},{},{},{},{}",
                self.first_frames[i],
                some(truth),
                some(answer),
                (truth.is_some() && truth == answer) as u8,
                self.sure[i],
            )?;
        }
        Ok(())
    }
}

/// Methods whose per-class accuracy is plotted along the route, and whose precision–recall
/// and reliability are plotted.
pub const STRIP: [&str; 7] = [
    "teacher-nn/",
    "teacher-vote/",
    "seqslam/",
    "seqslam",
    "aligned-rr/",
    "student",
    "gcn-mvil-k3",
];

/// Wall time per stage of the eval.
#[derive(Default)]
pub struct Stages(pub Vec<(String, f64)>);

impl Stages {
    /// Runs `f`, adding its wall time to `stage`.
    pub fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        self.add(stage, t0.elapsed().as_secs_f64());
        out
    }

    pub fn add(&mut self, stage: &str, s: f64) {
        match self.0.iter_mut().find(|(n, _)| n == stage) {
            Some((_, total)) => *total += s,
            None => self.0.push((stage.to_string(), s)),
        }
    }

    pub fn print(&self, total: f64) {
        eprintln!("eval: wall time by stage");
        for (name, s) in &self.0 {
            eprintln!("  {name:<28} {s:>8.1} s");
        }
        let rest = total - self.0.iter().map(|(_, s)| s).sum::<f64>();
        eprintln!("  {:<28} {:>8.1} s", "other", rest.max(0.0));
        eprintln!("  {:<28} {total:>8.1} s", "total");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folds_are_contiguous_stretches_of_classes_and_score_their_own_sequences() {
        // 6 classes in 3 folds: {0, 1}, {2, 3}, {4, 5}; an unseen place takes the fold of the
        // sequence before it.
        let truth = [Some(0), Some(1), None, Some(2), Some(3), Some(5), None];
        let fold = fold_of_sequences(&truth, 6, 3);
        assert_eq!(fold, [0, 0, 0, 1, 1, 2, 2]);
        let ranked: Vec<Vec<u32>> = [0, 0, 4, 2, 1, 5, 5].iter().map(|&c| vec![c]).collect();
        let sure = [0.9, 0.8, 0.7, 0.9, 0.6, 0.9, 0.5];
        let r = Ranked {
            ranked: &ranked,
            sure: &sure,
            truth: &truth,
        };
        let f = r.folds(&fold, 3);
        assert_eq!(f.n, [3, 2, 2]);
        // Fold 0: right, wrong, unseen (wrong); fold 1: right, wrong; fold 2: right, unseen.
        assert_eq!(f.top1, [1.0 / 3.0, 0.5, 0.5]);
        assert_eq!(f.min_top1(), 1.0 / 3.0);
        assert!((f.mean_top1() - (1.0 / 3.0 + 1.0) / 3.0).abs() < 1e-12);
    }
}
