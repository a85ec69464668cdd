//! The methods of `gcnloc eval` on one (map, query) pair under one teacher, a step each, in
//! the order of the table: the teacher alone (single view and vote), SeqSLAM over the
//! teacher's distances and on thumbnails, the unlearned aligned sum and the default student
//! that starts from it, and the paper's students on each graph kind. Every step adds its
//! rows (and the details of the plotted methods) to a [`Scoring`] and its wall time to the
//! stages.

use crate::cache::DescriptorCache;
use crate::describe::{Describer, View};
use crate::paper::{fit_student, Fit};
use crate::query::{self, MapSide, QueryDescriptors};
use crate::score::{
    fold_of_class, fold_of_sequences, score, student_ranked_with_confidence, teacher_confidences,
    teacher_ranked, Detail, Ranked, Row, Stages, STRIP,
};
use crate::seqslam::{difference_matrix, ranked_classes, row_sums, search_sequences, SeqSlam};
use crate::student_data::{self, Abstention, StudentArgs};
use crate::BoxError;
use gcnloc_contract::graph::{GraphKind, NodeFeature, SceneGraph, SelfFeatures};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_gcn::aligned::{AlignedStudent, Aligner, TrainingSet};
use gcnloc_gcn::confidence::{ratio_confidence, two_lowest};
use gcnloc_gcn::student::{Classifier, GraphSpec};
use gcnloc_gcn::train::TrainOptions;
use gcnloc_teacher::database::MapDatabase;
use gcnloc_truth::traversal::GroundTruthArgs;
use std::collections::HashMap;
use std::time::Instant;

/// One (map, query) pair under one teacher, ready to score: the map's bundle and side, the
/// query described for every view the methods read, and the truth per scored sequence.
pub struct Pair<'a> {
    pub map_spec: &'a str,
    pub query_spec: &'a str,
    pub side: MapSide<'a>,
    pub query: &'a gcnloc_truth::traversal::Traversal,
    pub described: &'a QueryDescriptors,
    /// The teacher's short id (the rows' `teacher`, `teacher-nn/<id>`).
    pub teacher: String,
    /// Route folds (`gcnloc eval --folds K`): 0 or 1 for none.
    pub folds: usize,
}

impl Pair<'_> {
    fn bundle(&self) -> &MapBundle {
        self.side.bundle
    }

    /// The truth of every scored sequence, in the map's class ids.
    pub fn truth(&self) -> Vec<Option<u32>> {
        self.described.sequences.iter().map(|(_, t)| *t).collect()
    }

    /// The first query frame of every scored sequence.
    fn first_frames(&self) -> Vec<usize> {
        self.described.sequences.iter().map(|(f, _)| f[0]).collect()
    }

    /// The route fold of every scored sequence (see [`fold_of_sequences`]), with `--folds`.
    fn fold_of(&self) -> Option<Vec<usize>> {
        (self.folds > 1)
            .then(|| fold_of_sequences(&self.truth(), self.bundle().classes.len(), self.folds))
    }
}

/// The rows of an eval so far, the details of the plotted methods, and the wall time per
/// stage.
#[derive(Default)]
pub struct Scoring {
    pub rows: Vec<Row>,
    pub details: Vec<Detail>,
    pub stages: Stages,
    /// While a teacher fitted per route fold runs for one fold (see [`Scoring::fold_teacher`]).
    stitch: Option<Stitch>,
}

/// The answers of a teacher fitted per route fold, gathered fold by fold: the run for fold
/// k keeps only its answers to fold k's sequences, and each method's row is made once every
/// fold has run ([`Scoring::stitch_rows`]).
struct Stitch {
    fold: usize,
    /// `rows` and `details` before the first fold's run (its runs' own rows are dropped).
    rows_before: usize,
    details_before: usize,
    parts: Vec<Stitched>,
}

/// One method's answers over the fold runs.
struct Stitched {
    method: String,
    teacher: String,
    map: String,
    query: String,
    ranked: Vec<Vec<u32>>,
    sure: Vec<f64>,
    truth: Vec<Option<u32>>,
    first_frames: Vec<usize>,
    fold_of: Vec<usize>,
    folds: usize,
    /// The folds whose answers are in.
    filled: Vec<bool>,
    secs: f64,
}

impl Scoring {
    /// Scores one method's answers on `pair` into a row (and a detail when it is plotted);
    /// `secs` is its inference time over all sequences. While a per-fold teacher runs, the
    /// fold's answers are also kept for [`Scoring::stitch_rows`].
    fn add(&mut self, pair: &Pair, method: &str, teacher: &str, r: Ranked, secs: f64) -> &mut Row {
        let fold_of = pair.fold_of();
        if let (Some(st), Some(fold_of)) = (self.stitch.as_mut(), &fold_of) {
            st.keep(pair, method, teacher, &r, fold_of, secs);
        }
        let (row, detail) = row_of(
            (method, teacher, pair.map_spec, pair.query_spec),
            r,
            &pair.first_frames(),
            secs,
            fold_of.as_deref().map(|f| (f, pair.folds)),
        );
        self.details.extend(detail);
        self.rows.push(row);
        self.rows.last_mut().expect("just pushed")
    }

    /// The next methods run under a teacher fitted without route fold `fold`'s frames (a
    /// `{fold}` teacher spec): only their answers to that fold's sequences count. The first
    /// call starts the gathering; [`Scoring::stitch_rows`] ends it.
    pub fn fold_teacher(&mut self, fold: usize) {
        let (rows, details) = (self.rows.len(), self.details.len());
        let st = self.stitch.get_or_insert_with(|| Stitch {
            fold,
            rows_before: rows,
            details_before: details,
            parts: Vec::new(),
        });
        st.fold = fold;
    }

    /// Ends a per-fold teacher: its fold runs' rows are replaced by one row per method, made
    /// from each fold's answers to its own sequences. A method some fold did not run, or
    /// fold runs that scored different sequences, is an error.
    pub fn stitch_rows(&mut self) -> Result<(), BoxError> {
        let Some(st) = self.stitch.take() else {
            return Ok(());
        };
        let runs = self.rows.split_off(st.rows_before);
        self.details.truncate(st.details_before);
        for p in st.parts {
            if let Some(k) = p.filled.iter().position(|f| !f) {
                return Err(crate::failed(format!(
                    "{} ({} → {}): no answers under fold {k}'s teacher (not run, or it scored \
                     other sequences than the other folds' teachers)",
                    p.method, p.map, p.query
                )));
            }
            let same = |r: &&Row| (&r.method, &r.map, &r.query) == (&p.method, &p.map, &p.query);
            let held_out = runs
                .iter()
                .filter(same)
                .all(|r| r.folds.as_ref().is_none_or(|f| f.held_out));
            let r = Ranked {
                ranked: &p.ranked,
                sure: &p.sure,
                truth: &p.truth,
            };
            let (mut row, detail) = row_of(
                (&p.method, &p.teacher, &p.map, &p.query),
                r,
                &p.first_frames,
                p.secs,
                Some((&p.fold_of, p.folds)),
            );
            if let Some(f) = row.folds.as_mut() {
                f.held_out = held_out;
            }
            self.rows.push(row);
            self.details.extend(detail);
        }
        Ok(())
    }
}

impl Stitch {
    /// Keeps `r`'s answers to the sequences of this run's fold.
    fn keep(
        &mut self,
        pair: &Pair,
        method: &str,
        teacher: &str,
        r: &Ranked,
        fold_of: &[usize],
        secs: f64,
    ) {
        let key = (method, pair.map_spec, pair.query_spec);
        let at = match self
            .parts
            .iter()
            .position(|p| (p.method.as_str(), p.map.as_str(), p.query.as_str()) == key)
        {
            Some(i) => i,
            None => {
                let n = r.ranked.len();
                self.parts.push(Stitched {
                    method: method.into(),
                    teacher: teacher.into(),
                    map: pair.map_spec.into(),
                    query: pair.query_spec.into(),
                    ranked: vec![Vec::new(); n],
                    sure: vec![0.0; n],
                    truth: r.truth.to_vec(),
                    first_frames: pair.first_frames(),
                    fold_of: fold_of.to_vec(),
                    folds: pair.folds,
                    filled: vec![false; pair.folds],
                    secs: 0.0,
                });
                self.parts.len() - 1
            }
        };
        let p = &mut self.parts[at];
        // Every fold's run must score the same sequences (the same query, cut the same way);
        // a run that does not leaves its fold unfilled, which stitch_rows reports.
        if p.truth != r.truth || p.fold_of != fold_of {
            return;
        }
        for (i, _) in fold_of.iter().enumerate().filter(|(_, f)| **f == self.fold) {
            p.ranked[i] = r.ranked[i].clone();
            p.sure[i] = r.sure[i];
        }
        p.filled[self.fold] = true;
        p.secs += secs * fold_of.iter().filter(|f| **f == self.fold).count() as f64
            / fold_of.len().max(1) as f64;
    }
}

/// A method's row (and its detail, when it is plotted) from its answers `r`: `what` is
/// (method, teacher, map, query), `first_frames` every sequence's first query frame, `secs`
/// its inference time over all sequences, `folds` the route fold of every sequence and the
/// number of folds.
fn row_of(
    (method, teacher, map, query): (&str, &str, &str, &str),
    r: Ranked,
    first_frames: &[usize],
    secs: f64,
    folds: Option<(&[usize], usize)>,
) -> (Row, Option<Detail>) {
    let s = score(r.ranked, r.truth);
    let c = r.assessment();
    let detail = STRIP
        .iter()
        .any(|m| method == *m || (m.ends_with('/') && method.starts_with(m)))
        .then(|| Detail {
            method: method.into(),
            teacher: teacher.into(),
            map: map.into(),
            query: query.into(),
            answers: r.answers(),
            sure: r.sure.to_vec(),
            first_frames: first_frames.to_vec(),
            fold_of: folds.map(|(f, _)| f.to_vec()),
            confidence: c.clone(),
            classes: r.ranked.first().map_or(0, |r| r.len()),
        });
    let row = Row {
        method: method.into(),
        teacher: teacher.into(),
        map: map.into(),
        query: query.into(),
        top1: s.top1,
        recall5: s.recall5,
        n: s.n,
        ap: c.ap,
        recall_at_p99: c.recall_at_p99,
        recall_at_p100: c.recall_at_p100,
        ece: c.ece,
        abstention: None,
        ms_per_query: secs * 1e3 / s.n.max(1) as f64,
        folds: folds.map(|(f, k)| r.folds(f, k)),
    };
    (row, detail)
}

/// The teacher alone: its single view (RGB, the sequence's first frame) and its vote over
/// the W frames.
pub fn teacher(pair: &Pair, out: &mut Scoring) -> Result<(), BoxError> {
    let truth = pair.truth();
    let t0 = Instant::now();
    let rgb = out.stages.time("rank (class vectors)", || {
        pair.described.vectors(
            pair.bundle(),
            &[View::Whole(Attribute::Rgb)],
            NodeFeature::ReciprocalRank,
        )
    })?;
    let ((nn, vote), (nn_sure, vote_sure)) = out.stages.time("score", || {
        (teacher_ranked(&rgb), teacher_confidences(&rgb))
    });
    let secs = t0.elapsed().as_secs_f64();
    let tid = &pair.teacher;
    let single = Ranked {
        ranked: &nn,
        sure: &nn_sure,
        truth: &truth,
    };
    out.add(pair, &format!("teacher-nn/{tid}"), tid, single, secs);
    let voted = Ranked {
        ranked: &vote,
        sure: &vote_sure,
        truth: &truth,
    };
    out.add(pair, &format!("teacher-vote/{tid}"), tid, voted, secs);
    Ok(())
}

/// SeqSLAM's answer for every query sequence, with its confidence (1 − s₁/s₂ between the
/// best trajectory score of the best and of the second class). `column(k)` is query frame
/// k's difference column against the n map images: columns are made as the sequences need
/// them and dropped after (`seqslam::search_sequences`), so memory grows with the map, not
/// with map × queries. Two threads, one half of the sequences each.
fn seqslam_ranked(
    n: usize,
    sequences: &[query::Scored],
    column: impl Fn(usize) -> Vec<f32> + Sync,
    map_classes: &[u32],
    classes: usize,
) -> (Vec<Vec<u32>>, Vec<f64>) {
    let s = SeqSlam::default();
    let run = |part: &[query::Scored]| -> Vec<(Vec<u32>, f64)> {
        let frames: Vec<&[usize]> = part.iter().map(|(f, _)| f.as_slice()).collect();
        let mut out = Vec::with_capacity(part.len());
        search_sequences(&s, n, &frames, &column, |_, starts| {
            let mut best = vec![f32::INFINITY; classes];
            for (v, &c) in starts.iter().zip(map_classes) {
                best[c as usize] = best[c as usize].min(*v);
            }
            let (b1, b2) = two_lowest(&best);
            out.push((
                ranked_classes(starts, map_classes, classes),
                ratio_confidence(b1, b2),
            ));
        });
        out
    };
    let (first, second) = sequences.split_at(sequences.len().div_ceil(2));
    let (a, b) = std::thread::scope(|scope| {
        let a = scope.spawn(|| run(first));
        let b = run(second);
        (a.join().expect("the SeqSLAM thread panicked"), b)
    });
    a.into_iter().chain(b).unzip()
}

/// SeqSLAM over the difference columns `column` ([`seqslam_ranked`]) scored into the row
/// `method` of `teacher`; its time (stage `seqslam`) counted from `t0`.
fn seqslam_row(
    pair: &Pair,
    column: impl Fn(usize) -> Vec<f32> + Sync,
    (method, teacher): (&str, &str),
    t0: Instant,
    out: &mut Scoring,
) {
    let bundle = pair.bundle();
    let truth = pair.truth();
    let map_classes = student_data::map_classes(bundle);
    let (n, classes) = (bundle.frames.len(), bundle.classes.len());
    let sequences = &pair.described.sequences;
    let (ranked, sure) = seqslam_ranked(n, sequences, column, &map_classes, classes);
    let secs = t0.elapsed().as_secs_f64();
    out.stages.add("seqslam", secs);
    let r = Ranked {
        ranked: &ranked,
        sure: &sure,
        truth: &truth,
    };
    out.add(pair, method, teacher, r, secs);
}

/// SeqSLAM over the teacher's distances (RGB descriptors, L2).
pub fn seqslam_teacher(pair: &Pair, out: &mut Scoring) -> Result<(), BoxError> {
    let (bundle, qd) = (pair.bundle(), pair.described);
    let db = MapDatabase::from_bundle(bundle, Attribute::Rgb)?;
    let t0 = Instant::now();
    let n = bundle.frames.len();
    // Map image i against query frame k, by the difference itself summed in order (the
    // sum ‖q‖² + ‖x‖² − 2 q·x, or even another summation order, moves this row by a
    // point on the Nordland halves: the contrast enhancement magnifies the last bits
    // where the local spread is near zero — docs/results.md).
    let map_rows = db.descriptors(0..n);
    let column = |k: usize| -> Vec<f32> {
        let q = &qd.descriptors[&k][0];
        let mut d = row_sums(&map_rows, q, db.dim(), |a, b| (a - b) * (a - b));
        d.iter_mut().for_each(|v| *v = v.sqrt());
        d
    };
    let tid = &pair.teacher;
    seqslam_row(pair, column, (&format!("seqslam/{tid}"), tid), t0, out);
    Ok(())
}

/// SeqSLAM proper: on thumbnails of the map and query frames (the same for every teacher).
pub fn seqslam_thumbnails(
    pair: &Pair,
    cache: Option<&DescriptorCache>,
    out: &mut Scoring,
) -> Result<(), BoxError> {
    let (bundle, qd, side) = (pair.bundle(), pair.described, &pair.side);
    let positions = query::map_positions(bundle, side.traversal, side.spec)?;
    let mut columns: Vec<usize> = qd.descriptors.keys().copied().collect();
    columns.sort_unstable();
    let rgb_only = [View::Whole(Attribute::Rgb)];
    let no_state = [Vec::new()];
    let thumbs = |traversal, frames: &[usize]| -> Result<Vec<f32>, BoxError> {
        let describer = Describer {
            traversal,
            teacher: "thumbnail",
            views: &rgb_only,
            states: &no_state,
            settings: &bundle.attribute_settings,
            augment: None,
            cache,
            workers: side.workers,
        };
        Ok(describer
            .describe(frames, "thumbnails")?
            .into_iter()
            .flat_map(|(_, d)| d.into_iter().next().expect("one view"))
            .collect())
    };
    let map_t = out.stages.time("describe (thumbnails)", || {
        thumbs(side.traversal, &positions)
    })?;
    let query_t = out
        .stages
        .time("describe (thumbnails)", || thumbs(pair.query, &columns))?;
    let t0 = Instant::now();
    let dim = gcnloc_teacher::thumbnail::WIDTH * gcnloc_teacher::thumbnail::HEIGHT;
    let at: HashMap<usize, usize> = columns.iter().enumerate().map(|(j, &k)| (k, j)).collect();
    let column = |k: usize| difference_matrix(&map_t, &query_t[at[&k] * dim..][..dim], dim);
    seqslam_row(pair, column, ("seqslam", "thumbnail"), t0, out);
    Ok(())
}

/// The unlearned aligned sum of image-level reciprocal ranks (`aligned-rr/<teacher>`), and
/// the default student (`student`) that starts from it: trained on the map, calibrated on
/// held-out map sequences, with how often it says "I don't know". Given several pairs — the
/// same map and query under several teachers (`hog&onnx:…`) — it reads every teacher's node
/// lists side by side (the slots of the first teacher's attributes, then the next's), and
/// the rows are the teachers' together (`aligned-rr/hog&onnx:…`).
pub fn aligned(
    pairs: &[&Pair],
    args: &StudentArgs,
    seed: u64,
    out: &mut Scoring,
) -> Result<(), BoxError> {
    let Some(&pair) = pairs.first() else {
        return Err("the default student needs a teacher".into());
    };
    let bundle = pair.bundle();
    let truth = pair.truth();
    let one = args.spec(pair.side.gt)?;
    let spec = student_data::side_by_side(&one, pairs.len());
    for p in &pairs[1..] {
        if p.truth() != truth
            || student_data::map_classes(p.bundle()) != student_data::map_classes(bundle)
        {
            return Err(format!(
                "teachers {} and {}: their maps or query sequences differ (one student cannot read both)",
                pair.teacher, p.teacher
            )
            .into());
        }
    }
    let sequences = out.stages.time("rank (image lists)", || {
        student_data::query_sequences_beside(pairs.iter().map(|p| (p.bundle(), p.described)), &one)
    })?;
    type Answers = (Vec<Vec<u32>>, Vec<f64>);
    // A student's ranked classes and confidence for the sequences `pick` takes, into their
    // slots of `answers`; the seconds it took.
    let answer_into = |student: AlignedStudent,
                       answers: &mut Answers,
                       pick: &dyn Fn(usize) -> bool|
     -> Result<f64, BoxError> {
        let c = Aligner::new(
            student,
            student_data::map_classes(bundle),
            bundle.classes.len(),
        )?;
        let t0 = Instant::now();
        for (i, q) in sequences.iter().enumerate().filter(|(i, _)| pick(*i)) {
            let p = c.classify(q)?;
            answers.0[i] = p.top5.iter().map(|(k, _)| *k).collect();
            answers.1[i] = p.probability as f64;
        }
        Ok(t0.elapsed().as_secs_f64())
    };
    let empty = || -> Answers {
        (
            vec![Vec::new(); sequences.len()],
            vec![0.0; sequences.len()],
        )
    };
    let answer = |student: AlignedStudent| -> Result<(Answers, f64), BoxError> {
        let mut answers = empty();
        let secs = answer_into(student, &mut answers, &|_| true)?;
        Ok((answers, secs))
    };
    let ((ranked, sure), secs) = out.stages.time("score", || answer(spec.aligned_sum()))?;
    let tid = &pairs
        .iter()
        .map(|p| p.teacher.as_str())
        .collect::<Vec<_>>()
        .join("&");
    let r = Ranked {
        ranked: &ranked,
        sure: &sure,
        truth: &truth,
    };
    out.add(pair, &format!("aligned-rr/{tid}"), tid, r, secs);
    eprintln!("eval: training student ...");
    // The map's training (and calibration) lists under every teacher, side by side.
    let lists = |calibration: bool| {
        student_data::sets_of_teachers(pairs.iter().map(|p| &p.side), &one, args, calibration)
    };
    let set = out.stages.time("student training set", || lists(false))?;
    let train = |set: &TrainingSet| {
        gcnloc_gcn::aligned::train_aligned(
            &spec,
            student_data::map_classes(bundle),
            bundle.classes.len(),
            set,
            &args.training(seed),
            |_| {},
        )
    };
    let Some(fold) = pair.fold_of() else {
        let mut student = out.stages.time("train student", || train(&set))?;
        out.stages.time("calibrate student", || {
            let calibration = lists(true)?;
            student_data::calibrate_on(&mut student, bundle, &calibration, seed)
        })?;
        let abstain_below = student.calibration.abstain_below as f64;
        let ((ranked, sure), secs) = out.stages.time("score", || answer(student))?;
        let r = Ranked {
            ranked: &ranked,
            sure: &sure,
            truth: &truth,
        };
        let row = out.add(pair, "student", tid, r, secs);
        row.abstention = Some(Abstention::of(&ranked, &sure, &truth, abstain_below));
        return Ok(());
    };
    // Route folds: for each fold a student trained and calibrated without the fold's places
    // (its map sequences out of the training and calibration sets; its map images stay in
    // the map it ranks against, as the places of a route it drives), answering the fold's
    // query sequences.
    let calibration = out.stages.time("student training set", || lists(true))?;
    let classes = bundle.classes.len();
    let mut answers = empty();
    let mut secs = 0.0;
    for k in 0..pair.folds {
        let keep = |c: u32| fold_of_class(c, classes, pair.folds) != k;
        let mut student = out
            .stages
            .time("train student", || train(&set.of_classes(keep)))?;
        out.stages.time("calibrate student", || {
            student_data::calibrate_on(&mut student, bundle, &calibration.of_classes(keep), seed)
        })?;
        secs += answer_into(student, &mut answers, &|i| fold[i] == k)?;
    }
    let r = Ranked {
        ranked: &answers.0,
        sure: &answers.1,
        truth: &truth,
    };
    // Each fold's answers came with its own abstention threshold: no single one to report.
    out.add(pair, "student", tid, r, secs);
    Ok(())
}

/// The paper's student variants: (method name, graph spec) — SVSL with and without edges,
/// MVIL with K = 2, 3 (and 4 with depth), and with `ablations` the node-feature and
/// self-feature ablations of K = 3.
pub fn variants(no_depth: bool, ablations: bool, gt: &GroundTruthArgs) -> Vec<(String, GraphSpec)> {
    use Attribute::{Canny, Depth, Rgb, Segment};
    let mvil = |attributes: &[Attribute], feature: NodeFeature, selfs: SelfFeatures| GraphSpec {
        kind: GraphKind::Mvil,
        attributes: attributes.to_vec(),
        window: gt.window,
        spacing_m: gt.spacing_m,
        feature,
        self_features: selfs,
    };
    let svsl = |kind: GraphKind| GraphSpec {
        kind,
        attributes: vec![Rgb],
        window: 1,
        spacing_m: gt.spacing_m,
        feature: NodeFeature::ReciprocalRank,
        self_features: SelfFeatures::Kept,
    };
    let (rr, kept) = (NodeFeature::ReciprocalRank, SelfFeatures::Kept);
    let k3 = Attribute::DEFAULT;
    let mut v = vec![
        ("gcn-svsl".to_string(), svsl(GraphKind::Svsl)),
        ("gcn-svsl-noedges".to_string(), svsl(GraphKind::SvslNoEdges)),
        ("gcn-mvil-k2".to_string(), mvil(&[Rgb, Canny], rr, kept)),
        ("gcn-mvil-k3".to_string(), mvil(&k3, rr, kept)),
    ];
    if !no_depth {
        v.push((
            "gcn-mvil-k4".into(),
            mvil(&[Rgb, Canny, Segment, Depth], rr, kept),
        ));
    }
    if ablations {
        for f in [NodeFeature::Raw, NodeFeature::Distance, NodeFeature::Rank] {
            v.push((format!("gcn-mvil-k3+feat={}", f.name()), mvil(&k3, f, kept)));
        }
        v.push((
            "gcn-mvil-k3+self=out".into(),
            mvil(&k3, rr, SelfFeatures::Out),
        ));
    }
    v
}

/// The paper's student `name` of graph `spec`: trained on the map's graphs (nothing held
/// out) with `options`, and scored on the query's graphs.
pub fn paper(
    pair: &Pair,
    (name, spec): &(String, GraphSpec),
    options: TrainOptions,
    out: &mut Scoring,
) -> Result<(), BoxError> {
    let (bundle, qd) = (pair.bundle(), pair.described);
    let truth = pair.truth();
    eprintln!("eval: training {name} ...");
    let fit = Fit {
        options,
        validation: 0.0,
        ..Fit::default()
    };
    let student = out.stages.time(&format!("train {name}"), || {
        fit_student(&pair.side, spec, &fit)
    })?;
    let c = Classifier::new(student)?;
    let set = out.stages.time("rank (class vectors)", || {
        qd.vectors(bundle, &query::views(spec), spec.feature)
    })?;
    let t0 = Instant::now();
    let graphs: Vec<SceneGraph> = (0..set.sequences.len())
        .map(|i| set.graph(i, spec))
        .collect();
    let (ranked, sure) = student_ranked_with_confidence(&c, &graphs)?;
    out.stages.add("score", t0.elapsed().as_secs_f64());
    let r = Ranked {
        ranked: &ranked,
        sure: &sure,
        truth: &truth,
    };
    let tid = &pair.teacher;
    let row = out.add(pair, name, tid, r, t0.elapsed().as_secs_f64());
    // Its output layer has a unit per place, fitted on every place's map images: its fold
    // scores are in-sample.
    if let Some(f) = row.folds.as_mut() {
        f.held_out = false;
    }
    Ok(())
}
