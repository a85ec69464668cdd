//! The default student's data (`gcnloc train`, and `gcnloc eval`'s rows `student` and
//! `aligned-rr/<teacher>`): image-level node lists of the query sequences, the map's
//! training set, training and calibration.
//!
//! Each node of a sequence is the teacher's `top_k` nearest map images for one attribute
//! image of one frame ([`gcnloc_gcn::aligned`]). The map's training sequences draw, per
//! frame, one of several versions of its node lists: the map image as it is (`kept`: it finds
//! itself first), left out of its own ranking (`out`), or changed ([`Augment`]) and ranked
//! against the unchanged map — the last look most like a query from another traversal.

use crate::augment::Augment;
use crate::describe::{Describer, View};
use crate::query::{self, MapSide, QueryDescriptors};
use gcnloc_contract::map::{BundledStudent, MapBundle};
use gcnloc_contract::messages::{Attribute, AttributeList};
use gcnloc_gcn::aligned::{
    train_aligned, AlignedSpec, AlignedStudent, AlignedTraining, Aligner, RankedSequence,
    TrainingSet,
};
use gcnloc_gcn::student::StoredStudent;
use gcnloc_teacher::database::MapDatabase;
use gcnloc_teacher::ranking::nearest_images;
use gcnloc_truth::traversal::GroundTruthArgs;
use std::collections::HashMap;

use crate::BoxError;

/// A default student's calibration: its temperature and the probability below which it
/// answers "I don't know".
pub use gcnloc_gcn::aligned::Calibration;

/// The calibration of the student a bundle holds: None for the paper's student, which has
/// none; an error when the student cannot be decoded.
pub fn calibration(student: &BundledStudent) -> Result<Option<Calibration>, BoxError> {
    Ok(match StoredStudent::from_bundled(student)? {
        StoredStudent::Aligned(a) => Some(a.calibration),
        StoredStudent::Gcn(_) => None,
    })
}

/// The default student's settings (shared by `gcnloc train` and `gcnloc eval`).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct StudentArgs {
    /// The default student's node attributes, RGB first, comma separated.
    #[cfg_attr(feature = "cli", arg(long, default_value = "rgb,canny"))]
    pub student_attributes: AttributeList,
    /// Nearest map images per node.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 64))]
    pub top_k: usize,
    /// How far (in map images) a frame's match may sit from the sequence's alignment: 0
    /// where query and map frames are spaced alike (Nordland; docs/results.md measures 1
    /// and 3 as worse there), more where speeds differ.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0))]
    pub reach: usize,
    /// Versions of each map image's node lists that training sequences draw from: kept
    /// (the image as it is), out (left out of its own ranking), and changed copies ranked
    /// against the unchanged map: dark, bright, flat, noise, shift, or mix<N> (a random
    /// chain of changes per frame, the N-th draw).
    #[cfg_attr(feature = "cli", arg(long, default_value = "kept,mix1,mix2,mix3"))]
    pub versions: String,
    #[cfg_attr(feature = "cli", arg(long, default_value_t = AlignedTraining::default().epochs))]
    pub student_epochs: usize,
    #[cfg_attr(feature = "cli", arg(long, default_value_t = AlignedTraining::default().learning_rate))]
    pub student_learning_rate: f32,
    /// Pull of the weights back to the aligned sum (λ of λ‖w − w₀‖²).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = AlignedTraining::default().pull))]
    pub pull: f32,
    /// Map-side normalisation: map images in many of the training lists (images that look
    /// like everything) count (mean count / their count)^P where they are listed; 0: none.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = AlignedTraining::default().hub_power))]
    pub hub_power: f32,
}

/// One version of the map's node lists.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Version {
    Kept,
    Out,
    /// Ranked against the map without any image of its own class: a place the map lacks
    /// (only for calibrating "I don't know"; its sequences have no true class).
    ClassOut,
    Changed(Augment),
}

fn parse_versions(s: &str) -> Result<Vec<Version>, BoxError> {
    s.split(',')
        .map(|v| match v.trim() {
            "kept" => Ok(Version::Kept),
            "out" => Ok(Version::Out),
            other => Augment::parse(other).map(Version::Changed).ok_or_else(|| {
                format!(
                    "unknown version {other:?} (kept, out, dark, bright, flat, noise, shift, mix<N>)"
                )
                .into()
            }),
        })
        .collect()
}

impl StudentArgs {
    /// Refuses settings that would train a useless student, before any work.
    pub fn check(&self) -> Result<(), String> {
        if self.student_epochs == 0 {
            return Err("--student-epochs must be at least 1".into());
        }
        if !(self.student_learning_rate.is_finite() && self.student_learning_rate > 0.0) {
            return Err(format!(
                "--student-learning-rate must be a positive number, not {}",
                self.student_learning_rate
            ));
        }
        if !(self.hub_power.is_finite() && (0.0..=4.0).contains(&self.hub_power)) {
            return Err(format!(
                "--hub-power must be a number from 0 to 4, not {}",
                self.hub_power
            ));
        }
        if !(self.pull.is_finite() && self.pull >= 0.0) {
            return Err(format!(
                "--pull must be 0 or a positive number, not {}",
                self.pull
            ));
        }
        if self.top_k == 0 {
            return Err("--top-k must be at least 1".into());
        }
        Ok(())
    }

    pub fn spec(&self, gt: &GroundTruthArgs) -> Result<AlignedSpec, BoxError> {
        let attributes = self.student_attributes.0.clone();
        if attributes.first() != Some(&Attribute::Rgb) {
            return Err(format!(
                "--student-attributes {}: the first must be rgb",
                self.student_attributes
            )
            .into());
        }
        if let Some(twice) = attributes
            .iter()
            .enumerate()
            .find(|(i, a)| attributes[..*i].contains(a))
        {
            return Err(format!(
                "--student-attributes {}: {} twice",
                self.student_attributes,
                twice.1.name()
            )
            .into());
        }
        if self.top_k == 0 {
            return Err("--top-k must be at least 1".into());
        }
        Ok(AlignedSpec {
            attributes,
            teachers: 1,
            window: gt.window,
            spacing_m: gt.spacing_m,
            top_k: self.top_k,
            reach: self.reach,
        })
    }

    pub fn training(&self, seed: u64) -> AlignedTraining {
        AlignedTraining {
            epochs: self.student_epochs,
            learning_rate: self.student_learning_rate,
            pull: self.pull,
            seed,
            hub_power: self.hub_power,
            ..AlignedTraining::default()
        }
    }
}

fn views(spec: &AlignedSpec) -> Vec<View> {
    spec.attributes.iter().map(|&a| View::Whole(a)).collect()
}

/// The class of every map image, bundle order.
pub fn map_classes(bundle: &MapBundle) -> Vec<u32> {
    bundle.frames.iter().map(|f| f.class).collect()
}

/// Node lists of many descriptors (M × D, row-major) against one database.
fn nearest_batch(
    db: &MapDatabase,
    descriptors: &[f32],
    top_k: usize,
) -> Result<Vec<Vec<u32>>, BoxError> {
    let mut out = Vec::new();
    // 256 queries at a time: one matrix product each, N × 256 distances in memory.
    for chunk in descriptors.chunks(256 * db.dim()) {
        let d = db.image_distances_batch(chunk)?;
        out.extend(
            d.chunks_exact(db.len())
                .map(|row| nearest_images(row, top_k)),
        );
    }
    Ok(out)
}

/// Query frame → its node lists, one per slot of `spec`.
pub fn query_nodes(
    bundle: &MapBundle,
    qd: &QueryDescriptors,
    spec: &AlignedSpec,
) -> Result<HashMap<usize, Vec<Vec<u32>>>, BoxError> {
    let mut frames: Vec<usize> = qd.descriptors.keys().copied().collect();
    frames.sort_unstable();
    let mut out: HashMap<usize, Vec<Vec<u32>>> = frames.iter().map(|&k| (k, Vec::new())).collect();
    for v in views(spec) {
        let slot = qd
            .views
            .iter()
            .position(|w| *w == v)
            .ok_or_else(|| format!("the query was not described for {v:?}"))?;
        let db = MapDatabase::from_bundle(bundle, v.attribute())?;
        let flat: Vec<f32> = frames
            .iter()
            .flat_map(|k| qd.descriptors[k][slot].iter().copied())
            .collect();
        for (k, list) in frames.iter().zip(nearest_batch(&db, &flat, spec.top_k)?) {
            out.get_mut(k).expect("every frame").push(list);
        }
    }
    Ok(out)
}

/// The scored query sequences as the student reads them.
pub fn query_sequences(
    qd: &QueryDescriptors,
    nodes: &HashMap<usize, Vec<Vec<u32>>>,
) -> Vec<RankedSequence> {
    qd.sequences
        .iter()
        .map(|(frames, truth)| RankedSequence {
            nodes: frames
                .iter()
                .flat_map(|k| nodes[k].iter().cloned())
                .collect(),
            label: *truth,
        })
        .collect()
}

/// The spec of a student that reads `teachers` teachers' node lists side by side: each
/// frame's slots are `one`'s attributes under the first teacher, then under the next (its
/// aligned sum, where training starts, sums every teacher's RGB lists).
pub fn side_by_side(one: &AlignedSpec, teachers: usize) -> AlignedSpec {
    AlignedSpec {
        teachers: one.teachers * teachers.max(1),
        ..one.clone()
    }
}

/// The same sequences under several teachers, one sequence whose frames carry every
/// teacher's slots in turn ([`side_by_side`]); `window` frames each.
pub fn sequences_beside(
    per_teacher: Vec<Vec<RankedSequence>>,
    window: usize,
) -> Result<Vec<RankedSequence>, BoxError> {
    let mut teachers = per_teacher.into_iter();
    let Some(mut out) = teachers.next() else {
        return Ok(Vec::new());
    };
    for other in teachers {
        if other.len() != out.len() {
            return Err(format!(
                "{} query sequences under one teacher, {} under another",
                out.len(),
                other.len()
            )
            .into());
        }
        for (a, b) in out.iter_mut().zip(other) {
            let (ka, kb) = (a.nodes.len() / window.max(1), b.nodes.len() / window.max(1));
            if a.label != b.label || a.nodes.len() != ka * window || b.nodes.len() != kb * window {
                return Err("the teachers' query sequences differ".into());
            }
            let mut nodes = Vec::with_capacity(a.nodes.len() + b.nodes.len());
            for t in 0..window {
                nodes.extend(a.nodes[t * ka..(t + 1) * ka].iter().cloned());
                nodes.extend(b.nodes[t * kb..(t + 1) * kb].iter().cloned());
            }
            a.nodes = nodes;
        }
    }
    Ok(out)
}

/// The map's training (or calibration) lists under several teachers side by side: every map
/// image's version carries each teacher's slots in turn; the sequences must be the same.
pub fn sets_beside(sets: Vec<TrainingSet>) -> Result<TrainingSet, BoxError> {
    let mut sets = sets.into_iter();
    let Some(mut out) = sets.next() else {
        return Err("no training lists".into());
    };
    for other in sets {
        if other.sequences != out.sequences || other.versions.len() != out.versions.len() {
            return Err("the teachers' map training sequences differ".into());
        }
        for (mine, theirs) in out.versions.iter_mut().zip(other.versions) {
            if mine.len() != theirs.len() {
                return Err("the teachers' map training lists differ in versions".into());
            }
            for (m, t) in mine.iter_mut().zip(theirs) {
                m.extend(t);
            }
        }
    }
    Ok(out)
}

/// The scored query sequences under every teacher of `described` (each teacher's map and the
/// query described under it), side by side ([`sequences_beside`]), for `one` teacher's spec.
pub fn query_sequences_beside<'a>(
    described: impl IntoIterator<Item = (&'a MapBundle, &'a QueryDescriptors)>,
    one: &AlignedSpec,
) -> Result<Vec<RankedSequence>, BoxError> {
    let per_teacher = described
        .into_iter()
        .map(|(bundle, qd)| Ok(query_sequences(qd, &query_nodes(bundle, qd, one)?)))
        .collect::<Result<Vec<_>, BoxError>>()?;
    sequences_beside(per_teacher, one.window)
}

/// The map's training set ([`training_set`]) or calibration set ([`calibration_set`], with
/// `calibration`) for `one` teacher's spec under every teacher of `sides`, side by side
/// ([`sets_beside`]).
pub fn sets_of_teachers<'a, 'm: 'a>(
    sides: impl IntoIterator<Item = &'a MapSide<'m>>,
    one: &AlignedSpec,
    args: &StudentArgs,
    calibration: bool,
) -> Result<TrainingSet, BoxError> {
    let sets = sides
        .into_iter()
        .map(|side| match calibration {
            false => training_set(side, one, args),
            true => calibration_set(side, one, args),
        })
        .collect::<Result<Vec<_>, _>>()?;
    sets_beside(sets)
}

/// The map's training set for `spec` (the map traversal `map` is the bundle's dataset).
pub fn training_set(
    side: &MapSide,
    spec: &AlignedSpec,
    args: &StudentArgs,
) -> Result<TrainingSet, BoxError> {
    training_set_of(side, spec, &parse_versions(&args.versions)?)
}

/// [`training_set`] of the given versions.
fn training_set_of(
    side: &MapSide,
    spec: &AlignedSpec,
    versions: &[Version],
) -> Result<TrainingSet, BoxError> {
    let (bundle, map, map_spec) = (side.bundle, side.traversal, side.spec);
    let classes = map_classes(bundle);
    let views = views(spec);
    let dbs: Vec<MapDatabase> = views
        .iter()
        .map(|v| Ok(MapDatabase::from_bundle(bundle, v.attribute())?))
        .collect::<Result<_, BoxError>>()?;
    let n = bundle.frames.len();
    let positions = query::map_positions(bundle, map, map_spec)?;
    // [map image][version][slot]
    let mut lists: Vec<Vec<Vec<Vec<u32>>>> = vec![Vec::with_capacity(versions.len()); n];
    let states = query::states(bundle, &views)?;
    for version in versions {
        let mut per_slot: Vec<Vec<Vec<u32>>> = Vec::with_capacity(views.len());
        for db in &dbs {
            per_slot.push(match version {
                Version::Kept | Version::Out | Version::ClassOut => {
                    let mut lists = Vec::with_capacity(n);
                    for start in (0..n).step_by(256) {
                        let end = (start + 256).min(n);
                        let own: Vec<f32> = (start..end)
                            .flat_map(|j| db.descriptor(j).into_owned())
                            .collect();
                        let d = db.image_distances_batch(&own)?;
                        for (i, row) in d.chunks_exact(n).enumerate() {
                            let mut row = row.to_vec();
                            match version {
                                Version::Out => row[start + i] = f32::INFINITY,
                                Version::ClassOut => {
                                    let own = classes[start + i];
                                    for (d, &c) in row.iter_mut().zip(&classes) {
                                        if c == own {
                                            *d = f32::INFINITY;
                                        }
                                    }
                                }
                                _ => {}
                            }
                            lists.push(nearest_images(&row, spec.top_k));
                        }
                    }
                    lists
                }
                Version::Changed(_) => Vec::new(),
            });
        }
        if let Version::Changed(a) = version {
            let described = Describer {
                traversal: map,
                teacher: bundle.teacher_spec(),
                views: &views,
                states: &states,
                settings: &bundle.attribute_settings,
                augment: Some(*a),
                cache: side.cache,
                workers: side.workers,
            }
            .describe(&positions, &format!("map frames ({})", a.name()))?;
            for (slot, db) in dbs.iter().enumerate() {
                let flat: Vec<f32> = described
                    .iter()
                    .flat_map(|(_, d)| d[slot].iter().copied())
                    .collect();
                per_slot[slot] = nearest_batch(db, &flat, spec.top_k)?;
            }
        }
        for (j, l) in lists.iter_mut().enumerate() {
            l.push(per_slot.iter().map(|s| s[j].clone()).collect());
        }
    }
    let bundle_at: HashMap<u64, usize> = bundle
        .frames
        .iter()
        .enumerate()
        .map(|(j, f)| (f.dataset_index, j))
        .collect();
    let sequences = map
        .sequences(spec.window, spec.spacing_m)
        .sequences
        .iter()
        .filter_map(|s| {
            let js: Option<Vec<usize>> = s
                .frames
                .iter()
                .map(|&k| bundle_at.get(&map.frames()[k].index).copied())
                .collect();
            js.map(|js| {
                let label = bundle.frames[js[0]].class;
                (js, label)
            })
        })
        .collect();
    Ok(TrainingSet {
        versions: lists,
        sequences,
    })
}

/// A method's "I don't know" on one pair, at the threshold it chose on the map alone.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Abstention {
    pub threshold: f64,
    /// Queries whose place is in the map (seen) / not (unseen), and the share of each it
    /// abstained on.
    pub seen: usize,
    pub abstained_seen: f64,
    pub unseen: usize,
    pub abstained_unseen: f64,
    /// Of the answers it did give: the share that were right.
    pub precision_answered: f64,
}

impl Abstention {
    /// One line for a table: the threshold, the share abstained on seen and unseen queries,
    /// the precision of the answers given.
    pub fn line(&self, method: &str) -> String {
        let share = |x: f64, n: usize, what: &str| match n {
            0 => format!("no {what} queries"),
            _ => format!("{:.1} % of {n} {what} queries", 100.0 * x),
        };
        format!(
            "{method} abstains below {:.3}: on {} and {}; {:.3} of its answers right",
            self.threshold,
            share(self.abstained_seen, self.seen, "seen"),
            share(self.abstained_unseen, self.unseen, "unseen"),
            self.precision_answered
        )
    }

    pub fn of(ranked: &[Vec<u32>], sure: &[f64], truth: &[Option<u32>], threshold: f64) -> Self {
        let (mut seen, mut seen_out, mut unseen, mut unseen_out) = (0, 0, 0, 0);
        let (mut answered, mut right) = (0, 0);
        for ((r, &c), t) in ranked.iter().zip(sure).zip(truth) {
            let out = c < threshold;
            match t {
                Some(_) => (seen, seen_out) = (seen + 1, seen_out + out as usize),
                None => (unseen, unseen_out) = (unseen + 1, unseen_out + out as usize),
            }
            if !out {
                answered += 1;
                right += (t.is_some() && r.first() == t.as_ref()) as usize;
            }
        }
        let share = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { f64::NAN };
        Self {
            threshold,
            seen,
            abstained_seen: share(seen_out, seen),
            unseen,
            abstained_unseen: share(unseen_out, unseen),
            precision_answered: share(right, answered),
        }
    }
}

/// The held-out map sequences [`calibrate_on`] fits on (see
/// [`gcnloc_gcn::aligned::Calibration`]): places the student knows are the map's sequences
/// with each frame left out of its own ranking, or changed by a random chain of changes
/// training never drew; places it does not know are the same sequences ranked against the
/// map without their own class (leave-one-class-out), which it must abstain on. In three
/// versions, in that order: each frame left out
/// of its own ranking, changed by a random chain of changes training never drew, and ranked
/// without its class (made once, so that route folds can each take their part).
pub fn calibration_set(
    side: &MapSide,
    spec: &AlignedSpec,
    args: &StudentArgs,
) -> Result<TrainingSet, BoxError> {
    let used = parse_versions(&args.versions)?;
    let fresh = (1..=u8::MAX)
        .map(|n| Version::Changed(Augment::Mix(n)))
        .find(|v| !used.contains(v))
        .ok_or("no random chain of changes left for the calibration")?;
    training_set_of(side, spec, &[Version::Out, fresh, Version::ClassOut])
}

/// Calibrates `student` on `set` ([`calibration_set`], or a fold's part of it): the known
/// places are its first two versions, the unknown ones its third.
pub fn calibrate_on(
    student: &mut AlignedStudent,
    bundle: &MapBundle,
    set: &TrainingSet,
    seed: u64,
) -> Result<(), BoxError> {
    let aligner = Aligner::new(student.clone(), map_classes(bundle), bundle.classes.len())?;
    let seed = seed ^ 0xCA11_B4A7E;
    let unknown: Vec<RankedSequence> = set
        .with_versions(2..3)
        .drawn(1, seed)
        .into_iter()
        .map(|(q, _)| q)
        .collect();
    student.calibration = aligner.calibrate(&set.with_versions(0..2).drawn(2, seed), &unknown)?;
    Ok(())
}

/// Trains the default student on the map (printing a line per epoch when `verbose`): on
/// the node lists of every teacher of `sides` side by side (the same map under each; one
/// side: the map's first teacher alone).
pub fn fit(
    sides: &[MapSide],
    args: &StudentArgs,
    seed: u64,
    verbose: bool,
) -> Result<AlignedStudent, BoxError> {
    let Some(side) = sides.first() else {
        return Err("the default student needs a teacher".into());
    };
    let bundle = side.bundle;
    let one = args.spec(side.gt)?;
    let spec = side_by_side(&one, sides.len());
    let set = sets_of_teachers(sides, &one, args, false)?;
    let mut student = train_aligned(
        &spec,
        map_classes(bundle),
        bundle.classes.len(),
        &set,
        &args.training(seed),
        |e| {
            if verbose {
                eprintln!(
                    "student: epoch {} loss {:.4} train top-1 {:.3} ({:.1} s)",
                    e.epoch, e.loss, e.train_accuracy, e.seconds
                );
            }
        },
    )?;
    let calibration = sets_of_teachers(sides, &one, args, true)?;
    calibrate_on(&mut student, bundle, &calibration, seed)?;
    if verbose {
        let c = &student.calibration;
        eprintln!(
            "student: calibrated on {} held-out map sequences: temperature {:.3}, ECE {:.3} → {:.3}; \
             abstains below {:.3} (held-out precision {:.3}, {:.0} % of the known places answered right)",
            c.held_out,
            c.temperature,
            c.ece_before,
            c.ece_after,
            c.abstain_below,
            c.precision,
            100.0 * c.answered
        );
    }
    Ok(student)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(nodes: &[u32], label: u32) -> RankedSequence {
        RankedSequence {
            nodes: nodes.iter().map(|&n| vec![n]).collect(),
            label: Some(label),
        }
    }

    #[test]
    fn two_teachers_lists_go_side_by_side_frame_by_frame() {
        // W = 2; teacher A has two slots a frame (rgb, canny), B one.
        let a = vec![seq(&[1, 2, 3, 4], 7)];
        let b = vec![seq(&[10, 30], 7)];
        let both = sequences_beside(vec![a, b], 2).unwrap();
        assert_eq!(both, [seq(&[1, 2, 10, 3, 4, 30], 7)]);
        assert!(sequences_beside(vec![vec![seq(&[1, 2], 7)], vec![seq(&[1, 2], 8)]], 2).is_err());
        let set = |slot: u32| TrainingSet {
            versions: vec![vec![vec![vec![slot], vec![slot + 1]]]],
            sequences: vec![(vec![0], 3)],
        };
        let both = sets_beside(vec![set(1), set(5)]).unwrap();
        assert_eq!(both.versions, [[[[1], [2], [5], [6]]]]);
        let mut other = set(5);
        other.sequences[0].1 = 4;
        assert!(sets_beside(vec![set(1), other]).is_err());
        // The aligned sum of two teachers' rgb, canny slots sums both RGB slots.
        let one = AlignedSpec {
            attributes: vec![Attribute::Rgb, Attribute::Canny],
            teachers: 1,
            window: 2,
            spacing_m: 0.0,
            top_k: 4,
            reach: 0,
        };
        let two = side_by_side(&one, 2);
        assert_eq!(two.nodes(), 8);
        let w = two.aligned_sum().weights;
        let on: Vec<usize> = (0..8).filter(|&n| w[n * 3] == 1.0).collect();
        assert_eq!(on, [0, 2, 4, 6]);
        assert_eq!(w.iter().filter(|&&x| x != 0.0).count(), 4);
    }
}
