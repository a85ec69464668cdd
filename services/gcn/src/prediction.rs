//! A student's answer (the paper's GCN and the aligned student alike): the most probable
//! class, its probability, and the five most probable.

/// One answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub class: u32,
    pub probability: f32,
    /// The five most probable classes (fewer when C < 5), most probable first.
    pub top5: Vec<(u32, f32)>,
}

impl Prediction {
    /// From class probabilities (at least one): the most probable first, equal
    /// probabilities by class id.
    pub fn of(p: &[f32]) -> Self {
        // One pass keeping the five best so far: a class goes before the first kept one it
        // beats (so among equals the lower id stays first).
        let mut top5: Vec<(u32, f32)> = Vec::with_capacity(6);
        for (c, &v) in p.iter().enumerate() {
            let at = top5
                .iter()
                .position(|&(_, w)| v.total_cmp(&w).is_gt())
                .unwrap_or(top5.len());
            if at < 5 {
                top5.insert(at, (c as u32, v));
                top5.truncate(5);
            }
        }
        Self {
            class: top5[0].0,
            probability: top5[0].1,
            top5,
        }
    }
}
