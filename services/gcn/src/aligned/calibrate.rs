//! Making the aligned student's probability mean what it says (temperature scaling) and
//! choosing below which it answers "I don't know", on held-out map sequences only.

use super::score::{Best, Find};
use super::spec::{AlignedError, Calibration, RankedSequence};
use super::Aligner;
use crate::confidence::{assess, Answer};

/// The precision the abstention threshold is chosen for, on the held-out map sequences.
pub const TARGET_PRECISION: f64 = 0.99;

impl Aligner {
    /// Fits the [`Calibration`] on held-out labelled sequences: the temperature by the least
    /// mean negative log-likelihood (golden-section search over ln T in [−4, 4]), then the
    /// abstention threshold for [`TARGET_PRECISION`].
    ///
    /// `held_out`: labelled sequences of places the map has; `unknown`: sequences of places
    /// it lacks (every answer to them is wrong), which set the threshold but not the
    /// temperature.
    pub fn calibrate(
        &self,
        held_out: &[(RankedSequence, u32)],
        unknown: &[RankedSequence],
    ) -> Result<Calibration, AlignedError> {
        if held_out.is_empty() {
            return Err(AlignedError::Invalid(
                "no held-out sequences to calibrate on".into(),
            ));
        }
        let mut scratch = Vec::new();
        let bests: Vec<(Best, u32)> = held_out
            .iter()
            .map(|(q, label)| {
                self.validate(q)?;
                let best = self.best(&self.table, &q.nodes, &mut scratch, Find::Score);
                Ok((best, *label))
            })
            .collect::<Result<_, AlignedError>>()?;
        let unknown_bests: Vec<Best> = unknown
            .iter()
            .map(|q| {
                self.validate(q)?;
                Ok(self.best(&self.table, &q.nodes, &mut scratch, Find::Score))
            })
            .collect::<Result<_, AlignedError>>()?;
        let top = |log_scale: f32, b: &Best| -> f64 {
            self.probabilities(log_scale, b)
                .into_iter()
                .fold(0f32, f32::max) as f64
        };
        let answers = |log_scale: f32| -> Vec<(f64, bool, f64)> {
            bests
                .iter()
                .map(|(b, label)| {
                    let p = self.probabilities(log_scale, b);
                    let (mut top, mut arg) = (0f32, 0usize);
                    for (c, &v) in p.iter().enumerate() {
                        if v > top {
                            (top, arg) = (v, c);
                        }
                    }
                    let nll = -(p[*label as usize].max(1e-12) as f64).ln();
                    (top as f64, arg as u32 == *label, nll)
                })
                .collect()
        };
        let nll = |ln_t: f64| -> f64 {
            let a = answers(self.student.log_scale - ln_t as f32);
            a.iter().map(|x| x.2).sum::<f64>() / a.len() as f64
        };
        let (mut lo, mut hi) = (-4.0f64, 4.0f64);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..60 {
            let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if nll(x1) <= nll(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        let ln_t = (lo + hi) / 2.0;
        // The ECE on the known places (what the temperature is fitted to); the threshold on
        // them and the unknown ones together.
        let assessed = |log_scale: f32, with_unknown: bool| {
            let mut v: Vec<Answer> = answers(log_scale)
                .iter()
                .map(|&(confidence, correct, _)| Answer {
                    correct,
                    confidence,
                    seen: true,
                })
                .collect();
            if with_unknown {
                v.extend(unknown_bests.iter().map(|b| Answer {
                    correct: false,
                    confidence: top(log_scale, b),
                    seen: false,
                }));
            }
            assess(&v)
        };
        let calibrated = self.student.log_scale - ln_t as f32;
        let before = assessed(self.student.log_scale, false);
        let after = assessed(calibrated, true);
        let after_known = assessed(calibrated, false);
        // The lowest threshold whose kept answers are precise enough (the curve runs from the
        // highest threshold down).
        let chosen = after
            .curve
            .iter()
            .rev()
            .find(|&&(_, _, precision)| precision >= TARGET_PRECISION)
            .copied();
        let (abstain_below, precision, answered) = match chosen {
            Some((t, recall, precision)) => (t as f32, precision as f32, recall as f32),
            None => (1.0, 0.0, 0.0),
        };
        Ok(Calibration {
            temperature: ln_t.exp() as f32,
            abstain_below,
            held_out: held_out.len() + unknown.len(),
            ece_before: before.ece as f32,
            ece_after: after_known.ece as f32,
            precision,
            answered,
        })
    }
}
