//! SeqSLAM (Milford & Wyeth), with OpenSeqSLAM's published defaults: images as 64 × 32 grey
//! thumbnails, patch-normalised in 8 × 8 patches (the `gcnloc_teacher::thumbnail` descriptor), the
//! difference matrix of mean absolute differences, local contrast enhancement along the map
//! over a window of 10 images, and a search for the straight trajectory of ds = 10 query
//! frames through the map with velocities 0.8 to 1.2 map images per query frame (steps of
//! 0.1).
//!
//! The same search runs over any map × query difference matrix, e.g. a teacher's L2
//! distances (`seqslam/<teacher>` in the evaluation).
//!
//! ```
//! use gcnloc_offline::seqslam::{best_starts, SeqSlam};
//! // A map of 6 "images" and a query that is map images 2, 3, 4: distance 0 on the diagonal.
//! let (n, m) = (6, 3);
//! let d: Vec<f32> = (0..n * m).map(|x| { let (i, j) = (x / m, x % m);
//!     if i == j + 2 { 0.0 } else { 1.0 } }).collect();
//! let s = SeqSlam { ds: 3, contrast_window: 0, ..SeqSlam::default() };
//! let starts = best_starts(&s, &d, n, m, &[0, 1, 2]);
//! assert_eq!(starts[2], 0.0);                 // the trajectory from map image 2 fits
//! assert!(starts.iter().enumerate().all(|(i, v)| i == 2 || *v > 0.0));
//! ```

/// The search settings (OpenSeqSLAM's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeqSlam {
    /// Query frames per trajectory.
    pub ds: usize,
    pub v_min: f32,
    pub v_max: f32,
    pub v_step: f32,
    /// Map images of the local contrast enhancement window (0: none).
    pub contrast_window: usize,
}

impl Default for SeqSlam {
    fn default() -> Self {
        Self {
            ds: 10,
            v_min: 0.8,
            v_max: 1.2,
            v_step: 0.1,
            contrast_window: 10,
        }
    }
}

impl SeqSlam {
    pub fn velocities(&self) -> Vec<f32> {
        let steps = ((self.v_max - self.v_min) / self.v_step).round().max(0.0) as usize;
        (0..=steps)
            .map(|i| self.v_min + i as f32 * self.v_step)
            .collect()
    }
}

/// `D[i·m + j]`: mean absolute difference between map descriptor i and query descriptor j
/// (both `dim` values, row-major lists).
pub fn difference_matrix(map: &[f32], query: &[f32], dim: usize) -> Vec<f32> {
    let (n, m) = (map.len() / dim, query.len() / dim);
    let mut d = vec![0f32; n * m];
    for (j, b) in query.chunks_exact(dim).enumerate() {
        let sums = row_sums(map, b, dim, |x, y| (x - y).abs());
        for (i, v) in sums.into_iter().enumerate() {
            d[i * m + j] = v / dim as f32;
        }
    }
    d
}

/// `Σ_d term(row[d], q[d])` for every row of `map` (`dim` values each), each sum taken in
/// order, d = 0, 1, … — the same bits as summing one row at a time, which matters: SeqSLAM's
/// contrast enhancement magnifies the last bits (another summation order moves its row by a
/// point, docs/results.md) — but eight rows side by side, eight independent additions in
/// flight where one row's chain waits on each add.
pub fn row_sums(map: &[f32], q: &[f32], dim: usize, term: impl Fn(f32, f32) -> f32) -> Vec<f32> {
    const ROWS: usize = 8;
    let q = &q[..dim];
    let mut out = Vec::with_capacity(map.len() / dim.max(1));
    let mut blocks = map.chunks_exact(dim * ROWS);
    for block in &mut blocks {
        let rows: [&[f32]; ROWS] = std::array::from_fn(|r| &block[r * dim..][..dim]);
        let mut acc = [0f32; ROWS];
        for (d, &qd) in q.iter().enumerate() {
            for r in 0..ROWS {
                acc[r] += term(rows[r][d], qd);
            }
        }
        out.extend(acc);
    }
    for row in blocks.remainder().chunks_exact(dim) {
        out.push(row.iter().zip(q).fold(0.0, |a, (&x, &y)| a + term(x, y)));
    }
    out
}

/// Local contrast enhancement (OpenSeqSLAM): each entry `D[i][j]` becomes
/// `(D[i][j] − μ) / σ` with μ, σ over map images `i − w/2 .. i + w/2` of query column j.
/// A window of zero spread leaves zeros.
pub fn enhance(d: &[f32], n: usize, m: usize, window: usize) -> Vec<f32> {
    if window == 0 {
        return d.to_vec();
    }
    let mut out = vec![0f32; n * m];
    for i in 0..n {
        let (a, b) = (i.saturating_sub(window / 2), (i + window / 2 + 1).min(n));
        let count = (b - a) as f32;
        for j in 0..m {
            let mean = (a..b).map(|r| d[r * m + j]).sum::<f32>() / count;
            let var = (a..b).map(|r| (d[r * m + j] - mean).powi(2)).sum::<f32>() / count;
            let sd = var.sqrt();
            out[i * m + j] = if sd > 1e-12 {
                (d[i * m + j] - mean) / sd
            } else {
                0.0
            };
        }
    }
    out
}

/// For every map start image s: the lowest score over the velocities of the trajectory
/// `s + round(v·k)`, k = 0..ds, through query columns `columns` (the ds query frames, in
/// order): the sum of `D[s + round(v·k)][columns[k]]`. A trajectory that leaves the map
/// scores +∞. `d` is n × m, row-major, already enhanced.
pub fn best_starts(s: &SeqSlam, d: &[f32], n: usize, m: usize, columns: &[usize]) -> Vec<f32> {
    let ds = s.ds.min(columns.len());
    let velocities = s.velocities();
    (0..n)
        .map(|start| {
            velocities
                .iter()
                .map(|v| {
                    let mut score = 0f32;
                    for (k, &col) in columns.iter().take(ds).enumerate() {
                        let i = start + (v * k as f32).round() as usize;
                        if i >= n || col >= m {
                            return f32::INFINITY;
                        }
                        score += d[i * m + col];
                    }
                    score
                })
                .fold(f32::INFINITY, f32::min)
        })
        .collect()
}

/// Classes by their best trajectory (lowest score of a start in the class), best first;
/// ties by class id.
pub fn ranked_classes(starts: &[f32], map_classes: &[u32], classes: usize) -> Vec<u32> {
    let mut best = vec![f32::INFINITY; classes];
    for (s, &c) in starts.iter().zip(map_classes) {
        let b = &mut best[c as usize];
        *b = b.min(*s);
    }
    let mut order: Vec<u32> = (0..classes as u32).collect();
    order.sort_by(|&a, &b| {
        best[a as usize]
            .total_cmp(&best[b as usize])
            .then(a.cmp(&b))
    });
    order
}

/// SeqSLAM's search over query sequences (each a list of query frames, in order), in memory
/// that grows with the map, not with the map × the queries: `column(k)` gives query frame
/// k's difference column (n values, map order), which is enhanced (per column, as
/// [`enhance`] does over a whole matrix) and kept only while the sequences, in order, still
/// need it. `answer(i, starts)` gets sequence i's [`best_starts`]; they equal the whole
/// matrix's, bit for bit (test below).
pub fn search_sequences(
    s: &SeqSlam,
    n: usize,
    sequences: &[&[usize]],
    mut column: impl FnMut(usize) -> Vec<f32>,
    mut answer: impl FnMut(usize, &[f32]),
) {
    let mut kept: std::collections::HashMap<usize, Vec<f32>> = Default::default();
    for (i, frames) in sequences.iter().enumerate() {
        kept.retain(|k, _| frames.contains(k));
        for &k in frames.iter() {
            kept.entry(k)
                .or_insert_with(|| enhance(&column(k), n, 1, s.contrast_window));
        }
        answer(i, &search_columns(s, n, frames.iter().map(|k| &kept[k])));
    }
}

/// [`best_starts`] over enhanced columns (n values each), in their order.
fn search_columns<'a>(
    s: &SeqSlam,
    n: usize,
    columns: impl ExactSizeIterator<Item = &'a Vec<f32>>,
) -> Vec<f32> {
    let l = columns.len();
    let mut d = vec![0f32; n * l];
    for (j, c) in columns.enumerate() {
        for (r, v) in c.iter().enumerate() {
            d[r * l + j] = *v;
        }
    }
    best_starts(s, &d, n, l, &(0..l).collect::<Vec<_>>())
}

/// SeqSLAM on a live query stream, in memory that grows with the map, not with the map ×
/// the queries: each query frame's difference column (n values) is computed and enhanced as
/// it arrives (the enhancement is per query column, along the map), and only the last `ds`
/// columns are kept. The answer for the sequence ending at a frame equals [`best_starts`]
/// over the whole matrix (test below).
pub struct Streaming {
    settings: SeqSlam,
    map: Vec<f32>,
    dim: usize,
    /// The last `ds` enhanced columns, oldest first.
    columns: std::collections::VecDeque<Vec<f32>>,
}

impl Streaming {
    /// `map`: the map descriptors (n × `dim`, row-major).
    pub fn new(settings: SeqSlam, map: Vec<f32>, dim: usize) -> Self {
        Self {
            settings,
            map,
            dim,
            columns: std::collections::VecDeque::new(),
        }
    }

    /// Map images.
    pub fn len(&self) -> usize {
        self.map.len() / self.dim.max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    /// Takes the next query frame's descriptor; once `ds` frames have come, the score of
    /// every map start for the sequence of the last `ds` (see [`best_starts`]).
    pub fn push(&mut self, query: &[f32]) -> Option<Vec<f32>> {
        let n = self.len();
        let column = difference_matrix(&self.map, query, self.dim);
        self.columns
            .push_back(enhance(&column, n, 1, self.settings.contrast_window));
        if self.columns.len() > self.settings.ds {
            self.columns.pop_front();
        }
        if self.columns.len() < self.settings.ds {
            return None;
        }
        Some(search_columns(&self.settings, n, self.columns.iter()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eight rows side by side are the same bits as one row at a time, summed in order.
    #[test]
    fn row_sums_are_the_in_order_sums_bit_for_bit() {
        let dim = 37;
        let mut x = 0.1f32;
        let mut next = || {
            x = (x * 997.0 + 0.37).fract();
            x * 2.0 - 1.0
        };
        let map: Vec<f32> = (0..dim * 19).map(|_| next()).collect();
        let q: Vec<f32> = (0..dim).map(|_| next()).collect();
        let sq = |a: f32, b: f32| (a - b) * (a - b);
        let sums = row_sums(&map, &q, dim, sq);
        assert_eq!(sums.len(), 19);
        for (row, s) in map.chunks_exact(dim).zip(&sums) {
            let want = row.iter().zip(&q).map(|(&a, &b)| sq(a, b)).sum::<f32>();
            assert_eq!(s.to_bits(), want.to_bits());
        }
    }

    #[test]
    fn finds_a_known_alignment_at_another_speed() {
        // Map images are points 0, 1, 2 … on a line; the query drives at 0.8 map images per
        // frame from map image 20: query frame k sits at 20 + 0.8·k.
        let (n, m) = (60usize, 10usize);
        let d: Vec<f32> = (0..n * m)
            .map(|x| {
                let (i, j) = (x / m, x % m);
                (i as f32 - (20.0 + 0.8 * j as f32)).abs()
            })
            .collect();
        let s = SeqSlam::default();
        let e = enhance(&d, n, m, s.contrast_window);
        let starts = best_starts(&s, &e, n, m, &(0..m).collect::<Vec<_>>());
        let best = (0..n)
            .min_by(|&a, &b| starts[a].total_cmp(&starts[b]))
            .unwrap();
        assert_eq!(best, 20);
        // Classes of 10 map images: the start is in class 2.
        let classes: Vec<u32> = (0..n as u32).map(|i| i / 10).collect();
        assert_eq!(ranked_classes(&starts, &classes, 6)[0], 2);
    }

    #[test]
    fn sequences_searched_column_by_column_answer_as_the_whole_matrix() {
        let (n, m, dim) = (70usize, 30usize, 5usize);
        let map = gcnloc_truth::rng::Rng::new(5).uniform(n * dim);
        let query = gcnloc_truth::rng::Rng::new(6).uniform(m * dim);
        let s = SeqSlam::default();
        let e = enhance(
            &difference_matrix(&map, &query, dim),
            n,
            m,
            s.contrast_window,
        );
        // Overlapping windows, one with a gap, one shorter than ds.
        let seqs: Vec<Vec<usize>> = vec![
            (0..10).collect(),
            (1..11).collect(),
            vec![3, 4, 5, 7, 8, 9, 10, 11, 12, 13],
            (20..30).collect(),
            (25..30).collect(),
        ];
        let refs: Vec<&[usize]> = seqs.iter().map(|v| v.as_slice()).collect();
        let mut made = 0;
        let mut got = vec![Vec::new(); seqs.len()];
        search_sequences(
            &s,
            n,
            &refs,
            |k| {
                made += 1;
                difference_matrix(&map, &query[k * dim..(k + 1) * dim], dim)
            },
            |i, starts| got[i] = starts.to_vec(),
        );
        for (i, frames) in seqs.iter().enumerate() {
            assert_eq!(got[i], best_starts(&s, &e, n, m, frames), "sequence {i}");
        }
        assert!(
            made < 50,
            "{made} columns made for 45 frame uses: kept columns are reused"
        );
    }

    #[test]
    fn the_stream_gives_the_whole_matrixs_answer_for_every_sequence() {
        let (n, m, dim) = (80usize, 25usize, 6usize);
        let map = gcnloc_truth::rng::Rng::new(3).uniform(n * dim);
        let query = gcnloc_truth::rng::Rng::new(4).uniform(m * dim);
        let s = SeqSlam::default();
        let e = enhance(
            &difference_matrix(&map, &query, dim),
            n,
            m,
            s.contrast_window,
        );
        let mut stream = Streaming::new(s, map, dim);
        for (j, q) in query.chunks_exact(dim).enumerate() {
            let got = stream.push(q);
            if j + 1 < s.ds {
                assert!(got.is_none());
                continue;
            }
            let cols: Vec<usize> = (j + 1 - s.ds..=j).collect();
            assert_eq!(got.unwrap(), best_starts(&s, &e, n, m, &cols), "frame {j}");
        }
    }

    #[test]
    fn enhancement_by_hand() {
        // One query column, map values 0, 2, 4, window 2 (one each side):
        // i = 0: window {0, 2}: mean 1, sd 1 → −1; i = 1: {0, 2, 4}: mean 2, sd √(8/3) → 0;
        // i = 2: {2, 4}: mean 3, sd 1 → 1.
        let e = enhance(&[0.0, 2.0, 4.0], 3, 1, 2);
        assert!((e[0] + 1.0).abs() < 1e-6 && e[1].abs() < 1e-6 && (e[2] - 1.0).abs() < 1e-6);
        assert_eq!(SeqSlam::default().velocities().len(), 5);
    }

    #[test]
    fn trajectories_leaving_the_map_never_win() {
        let d = vec![0.0; 5 * 3];
        let s = SeqSlam {
            ds: 3,
            contrast_window: 0,
            ..SeqSlam::default()
        };
        let starts = best_starts(&s, &d, 5, 3, &[0, 1, 2]);
        // Starts 0..=2 fit (v = 1: 2 + 2 = 4 < 5); 3 fits at v = 0.8 (3 + round(1.6) = 5 no;
        // round(0.8) = 1, 3 + 1 = 4, 3 + 2 = 5 → leaves); 4 leaves.
        assert_eq!(starts[..3], [0.0, 0.0, 0.0]);
        assert!(starts[3].is_infinite() && starts[4].is_infinite());
    }
}
