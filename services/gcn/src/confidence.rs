//! How far a localizer's answers can be trusted when it acts only above a confidence
//! threshold: the precision–recall curve, average precision, recall at 99 % and 100 %
//! precision, and the expected calibration error with its reliability diagram.
//!
//! Every query is answered with a confidence in [0, 1]. A threshold keeps the answers at or
//! above it: precision = right kept / kept, recall = right kept / queries whose place is in the
//! map (a query of a place the map lacks can only be a false answer; the right thing for it is
//! to abstain). AP integrates precision over recall, step by step down the thresholds.
//!
//! Each method's confidence is the natural one for its kind (docs/results.md): a student's
//! softmax probability, the teacher's distance ratio 1 − d₁/d₂ between its best and second
//! class, the vote's share of the summed reciprocal ranks, SeqSLAM's 1 − s₁/s₂ between its
//! best and second class's trajectory score.

use serde::Serialize;

/// One query's answer.
#[derive(Debug, Clone, Copy)]
pub struct Answer {
    pub correct: bool,
    /// In [0, 1]; higher is surer.
    pub confidence: f64,
    /// The query's true place is in the map.
    pub seen: bool,
}

/// Bins of the reliability diagram and the ECE.
pub const BINS: usize = 15;

/// One bin of the reliability diagram.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Bin {
    pub confidence: f64,
    pub accuracy: f64,
    pub n: usize,
}

/// What [`assess`] measures.
#[derive(Debug, Clone, Serialize)]
pub struct Assessment {
    /// Average precision: the area under the precision–recall curve.
    pub ap: f64,
    /// The highest recall at which precision is at least 0.99 (0 if never).
    pub recall_at_p99: f64,
    pub recall_at_p100: f64,
    /// Expected calibration error over [`BINS`] equal-width bins: Σ |accuracy − confidence|
    /// weighted by the bin's share of the queries.
    pub ece: f64,
    /// (threshold, recall, precision), from the highest threshold down.
    pub curve: Vec<(f64, f64, f64)>,
    pub reliability: Vec<Bin>,
}

/// Precision and recall over every threshold, and the calibration, of `answers`.
pub fn assess(answers: &[Answer]) -> Assessment {
    let positives = answers.iter().filter(|a| a.seen).count().max(1) as f64;
    let mut order: Vec<&Answer> = answers.iter().collect();
    order.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    let (mut kept, mut right) = (0usize, 0usize);
    let (mut ap, mut last_recall) = (0.0, 0.0);
    let (mut r99, mut r100) = (0.0f64, 0.0f64);
    let mut curve = Vec::new();
    let mut i = 0;
    while i < order.len() {
        // Answers of equal confidence are kept or dropped together.
        let threshold = order[i].confidence;
        while i < order.len() && order[i].confidence == threshold {
            kept += 1;
            right += order[i].correct as usize;
            i += 1;
        }
        let (recall, precision) = (right as f64 / positives, right as f64 / kept as f64);
        ap += (recall - last_recall) * precision;
        last_recall = recall;
        if precision >= 0.99 {
            r99 = r99.max(recall);
        }
        if precision >= 1.0 {
            r100 = r100.max(recall);
        }
        curve.push((threshold, recall, precision));
    }
    let mut sums = [(0.0f64, 0.0f64, 0usize); BINS];
    for a in answers {
        let b = ((a.confidence.clamp(0.0, 1.0) * BINS as f64) as usize).min(BINS - 1);
        sums[b].0 += a.confidence;
        sums[b].1 += a.correct as u8 as f64;
        sums[b].2 += 1;
    }
    let n = answers.len().max(1) as f64;
    let reliability: Vec<Bin> = sums
        .iter()
        .filter(|s| s.2 > 0)
        .map(|&(c, r, k)| Bin {
            confidence: c / k as f64,
            accuracy: r / k as f64,
            n: k,
        })
        .collect();
    let ece = reliability
        .iter()
        .map(|b| (b.accuracy - b.confidence).abs() * b.n as f64 / n)
        .sum();
    Assessment {
        ap,
        recall_at_p99: r99,
        recall_at_p100: r100,
        ece,
        curve,
        reliability,
    }
}

/// A distance ratio as a confidence: 1 − best / second (0 when the two are as near, 1 when
/// the best is at distance 0). For distances where lower is better.
pub fn ratio_confidence(best: f32, second: f32) -> f64 {
    if !(second.is_finite() && second > 0.0 && best.is_finite()) {
        return 0.0;
    }
    (1.0 - best as f64 / second as f64).clamp(0.0, 1.0)
}

/// The best and second-best (lowest) of `v`.
pub fn two_lowest(v: &[f32]) -> (f32, f32) {
    let mut best = (f32::INFINITY, f32::INFINITY);
    for &x in v {
        if x < best.0 {
            best = (x, best.0);
        } else if x < best.1 {
            best.1 = x;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(correct: bool, confidence: f64) -> Answer {
        Answer {
            correct,
            confidence,
            seen: true,
        }
    }

    #[test]
    fn precision_recall_by_hand() {
        // Four queries of known places, sorted: right .9, wrong .8, right .7, wrong .2 →
        // (R, P) = (1/4, 1), (1/4, 1/2), (1/2, 2/3), (1/2, 1/2); AP = 1/4·1 + 1/4·2/3.
        let c = assess(&[a(true, 0.9), a(false, 0.8), a(true, 0.7), a(false, 0.2)]);
        assert!((c.ap - (0.25 + 0.25 * 2.0 / 3.0)).abs() < 1e-12, "{}", c.ap);
        assert_eq!((c.recall_at_p100, c.recall_at_p99), (0.25, 0.25));
        assert_eq!(c.curve.len(), 4);
        // A query of a place the map lacks lowers precision, not the recall's denominator.
        let mut v = vec![a(true, 0.9), a(true, 0.5)];
        v.push(Answer {
            correct: false,
            confidence: 0.7,
            seen: false,
        });
        let c = assess(&v);
        assert_eq!(c.recall_at_p100, 0.5);
        assert!((c.curve.last().unwrap().1 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ties_are_one_threshold_and_ece_is_the_gap() {
        let c = assess(&[a(true, 0.5), a(false, 0.5)]);
        assert_eq!(c.curve.len(), 1);
        assert_eq!(c.recall_at_p100, 0.0);
        // Two answers at confidence 0.95, one right: accuracy 0.5 in that bin.
        let c = assess(&[a(true, 0.95), a(false, 0.95)]);
        assert!((c.ece - 0.45).abs() < 1e-12, "{}", c.ece);
        // Perfectly calibrated: 10 answers at 0.7, 7 right.
        let v: Vec<Answer> = (0..10).map(|i| a(i < 7, 0.7)).collect();
        assert!(assess(&v).ece < 1e-12);
    }

    #[test]
    fn distance_ratios() {
        assert_eq!(two_lowest(&[3.0, 1.0, 2.0]), (1.0, 2.0));
        assert!((ratio_confidence(1.0, 2.0) - 0.5).abs() < 1e-12);
        assert_eq!(ratio_confidence(2.0, 2.0), 0.0);
        assert_eq!(ratio_confidence(1.0, f32::INFINITY), 0.0);
    }
}
