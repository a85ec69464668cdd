//! From class distances to the teacher's node features (docs/method.md §4).
//!
//! `d` (length C) holds, for each place class, the distance from a query to the nearest
//! map image of that class. Ranks order the classes by distance: 0 is the nearest class,
//! ties are broken by class id (the lower id first), so a distance vector always gives the
//! same ranks. The reciprocal-rank vector is `r_c = 1 / (rank_c + 1)`: 1 for the nearest
//! class, ½ for the next, and so on — the "dark knowledge" the student learns from.
//!
//! ```
//! use gcnloc_teacher::ranking::{ranks, reciprocal_ranks};
//! let d = [0.5, 0.1, 0.9, 0.1];
//! assert_eq!(ranks(&d), [2, 0, 3, 1]); // classes 1 and 3 tie: 1 comes first
//! assert_eq!(reciprocal_ranks(&d), [1.0 / 3.0, 1.0, 0.25, 0.5]);
//! ```

use gcnloc_contract::graph::NodeFeature;

/// The rank of every class (0 = nearest; ties by class id). NaN distances rank last.
pub fn ranks(distances: &[f32]) -> Vec<u32> {
    let mut order: Vec<usize> = (0..distances.len()).collect();
    // A stable sort on (NaN last, distance) keeps equal distances in class-id order.
    order.sort_by(|&a, &b| {
        let (x, y) = (distances[a], distances[b]);
        x.is_nan().cmp(&y.is_nan()).then(x.total_cmp(&y))
    });
    let mut out = vec![0u32; distances.len()];
    for (rank, class) in order.into_iter().enumerate() {
        out[class] = rank as u32;
    }
    out
}

/// `1 / (rank + 1)` for every class.
pub fn reciprocal_ranks(distances: &[f32]) -> Vec<f32> {
    ranks(distances)
        .into_iter()
        .map(|r| 1.0 / (r as f32 + 1.0))
        .collect()
}

/// The node feature of one query: from its descriptor and its class distances. The nearest
/// images are no function of the class distances ([`nearest_images`] makes them): asked
/// for them, this gives the reciprocal ranks the teacher publishes beside them.
pub fn node_feature(kind: NodeFeature, descriptor: &[f32], distances: &[f32]) -> Vec<f32> {
    match kind {
        NodeFeature::Raw => descriptor.to_vec(),
        NodeFeature::NearestImages => reciprocal_ranks(distances),
        NodeFeature::Distance => distances.to_vec(),
        NodeFeature::Rank => ranks(distances).into_iter().map(|r| r as f32).collect(),
        NodeFeature::ReciprocalRank => reciprocal_ranks(distances),
    }
}

/// The `k` nearest map images of one query, nearest first (ties by image id, NaN never):
/// the image-level teacher output the default student reads. Its reciprocal rank is
/// `1 / (position + 1)`. Images at `+∞` (left out) are not listed.
///
/// ```
/// use gcnloc_teacher::ranking::nearest_images;
/// assert_eq!(nearest_images(&[0.3, 0.1, f32::INFINITY, 0.1, 0.9], 3), [1, 3, 0]);
/// ```
pub fn nearest_images(distances: &[f32], k: usize) -> Vec<u32> {
    // One pass keeping the k best so far, sorted (nearest, then lowest index, first): an
    // image is compared with the k-th best only, and inserted when it beats it.
    let mut best: Vec<(f32, u32)> = Vec::with_capacity(k + 1);
    if k == 0 {
        return Vec::new();
    }
    for (j, &d) in distances.iter().enumerate() {
        if !d.is_finite() || (best.len() == k && d >= best[k - 1].0) {
            continue;
        }
        // Equal distances keep index order: insert after those not farther.
        let at = best.partition_point(|&(b, _)| b <= d);
        best.insert(at, (d, j as u32));
        best.truncate(k);
    }
    best.into_iter().map(|(_, j)| j).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_worked_out_on_paper() {
        // Distances 3, 1, 2, 1, inf, 0 → order: class 5 (0), class 1 (1), class 3 (1, tie:
        // after 1), class 2 (2), class 0 (3), class 4 (inf).
        let d = [3.0, 1.0, 2.0, 1.0, f32::INFINITY, 0.0];
        assert_eq!(ranks(&d), [4, 1, 3, 2, 5, 0]);
        let r = reciprocal_ranks(&d);
        assert_eq!(r, [0.2, 0.5, 0.25, 1.0 / 3.0, 1.0 / 6.0, 1.0]);
        // All equal: the ranks are the class ids.
        assert_eq!(ranks(&[7.0; 4]), [0, 1, 2, 3]);
        // NaN ranks last, after infinity.
        assert_eq!(ranks(&[f32::NAN, f32::INFINITY, 1.0]), [2, 1, 0]);
    }

    #[test]
    fn node_features_of_each_kind() {
        let d = [0.4, 0.2];
        assert_eq!(
            node_feature(NodeFeature::Raw, &[9.0, 8.0, 7.0], &d),
            [9.0, 8.0, 7.0]
        );
        assert_eq!(node_feature(NodeFeature::Distance, &[], &d), d);
        assert_eq!(node_feature(NodeFeature::Rank, &[], &d), [1.0, 0.0]);
        assert_eq!(
            node_feature(NodeFeature::ReciprocalRank, &[], &d),
            [0.5, 1.0]
        );
        for f in ["raw", "dist", "rank", "rr"] {
            assert_eq!(NodeFeature::parse_node_feature(f).unwrap().name(), f);
        }
        assert!(NodeFeature::parse_node_feature("reciprocal").is_err());
    }
}
