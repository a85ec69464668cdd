//! The map database of one attribute: the descriptor of every map image, with its class,
//! and class-specific nearest-neighbour distances for queries.
//!
//! For a query q, `d_c = min_{x in class c} ‖q − x‖`, for all C classes at once. The squared
//! distances come from one matrix product, `‖q‖² + ‖x‖² − 2 q·x` (the map is a D × N
//! matrix, a query a column; a batch of queries a D × M matrix), so a large map answers in
//! one pass over its memory. Map images can be left out of a query (the map's own teacher
//! vectors, "left out" mode): the image itself, or a window of the traversal around it.
//!
//! Why one file of ~600 lines (and its tests): every distance of the database — one query or
//! a batch, f32 or i8 storage, with images left out or not, to classes or to images — goes
//! through the same fixed-order dot-product kernels at the top of the file, so that they
//! agree with one another bit for bit (the live teacher and the offline path rank alike).
//!
//! ```
//! use gcnloc_teacher::database::{Exclude, MapDatabase};
//! // Four 2-D map images: two in class 0, two in class 1.
//! let db = MapDatabase::new(2, vec![0.0, 0.0, 1.0, 0.0, 5.0, 5.0, 6.0, 5.0], vec![0, 0, 1, 1], 2).unwrap();
//! let d = db.class_distances(&[1.0, 0.0], Exclude::None).unwrap();
//! assert_eq!(d[0], 0.0);                         // image 1 is the query itself
//! assert!((d[1] - 41f32.sqrt()).abs() < 1e-5);   // nearest of class 1: (5, 5)
//! let d = db.class_distances(&[1.0, 0.0], Exclude::Range(1..2)).unwrap();
//! assert_eq!(d[0], 1.0);                         // left out: image 0 is the nearest
//! ```

pub use gcnloc_contract::map::{Descriptors, Storage};
use nalgebra::DMatrix;
use std::borrow::Cow;
use std::ops::Range;

/// `a · b` summed in 16 lanes, then the lanes in order: a fixed order (the same bits
/// wherever it is called), which the compiler vectorises. Squared norms use it.
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    dot_lanes(a, b)
}

/// How the map's own teacher vectors are made (see [`MapDatabase::self_distances`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelfFeatures {
    /// The image stays in the database (the authors' code).
    Kept,
    /// The image and its neighbours within `window` positions are left out.
    LeftOut { window: usize },
}

impl SelfFeatures {
    /// What map image `j` of a map of `n` images must not see of the map when it is ranked
    /// as a query itself.
    pub fn exclusion(self, j: usize, n: usize) -> Exclude {
        match self {
            SelfFeatures::Kept => Exclude::None,
            SelfFeatures::LeftOut { window } => {
                Exclude::Range(j.saturating_sub(window)..(j + window + 1).min(n))
            }
        }
    }
}

/// Map images a query must not see.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Exclude {
    None,
    /// Map images with these indices (the traversal order), e.g. the query's own image, or
    /// its view-sequence window.
    Range(Range<usize>),
}

impl Exclude {
    fn contains(&self, i: usize) -> bool {
        match self {
            Exclude::None => false,
            Exclude::Range(r) => r.contains(&i),
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DatabaseError {
    #[error("a query of {got} values for a database of {expected}-dimensional descriptors")]
    QueryLength { expected: usize, got: usize },
    #[error("{values} descriptor values are not {images} images × {dim} dimensions")]
    Shape {
        values: usize,
        images: usize,
        dim: usize,
    },
    #[error("map image {image} has class {class}, but there are {classes} classes")]
    Class {
        image: usize,
        class: u32,
        classes: usize,
    },
    #[error("descriptor of map image {0} is not finite")]
    NotFinite(usize),
    /// The bundle has no such attribute (the message names those it has).
    #[error("{0}")]
    Map(String),
}

/// `a · b` for f32 or i8 values `b`, in 16 lanes then the lanes in order, like [`dot`]: the
/// same bits for `b` as i8 and as the same values converted to f32 (the i8 storage's
/// product, with the conversion done once per batch).
#[inline(always)]
fn dot_lanes<T: Copy + Into<f32>>(a: &[f32], b: &[T]) -> f32 {
    const LANES: usize = 16;
    let mut acc = [0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, &y)| x * y.into())
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            acc[l] += x[l] * y[l].into();
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// [`dot_lanes`] of one query with four rows at once, each row in its own 16 lanes and summed
/// in the same order as alone (the same bits): the four rows' chains of additions overlap
/// instead of waiting on each other.
#[inline(always)]
fn dot_lanes_x4<T: Copy + Into<f32>>(a: &[f32], r: [&[T]; 4]) -> [f32; 4] {
    const L: usize = 16;
    let (mut s0, mut s1, mut s2, mut s3) = ([0f32; L], [0f32; L], [0f32; L], [0f32; L]);
    let full = a.len() / L;
    for c in 0..full {
        let x = &a[c * L..][..L];
        let (y0, y1, y2, y3) = (
            &r[0][c * L..][..L],
            &r[1][c * L..][..L],
            &r[2][c * L..][..L],
            &r[3][c * L..][..L],
        );
        for l in 0..L {
            s0[l] += x[l] * y0[l].into();
            s1[l] += x[l] * y1[l].into();
            s2[l] += x[l] * y2[l].into();
            s3[l] += x[l] * y3[l].into();
        }
    }
    let tail = |row: &[T]| -> f32 {
        a[full * L..]
            .iter()
            .zip(&row[full * L..])
            .map(|(x, &y)| x * y.into())
            .sum()
    };
    [
        s0.iter().sum::<f32>() + tail(r[0]),
        s1.iter().sum::<f32>() + tail(r[1]),
        s2.iter().sum::<f32>() + tail(r[2]),
        s3.iter().sum::<f32>() + tail(r[3]),
    ]
}

/// `out[j] = √max(‖q‖² + ‖x_j‖² − 2 q·x_j, 0)`, compiled for AVX-512 and AVX2 as well as the
/// baseline and chosen at run time (square roots are exact in each: the same bits).
fn distances(q_sq: f32, dots: &[f32], sq_norms: &[f32], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above).
            return unsafe { distances_avx512(q_sq, dots, sq_norms, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { distances_avx2(q_sq, dots, sq_norms, out) };
        }
    }
    distances_any(q_sq, dots, sq_norms, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn distances_avx512(q_sq: f32, dots: &[f32], sq_norms: &[f32], out: &mut [f32]) {
    distances_any(q_sq, dots, sq_norms, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn distances_avx2(q_sq: f32, dots: &[f32], sq_norms: &[f32], out: &mut [f32]) {
    distances_any(q_sq, dots, sq_norms, out)
}

#[inline(always)]
fn distances_any(q_sq: f32, dots: &[f32], sq_norms: &[f32], out: &mut [f32]) {
    for ((o, &dot), &x_sq) in out.iter_mut().zip(dots).zip(sq_norms) {
        *o = (q_sq + x_sq - 2.0 * dot).max(0.0).sqrt();
    }
}

/// The dot products of M queries (`queries`, M × D) with every i8 map image (`values`,
/// N × D, times its scale) into `out` (M × N): one pass over the map for all M queries, each
/// image's bytes read and converted once, then [`dot_lanes`] with each query — the same bits for
/// a query alone and in a batch. Compiled for AVX-512 and AVX2 as well as the baseline and
/// chosen at run time (the same operations in the same order, no fused multiply-adds: the
/// same bits on every machine); measured 3.2 → 1.0 ms for 50,000 × 256 on this VM.
fn i8_dots(values: &[i8], scales: &[f32], queries: &[f32], dim: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above).
            return unsafe { i8_dots_avx512(values, scales, queries, dim, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { i8_dots_avx2(values, scales, queries, dim, out) };
        }
    }
    i8_dots_any(values, scales, queries, dim, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn i8_dots_avx512(v: &[i8], s: &[f32], q: &[f32], dim: usize, out: &mut [f32]) {
    i8_dots_any(v, s, q, dim, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn i8_dots_avx2(v: &[i8], s: &[f32], q: &[f32], dim: usize, out: &mut [f32]) {
    i8_dots_any(v, s, q, dim, out)
}

#[inline(always)]
fn i8_dots_any(values: &[i8], scales: &[f32], queries: &[f32], dim: usize, out: &mut [f32]) {
    let n = scales.len();
    if queries.len() == dim {
        // One query: the bytes straight into the product (the same values as converted),
        // four images at a time.
        let quads = n / 4 * 4;
        for j in (0..quads).step_by(4) {
            let row = |k: usize| &values[(j + k) * dim..(j + k + 1) * dim];
            let d = dot_lanes_x4(queries, [row(0), row(1), row(2), row(3)]);
            for k in 0..4 {
                out[j + k] = d[k] * scales[j + k];
            }
        }
        for j in quads..n {
            out[j] = dot_lanes(queries, &values[j * dim..(j + 1) * dim]) * scales[j];
        }
        return;
    }
    let mut row = vec![0f32; dim];
    let qs: Vec<&[f32]> = queries.chunks_exact(dim).collect();
    let quads = qs.len() / 4 * 4;
    for (j, (x, s)) in values.chunks_exact(dim).zip(scales).enumerate() {
        for (r, &v) in row.iter_mut().zip(x) {
            *r = v as f32;
        }
        // Four queries at a time, each in its own lanes and order: row · q is q · row to the
        // bit (the products commute, the sums are the same chains), so the same bits as alone.
        for i in (0..quads).step_by(4) {
            let d = dot_lanes_x4(&row, [qs[i], qs[i + 1], qs[i + 2], qs[i + 3]]);
            for k in 0..4 {
                out[(i + k) * n + j] = d[k] * s;
            }
        }
        for (i, q) in qs.iter().enumerate().skip(quads) {
            out[i * n + j] = dot_lanes(q, &row) * s;
        }
    }
}

/// The map descriptors as the database holds them (see [`Storage`]).
#[derive(Debug, Clone)]
enum Store {
    /// D × N: map image j is column j.
    F32(DMatrix<f32>),
    /// N × D values, image after image, and one scale per image.
    I8 { values: Vec<i8>, scales: Vec<f32> },
}

/// Descriptors of the map images of one attribute, with their classes.
#[derive(Debug, Clone)]
pub struct MapDatabase {
    dim: usize,
    map: Store,
    sq_norms: Vec<f32>,
    classes: Vec<u32>,
    class_count: usize,
}

impl MapDatabase {
    /// The database of one attribute of a map bundle.
    pub fn from_bundle(
        bundle: &gcnloc_contract::map::MapBundle,
        attribute: gcnloc_contract::messages::Attribute,
    ) -> Result<Self, DatabaseError> {
        let a = bundle
            .attribute(attribute)
            .map_err(|e| DatabaseError::Map(e.to_string()))?;
        Self::stored(
            a.dim,
            a.descriptors.clone(),
            bundle.frame_classes(),
            bundle.classes.len(),
        )
    }

    /// `descriptors`: N × D values, image after image (row-major); `classes[j]` < `class_count`.
    pub fn new(
        dim: usize,
        descriptors: Vec<f32>,
        classes: Vec<u32>,
        class_count: usize,
    ) -> Result<Self, DatabaseError> {
        Self::stored(dim, Descriptors::F32(descriptors), classes, class_count)
    }

    /// [`MapDatabase::new`] for descriptors in any [`Storage`].
    pub fn stored(
        dim: usize,
        descriptors: Descriptors,
        classes: Vec<u32>,
        class_count: usize,
    ) -> Result<Self, DatabaseError> {
        let images = classes.len();
        if dim == 0 || descriptors.len() != images * dim {
            return Err(DatabaseError::Shape {
                values: descriptors.len(),
                images,
                dim,
            });
        }
        if let Some((image, &class)) = classes
            .iter()
            .enumerate()
            .find(|(_, &c)| c as usize >= class_count)
        {
            return Err(DatabaseError::Class {
                image,
                class,
                classes: class_count,
            });
        }
        let (map, sq_norms): (Store, Vec<f32>) = match descriptors {
            Descriptors::F32(values) => {
                // Row-major N × D is column-major D × N: each image a column, no copy.
                let map = DMatrix::from_vec(dim, images, values);
                let norms = map
                    .column_iter()
                    .map(|col| dot(col.as_slice(), col.as_slice()))
                    .collect();
                (Store::F32(map), norms)
            }
            Descriptors::I8 { values, scales } => {
                if scales.len() != images {
                    return Err(DatabaseError::Shape {
                        values: scales.len(),
                        images,
                        dim: 1,
                    });
                }
                // The squared norm of the stored (rounded) image, so that distances are
                // distances to it.
                let norms = values
                    .chunks_exact(dim)
                    .zip(&scales)
                    .map(|(row, s)| {
                        let q2: i64 = row.iter().map(|&v| (v as i64) * (v as i64)).sum();
                        q2 as f32 * s * s
                    })
                    .collect();
                (Store::I8 { values, scales }, norms)
            }
        };
        if let Some(j) = sq_norms.iter().position(|n: &f32| !n.is_finite()) {
            return Err(DatabaseError::NotFinite(j));
        }
        Ok(Self {
            dim,
            map,
            sq_norms,
            classes,
            class_count,
        })
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn len(&self) -> usize {
        self.classes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    pub fn class_count(&self) -> usize {
        self.class_count
    }

    /// The descriptor of map image `j` (as stored: rounded for i8 storage).
    pub fn descriptor(&self, j: usize) -> Cow<'_, [f32]> {
        self.descriptors(j..j + 1)
    }

    /// The descriptors of map images `range`, one after the other (the stored slice for f32,
    /// the stored values converted for i8).
    pub fn descriptors(&self, range: Range<usize>) -> Cow<'_, [f32]> {
        let values = range.start * self.dim..range.end * self.dim;
        match &self.map {
            Store::F32(m) => Cow::Borrowed(&m.as_slice()[values]),
            Store::I8 { values: q, scales } => {
                Cow::Owned(values.map(|i| q[i] as f32 * scales[i / self.dim]).collect())
            }
        }
    }

    /// How the descriptors are stored.
    pub fn storage(&self) -> Storage {
        match self.map {
            Store::F32(_) => Storage::F32,
            Store::I8 { .. } => Storage::I8,
        }
    }

    /// Bytes of the stored descriptors, norms and classes: the database's memory.
    pub fn bytes(&self) -> usize {
        let values = match &self.map {
            Store::F32(m) => m.len() * 4,
            Store::I8 { values, scales } => values.len() + scales.len() * 4,
        };
        values + self.sq_norms.len() * 4 + self.classes.len() * 4
    }

    fn check(&self, query: &[f32]) -> Result<(), DatabaseError> {
        if query.len() != self.dim {
            return Err(DatabaseError::QueryLength {
                expected: self.dim,
                got: query.len(),
            });
        }
        Ok(())
    }

    /// d_c for one query (length C). A class with no visible image gets +∞.
    pub fn class_distances(
        &self,
        query: &[f32],
        exclude: Exclude,
    ) -> Result<Vec<f32>, DatabaseError> {
        self.check(query)?;
        let dots = self.dots(query);
        Ok(self.min_per_class(dot(query, query), &dots, &exclude))
    }

    /// d_c for M queries at once (`queries`: M × D values, row-major), with one exclusion per
    /// query; returns M × C values.
    pub fn class_distances_batch(
        &self,
        queries: &[f32],
        excludes: &[Exclude],
    ) -> Result<Vec<f32>, DatabaseError> {
        let m = excludes.len();
        if queries.len() != m * self.dim {
            return Err(DatabaseError::QueryLength {
                expected: m * self.dim,
                got: queries.len(),
            });
        }
        let dots = self.dots(queries);
        let n = self.len();
        let mut out = Vec::with_capacity(m * self.class_count);
        for (i, (exclude, q)) in excludes
            .iter()
            .zip(queries.chunks_exact(self.dim))
            .enumerate()
        {
            out.extend(self.min_per_class(dot(q, q), &dots[i * n..][..n], exclude));
        }
        Ok(out)
    }

    /// The distance from one query to every map image (length N, map order), `+∞` for a
    /// left-out image: the teacher's image-level output, before ranking.
    pub fn image_distances(
        &self,
        query: &[f32],
        exclude: &Exclude,
    ) -> Result<Vec<f32>, DatabaseError> {
        self.check(query)?;
        let dots = self.dots(query);
        Ok(self.all_distances(dot(query, query), &dots, exclude))
    }

    /// d_c from one query's image distances (length N, from [`Self::image_distances`]): the
    /// class distances without a second pass over the map.
    pub fn class_distances_of_images(&self, image_distances: &[f32]) -> Vec<f32> {
        let mut best = vec![f32::INFINITY; self.class_count];
        for (&d, &c) in image_distances.iter().zip(&self.classes) {
            let b = &mut best[c as usize];
            if d < *b {
                *b = d;
            }
        }
        best
    }

    /// [`Self::image_distances`] for M queries at once (`queries`: M × D values, row-major,
    /// no exclusion); returns M × N values.
    pub fn image_distances_batch(&self, queries: &[f32]) -> Result<Vec<f32>, DatabaseError> {
        if !queries.len().is_multiple_of(self.dim) {
            return Err(DatabaseError::QueryLength {
                expected: self.dim * (queries.len() / self.dim + 1),
                got: queries.len(),
            });
        }
        let m = queries.len() / self.dim;
        let dots = self.dots(queries);
        let n = self.len();
        let mut out = Vec::with_capacity(m * n);
        for (i, q) in queries.chunks_exact(self.dim).enumerate() {
            out.extend(self.all_distances(dot(q, q), &dots[i * n..][..n], &Exclude::None));
        }
        Ok(out)
    }

    fn all_distances(&self, q_sq: f32, dots: &[f32], exclude: &Exclude) -> Vec<f32> {
        // Rounding can make a zero distance slightly negative. One branch-free pass (it
        // vectorises), then the left-out images.
        let mut out = vec![0f32; dots.len()];
        distances(q_sq, dots, &self.sq_norms, &mut out);
        if let Exclude::Range(r) = exclude {
            let end = r.end.min(out.len());
            out[r.start.min(end)..end].fill(f32::INFINITY);
        }
        out
    }

    /// The class distances of map image `j` itself, for the student's training graphs
    /// (docs/method.md §6): [`SelfFeatures::Kept`] queries it as it is (the authors' code: it
    /// finds itself, distance 0 to its own class); [`SelfFeatures::LeftOut`] without image j
    /// and the map images up to `window` positions before and after it in the traversal (its
    /// view-sequence neighbours), as a query from another traversal would see the map.
    pub fn self_distances(&self, j: usize, mode: SelfFeatures) -> Vec<f32> {
        let exclude = mode.exclusion(j, self.len());
        let dots = self.dots(&self.descriptor(j));
        self.min_per_class(self.sq_norms[j], &dots, &exclude)
    }

    /// [`Self::self_distances`] of every map image, in map order (N × C values, row-major):
    /// one matrix product per block of images instead of one pass over the map per image.
    pub fn self_distances_all(&self, mode: SelfFeatures) -> Vec<f32> {
        let n = self.len();
        let mut out = Vec::with_capacity(n * self.class_count);
        let block = 256;
        for start in (0..n).step_by(block) {
            let end = (start + block).min(n);
            let dots = self.dots(&self.descriptors(start..end));
            for (i, j) in (start..end).enumerate() {
                let exclude = mode.exclusion(j, n);
                out.extend(self.min_per_class(self.sq_norms[j], &dots[i * n..][..n], &exclude));
            }
        }
        out
    }

    /// The dot products of M queries (`queries`: M × D, row-major) with every map image:
    /// M × N values, query after query, from one blocked matrix product (qᵀ · map; nalgebra's
    /// `tr_mul` of two matrices is a dot product per entry, about 9× slower at 3780 × 1788 ×
    /// 256 on this VM). A block of fewer than 8 queries is padded with zero queries to 8:
    /// nalgebra multiplies fewer than 6 rows another way, with other rounding, and then a
    /// frame ranked alone (the live teacher) would not get the same bits as in a batch (the
    /// offline paths) — a ranking could part on a near tie (test below).
    fn dots(&self, queries: &[f32]) -> Vec<f32> {
        let (n, m) = (self.len(), queries.len() / self.dim);
        let map = match &self.map {
            Store::F32(map) => map,
            Store::I8 { values, scales } => {
                let mut out = vec![0f32; m * n];
                i8_dots(values, scales, queries, self.dim, &mut out);
                return out;
            }
        };
        let mut q = DMatrix::<f32>::zeros(self.dim, m.max(8));
        q.as_mut_slice()[..m * self.dim].copy_from_slice(&queries[..m * self.dim]);
        // (M' × N), column-major.
        let r = q.transpose() * map;
        let mut out = vec![0f32; m * n];
        for j in 0..n {
            let col = r.column(j);
            for i in 0..m {
                out[i * n + j] = col[i];
            }
        }
        out
    }

    fn min_per_class(&self, q_sq: f32, dots: &[f32], exclude: &Exclude) -> Vec<f32> {
        let mut best = vec![f32::INFINITY; self.class_count];
        for (j, (&dot, (&x_sq, &c))) in dots
            .iter()
            .zip(self.sq_norms.iter().zip(&self.classes))
            .enumerate()
        {
            if exclude.contains(j) {
                continue;
            }
            // Rounding can make a zero distance slightly negative.
            let d2 = (q_sq + x_sq - 2.0 * dot).max(0.0);
            let b = &mut best[c as usize];
            if d2 < *b {
                *b = d2;
            }
        }
        best.iter_mut().for_each(|d| *d = d.sqrt());
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcnloc_truth::rng::Rng;

    fn naive(
        db_values: &[f32],
        classes: &[u32],
        c: usize,
        dim: usize,
        q: &[f32],
        skip: &Exclude,
    ) -> Vec<f32> {
        let mut best = vec![f32::INFINITY; c];
        for (j, x) in db_values.chunks_exact(dim).enumerate() {
            if skip.contains(j) {
                continue;
            }
            let d: f32 = x
                .iter()
                .zip(q)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
                .sqrt();
            let k = classes[j] as usize;
            best[k] = best[k].min(d);
        }
        best
    }

    #[test]
    fn the_lane_dot_is_the_plain_sum_at_every_length_for_i8_and_f32() {
        for len in [1, 15, 16, 17, 63, 64, 65, 130, 300, 3780] {
            let q = Rng::new(len as u64).uniform(len);
            let x: Vec<i8> = (0..len)
                .map(|i| ((i * 37 % 255) as i32 - 127) as i8)
                .collect();
            let xf: Vec<f32> = x.iter().map(|&v| v as f32).collect();
            let want: f64 = q.iter().zip(&x).map(|(a, &b)| *a as f64 * b as f64).sum();
            let got = dot_lanes(&q, &x);
            assert_eq!(got.to_bits(), dot_lanes(&q, &xf).to_bits(), "{len}");
            let four = dot_lanes_x4(&q, [&x[..], &x[..], &x[..], &x[..]]);
            assert!(
                four.iter().all(|v| v.to_bits() == got.to_bits()),
                "{len}: {four:?}"
            );
            let got = got as f64;
            assert!(
                (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                "{len}: {got} vs {want}"
            );
        }
    }

    /// i8 storage: every image distance is within the rounding of that image of the f32
    /// distance (|d(q, x) − d(q, x̂)| ≤ ‖x − x̂‖ ≤ √D · max|x| / 254), the class distances
    /// follow, and a query alone and in a batch get the same bits.
    #[test]
    fn i8_storage_ranks_as_f32_within_each_images_rounding() {
        // 250 values: not a multiple of the 16 lanes, so the tails count too.
        let (n, dim, c) = (300, 250, 30);
        let values = Rng::new(21).uniform(n * dim);
        let classes: Vec<u32> = (0..n).map(|j| (j * c / n) as u32).collect();
        let f32_db = MapDatabase::new(dim, values.clone(), classes.clone(), c).unwrap();
        let stored = Descriptors::store(values.clone(), dim, Storage::I8);
        let i8_db = MapDatabase::stored(dim, stored, classes, c).unwrap();
        assert_eq!(i8_db.storage(), Storage::I8);
        assert!(
            i8_db.bytes() * 3 < f32_db.bytes(),
            "{} vs {}",
            i8_db.bytes(),
            f32_db.bytes()
        );
        // Ten: two groups of four queries and two left over.
        let queries = Rng::new(22).uniform(10 * dim);
        let batch = i8_db.image_distances_batch(&queries).unwrap();
        for (i, q) in queries.chunks_exact(dim).enumerate() {
            let exact = f32_db.image_distances(q, &Exclude::None).unwrap();
            let rounded = i8_db.image_distances(q, &Exclude::None).unwrap();
            assert_eq!(
                rounded,
                batch[i * n..(i + 1) * n],
                "query {i}: alone ≠ in a batch"
            );
            for j in 0..n {
                let x = &values[j * dim..(j + 1) * dim];
                let err: f32 = x
                    .iter()
                    .zip(i8_db.descriptor(j).iter())
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f32>()
                    .sqrt();
                let max = x.iter().fold(0f32, |m, v| m.max(v.abs()));
                assert!(err <= (dim as f32).sqrt() * max / 254.0 + 1e-6);
                assert!(
                    (exact[j] - rounded[j]).abs() <= err + 1e-4,
                    "query {i}, image {j}: {} vs {} (rounding {err})",
                    exact[j],
                    rounded[j]
                );
            }
            let (ce, cr) = (
                f32_db.class_distances_of_images(&exact),
                i8_db.class_distances(q, Exclude::None).unwrap(),
            );
            for (a, b) in ce.iter().zip(&cr) {
                assert!(
                    (a - b).abs() <= 0.02 * a.max(1.0),
                    "class distance {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn one_query_and_a_batch_give_bit_identical_distances() {
        // The live teacher ranks one frame at a time, the offline paths 256 at a time: the
        // same bits, or their rankings could part on near ties.
        let (n, dim, m) = (700, 3780, 300);
        let db = MapDatabase::new(dim, Rng::new(11).grid(n * dim), vec![0; n], 1).unwrap();
        let queries = Rng::new(12).grid(m * dim);
        let batch = db.image_distances_batch(&queries).unwrap();
        for i in [0, 1, 255, 256, 299] {
            let one = db
                .image_distances(&queries[i * dim..(i + 1) * dim], &Exclude::None)
                .unwrap();
            let same = one
                .iter()
                .zip(&batch[i * n..(i + 1) * n])
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "query {i}");
        }
    }

    #[test]
    fn image_distances_are_the_plain_l2_distances() {
        let (n, dim) = (40, 16);
        let values = Rng::new(5).grid(n * dim);
        let db = MapDatabase::new(dim, values.clone(), vec![0; n], 1).unwrap();
        let q = Rng::new(6).grid(dim);
        let d = db.image_distances(&q, &Exclude::Range(3..5)).unwrap();
        for (j, x) in values.chunks_exact(dim).enumerate() {
            let want: f32 = x
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
                .sqrt();
            match j {
                3 | 4 => assert_eq!(d[j], f32::INFINITY),
                _ => assert!((d[j] - want).abs() < 1e-4, "image {j}: {} vs {want}", d[j]),
            }
        }
        let batch = db
            .image_distances_batch(&[q.clone(), q.clone()].concat())
            .unwrap();
        let plain = db.image_distances(&q, &Exclude::None).unwrap();
        assert_eq!(batch.len(), 2 * n);
        for (a, b) in batch[n..].iter().zip(&plain) {
            assert!((a - b).abs() < 1e-4);
        }
        let classes: Vec<u32> = (0..n as u32).map(|j| j % 3).collect();
        let db3 = MapDatabase::new(dim, values.clone(), classes, 3).unwrap();
        let from_images =
            db3.class_distances_of_images(&db3.image_distances(&q, &Exclude::None).unwrap());
        for (a, b) in from_images
            .iter()
            .zip(db3.class_distances(&q, Exclude::None).unwrap())
        {
            assert!((a - b).abs() < 1e-4);
        }
        for mode in [SelfFeatures::Kept, SelfFeatures::LeftOut { window: 2 }] {
            let all = db3.self_distances_all(mode);
            for j in [0, 7, n - 1] {
                let one = db3.self_distances(j, mode);
                for (a, b) in all[j * 3..(j + 1) * 3].iter().zip(&one) {
                    assert!((a - b).abs() < 1e-3, "image {j} {mode:?}: {a} vs {b}");
                }
            }
        }
        let own = db
            .image_distances(&db.descriptor(7), &Exclude::None)
            .unwrap();
        assert!(own[7].abs() < 1e-3);
        assert_eq!(
            db.image_distances(&q[1..], &Exclude::None).unwrap_err(),
            DatabaseError::QueryLength {
                expected: dim,
                got: dim - 1
            }
        );
    }

    #[test]
    fn matrix_products_equal_the_naive_loop() {
        let (n, dim, c, m) = (300, 64, 7, 5);
        let values = Rng::new(1).grid(n * dim);
        let classes: Vec<u32> = (0..n).map(|j| (j * 7 / n) as u32).collect();
        let db = MapDatabase::new(dim, values.clone(), classes.clone(), c).unwrap();
        let queries = Rng::new(2).grid(m * dim);
        let excludes: Vec<Exclude> = (0..m)
            .map(|i| {
                if i % 2 == 0 {
                    Exclude::None
                } else {
                    Exclude::Range(i * 40..i * 40 + 30)
                }
            })
            .collect();
        let batch = db.class_distances_batch(&queries, &excludes).unwrap();
        for i in 0..m {
            let q = &queries[i * dim..(i + 1) * dim];
            let want = naive(&values, &classes, c, dim, q, &excludes[i]);
            let one = db.class_distances(q, excludes[i].clone()).unwrap();
            for k in 0..c {
                let rel = |x: f32| (x - want[k]).abs() / want[k].max(1e-6);
                assert!(
                    rel(one[k]) < 1e-4,
                    "query {i} class {k}: {} vs {}",
                    one[k],
                    want[k]
                );
                assert!(rel(batch[i * c + k]) < 1e-4);
            }
        }
    }

    #[test]
    fn a_map_image_is_at_distance_zero_unless_left_out() {
        let dim = 16;
        let values = Rng::new(3).grid(40 * dim);
        let classes: Vec<u32> = (0..40).map(|j| j / 10).collect();
        let db = MapDatabase::new(dim, values, classes, 4).unwrap();
        let q = db.descriptor(13).to_vec();
        let kept = db.class_distances(&q, Exclude::None).unwrap();
        assert_eq!(kept[1], 0.0);
        let out = db.class_distances(&q, Exclude::Range(13..14)).unwrap();
        assert!(out[1] > 0.0);
        // The whole class left out: no image of it is visible.
        let out = db.class_distances(&q, Exclude::Range(10..20)).unwrap();
        assert_eq!(out[1], f32::INFINITY);
        assert_eq!(crate::ranking::ranks(&out)[1], 3);
    }

    #[test]
    fn self_features_kept_and_left_out() {
        let dim = 8;
        let values = Rng::new(4).grid(30 * dim);
        let classes: Vec<u32> = (0..30).map(|j| j / 10).collect();
        let db = MapDatabase::new(dim, values, classes, 3).unwrap();
        let kept = db.self_distances(12, SelfFeatures::Kept);
        assert_eq!(
            kept,
            db.class_distances(&db.descriptor(12), Exclude::None)
                .unwrap()
        );
        assert_eq!(kept[1], 0.0);
        let out = db.self_distances(12, SelfFeatures::LeftOut { window: 2 });
        assert_eq!(
            out,
            db.class_distances(&db.descriptor(12), Exclude::Range(10..15))
                .unwrap()
        );
        assert!(out[1] > 0.0);
        // At the ends the window is cut, not wrapped.
        let first = db.self_distances(0, SelfFeatures::LeftOut { window: 3 });
        assert_eq!(
            first,
            db.class_distances(&db.descriptor(0), Exclude::Range(0..4))
                .unwrap()
        );
    }

    #[test]
    fn bad_shapes_and_queries_are_refused() {
        assert!(matches!(
            MapDatabase::new(3, vec![0.0; 7], vec![0, 0], 1),
            Err(DatabaseError::Shape { .. })
        ));
        assert!(matches!(
            MapDatabase::new(1, vec![0.0, 1.0], vec![0, 5], 2),
            Err(DatabaseError::Class {
                image: 1,
                class: 5,
                ..
            })
        ));
        assert_eq!(
            MapDatabase::new(1, vec![0.0, f32::NAN], vec![0, 0], 1).unwrap_err(),
            DatabaseError::NotFinite(1)
        );
        let db = MapDatabase::new(2, vec![0.0; 4], vec![0, 0], 1).unwrap();
        assert_eq!(
            db.class_distances(&[1.0, 2.0, 3.0], Exclude::None)
                .unwrap_err(),
            DatabaseError::QueryLength {
                expected: 2,
                got: 3
            }
        );
    }
}
