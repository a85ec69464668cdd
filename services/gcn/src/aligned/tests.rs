//! The aligned student against its definition worked out by hand and by brute force.

use super::score::Find;
use super::spec::basis;
use super::training::Scratch;
use super::*;
use crate::model::Rng;
use crate::prediction::Prediction;

fn spec(k: usize, reach: usize) -> AlignedSpec {
    AlignedSpec {
        teachers: 1,
        attributes: gcnloc_contract::messages::Attribute::ALL[..k].to_vec(),
        window: 3,
        spacing_m: 0.0,
        top_k: 4,
        reach,
    }
}

/// A sequence whose frame t sees image `start + t` first, then distractors.
fn sequence(start: u32, k: usize, n: u32) -> RankedSequence {
    let mut nodes = Vec::new();
    for t in 0..3 {
        for slot in 0..k as u32 {
            let j = start + t;
            nodes.push(vec![j, (j + 7 + slot) % n, (j + 13) % n]);
        }
    }
    RankedSequence { nodes, label: None }
}

#[test]
fn the_aligned_sum_scores_worked_out_on_paper() {
    // 8 images, classes 0 0 0 0 1 1 1 1; RGB only, no reach.
    let s = spec(1, 0);
    let a = Aligner::new(s.aligned_sum(), vec![0, 0, 0, 0, 1, 1, 1, 1], 2).unwrap();
    // Frame 0 lists [4, 0], frame 1 [1, 5], frame 2 [6, 2].
    let q = RankedSequence {
        nodes: vec![vec![4, 0], vec![1, 5], vec![6, 2]],
        label: None,
    };
    let best = a.best(&a.table, &q.nodes, &mut Vec::new(), Find::ScoreAndPlace);
    // s(4) = 1 (frame 0 at 4) + ½ (frame 1 sees 5) + 1 (frame 2 sees 6) = 2.5.
    // s(0) = ½ + 1 + ½ = 2.
    assert_eq!(best.score, [2.0, 2.5]);
    assert_eq!(best.at, [0, 4]);
    assert_eq!(a.classify(&q).unwrap().class, 1);
}

/// s(m) and each class's first best alignment, by the definition (the module doc): one
/// image at a time, φ worked out each time, one scan of the map.
fn scores_by_definition(a: &Aligner, q: &RankedSequence) -> (Vec<f32>, Vec<usize>) {
    let spec = &a.student.spec;
    let n = a.map_classes.len() as isize;
    let mut s = vec![0f32; n as usize];
    for (node, list) in q.nodes.iter().enumerate() {
        let t = (node / spec.attributes.len()) as isize;
        for (p, &j) in list.iter().take(spec.top_k).enumerate() {
            let phi = basis(p, spec.top_k);
            for o in 0..spec.offsets() {
                let m = j as isize - t - (o as isize - spec.reach as isize);
                if (0..n).contains(&m) {
                    let w = &a.student.weights[spec.index(node, o, 0)..];
                    s[m as usize] += w[0] * phi[0] + w[1] * phi[1] + w[2] * phi[2];
                }
            }
        }
    }
    let (mut score, mut at) = (vec![f32::NEG_INFINITY; a.classes], vec![0; a.classes]);
    for (m, (&v, &c)) in s.iter().zip(&a.map_classes).enumerate() {
        if v > score[c as usize] {
            (score[c as usize], at[c as usize]) = (v, m);
        }
    }
    (score, at)
}

#[test]
fn scores_equal_the_definition_bit_for_bit() {
    let n = 90u32;
    // Classes in runs, one class coming back later, one without images.
    let classes: Vec<u32> = (0..n)
        .map(|j| if j % 17 == 3 { 5 } else { j / 20 })
        .collect();
    for reach in [0, 2] {
        let mut student = spec(2, reach).aligned_sum();
        let mut rng = Rng::new(8 + reach as u64);
        student
            .weights
            .iter_mut()
            .for_each(|w| *w += rng.unit() as f32 - 0.5);
        let a = Aligner::new(student, classes.clone(), 7).unwrap();
        for start in 0..40 {
            let mut q = sequence(start * 2, 2, n);
            q.nodes[1].push(rng.below(n as usize) as u32);
            let (score, at) = scores_by_definition(&a, &q);
            let best = a.best(&a.table, &q.nodes, &mut Vec::new(), Find::ScoreAndPlace);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&best.score),
                bits(&score),
                "reach {reach}, start {start}"
            );
            assert_eq!(best.at, at, "reach {reach}, start {start}");
            let only = a.best(&a.table, &q.nodes, &mut Vec::new(), Find::Score);
            assert_eq!(only.score, score);
            assert!(score[6] == f32::NEG_INFINITY && score[5].is_finite());
        }
    }
}

#[test]
fn many_sequences_at_once_get_the_answers_of_one_at_a_time() {
    let n = 30u32;
    let mut student = spec(2, 1).aligned_sum();
    let mut rng = Rng::new(4);
    student
        .weights
        .iter_mut()
        .for_each(|w| *w += rng.unit() as f32 - 0.5);
    let a = Aligner::new(student, (0..n).map(|j| j / 6).collect(), 5).unwrap();
    let qs: Vec<RankedSequence> = (0..12).map(|i| sequence(i * 2, 2, n)).collect();
    let many = a.classify_many(&qs).unwrap();
    let one: Vec<Prediction> = qs.iter().map(|q| a.classify(q).unwrap()).collect();
    assert_eq!(many, one);
    assert!(many.iter().any(|p| p.class != many[0].class), "{many:?}");
    let mut bad = qs.clone();
    bad[5].nodes.pop();
    assert!(a
        .classify_many(&bad)
        .unwrap_err()
        .to_string()
        .contains("5 nodes"));
    assert!(Aligner::new(spec(1, 0).aligned_sum(), vec![], 0).is_err());
}

#[test]
fn bad_sequences_are_refused_by_name() {
    let a = Aligner::new(spec(1, 1).aligned_sum(), vec![0; 5], 1).unwrap();
    let e = a
        .classify(&RankedSequence {
            nodes: vec![vec![0]; 2],
            label: None,
        })
        .unwrap_err();
    assert!(e.to_string().contains("2 nodes"), "{e}");
    let e = a
        .classify(&RankedSequence {
            nodes: vec![vec![9]; 3],
            label: None,
        })
        .unwrap_err();
    assert!(e.to_string().contains("map image 9"), "{e}");
    assert!(Aligner::new(spec(1, 1).aligned_sum(), vec![3], 2).is_err());
}

#[test]
fn the_gradient_matches_finite_differences() {
    let s = spec(2, 1);
    let n = 20u32;
    let classes: Vec<u32> = (0..n).map(|j| j / 5).collect();
    let mut student = s.aligned_sum();
    let mut rng = Rng::new(3);
    for w in &mut student.weights {
        *w += rng.unit() as f32 * 0.5;
    }
    student.log_scale = 0.3;
    let a = Aligner::new(student.clone(), classes, 4).unwrap();
    let q = sequence(6, 2, n);
    let params: Vec<f32> = student
        .weights
        .iter()
        .copied()
        .chain([student.log_scale])
        .collect();
    let loss_and_gradient = |p: &[f32], grad: &mut [f32]| {
        let (w, log_scale) = p.split_at(p.len() - 1);
        let table = a.contributions(w);
        let scratch = &mut Scratch::default();
        a.loss_and_gradient((&table, log_scale[0]), &q.nodes, 3, scratch, grad)
    };
    let mut grad = vec![0f32; params.len()];
    loss_and_gradient(&params, &mut grad);
    let loss = |p: &[f32]| loss_and_gradient(p, &mut vec![0f32; p.len()]).0 as f64;
    let h = 1e-2f32;
    let mut checked = 0;
    for i in 0..params.len() {
        let (mut up, mut down) = (params.clone(), params.clone());
        up[i] += h;
        down[i] -= h;
        let numeric = (loss(&up) - loss(&down)) / (2.0 * h as f64);
        assert!(
            (numeric - grad[i] as f64).abs() < 2e-3 + 0.02 * numeric.abs(),
            "parameter {i}: numeric {numeric}, analytic {}",
            grad[i]
        );
        checked += (grad[i] != 0.0) as usize;
    }
    assert!(
        checked > 10,
        "only {checked} non-zero gradients were checked"
    );
}

#[test]
fn training_learns_an_attribute_the_sum_ignores() {
    // Slot 0 (the sum's) points at a wrong place; slot 1 at the right one: training must
    // learn to trust slot 1, which the aligned sum cannot.
    let s = spec(2, 0);
    let n = 40usize;
    let classes: Vec<u32> = (0..n as u32).map(|j| j / 5).collect();
    let mut versions = Vec::new();
    for j in 0..n {
        let wrong = ((j + 17) % n) as u32;
        versions.push(vec![vec![vec![wrong], vec![j as u32]]]);
    }
    let sequences: Vec<(Vec<usize>, u32)> = (0..n - 3)
        .filter(|&j| classes[j] == classes[j + 2])
        .map(|j| ((j..j + 3).collect(), classes[j]))
        .collect();
    let set = TrainingSet {
        versions,
        sequences,
    };
    let opts = AlignedTraining {
        epochs: 30,
        pull: 0.0,
        ..Default::default()
    };
    let before = Aligner::new(s.aligned_sum(), classes.clone(), 8).unwrap();
    let student = train_aligned(&s, classes.clone(), 8, &set, &opts, |_| {}).unwrap();
    let after = Aligner::new(student, classes, 8).unwrap();
    let accuracy = |a: &Aligner| {
        let mut rng = Rng::new(1);
        (0..set.sequences.len())
            .filter(|&i| {
                let (q, y) = set.draw(i, &mut rng);
                a.classify(&q).unwrap().class == y
            })
            .count() as f64
            / set.sequences.len() as f64
    };
    assert!(accuracy(&before) < 0.2, "the sum: {}", accuracy(&before));
    assert!(accuracy(&after) > 0.9, "trained: {}", accuracy(&after));
    let stored = crate::student::StoredStudent::Aligned(after.student.clone());
    let back = crate::student::StoredStudent::from_bytes(&stored.to_bytes().unwrap());
    assert_eq!(back.unwrap(), stored);
}

/// Map-side normalisation: a map image in every training list counts less, one in none more
/// (a tenth of the mean count at most), power 0 changes nothing; a student's weights scale
/// each listed image's contribution, and a student with weights of the wrong count is refused.
#[test]
fn map_weights_count_a_hub_less_and_scale_its_contributions() {
    // Four map images; image 0 is in every list, image 3 in none.
    let versions = (0..4u32)
        .map(|j| vec![vec![vec![0, j.min(2)]]])
        .collect::<Vec<_>>();
    let set = TrainingSet {
        versions,
        sequences: vec![(vec![0], 0)],
    };
    let w = map_weights(&set, 4, 2, 0.5);
    // Counts 5, 1, 2, 0 (mean 2): (2/5)^0.5, (2/1)^0.5, 1, (2/0.2)^0.5.
    let want = [0.4f32.sqrt(), 2f32.sqrt(), 1.0, 10f32.sqrt()];
    for (a, b) in w.iter().zip(want) {
        assert!((a - b).abs() < 1e-6, "{w:?}");
    }
    assert!(map_weights(&set, 4, 2, 0.0).is_empty());
    let s = AlignedSpec {
        teachers: 1,
        attributes: vec![gcnloc_contract::messages::Attribute::Rgb],
        window: 1,
        spacing_m: 0.0,
        top_k: 2,
        reach: 0,
    };
    let q = RankedSequence {
        nodes: vec![vec![0, 1]],
        label: None,
    };
    let plain = Aligner::new(s.aligned_sum(), vec![0, 1, 2, 3], 4).unwrap();
    let mut weighted = s.aligned_sum();
    weighted.map_weights = vec![0.5, 1.0, 1.0, 1.0];
    let weighted = Aligner::new(weighted, vec![0, 1, 2, 3], 4).unwrap();
    let mut buf = Vec::new();
    let (a, b) = (
        plain
            .best(&plain.table, &q.nodes, &mut buf, Find::Score)
            .score,
        weighted
            .best(&weighted.table, &q.nodes, &mut buf, Find::Score)
            .score,
    );
    assert_eq!(b[0], a[0] * 0.5);
    assert_eq!(b[1], a[1]);
    let mut wrong = s.aligned_sum();
    wrong.map_weights = vec![1.0; 3];
    assert!(Aligner::new(wrong, vec![0, 1, 2, 3], 4).is_err());
}
