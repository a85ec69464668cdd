//! Single-view teacher accuracy on a (map, query) pair, by the protocol of docs/method.md: the
//! place classes of the pair, the first frame of every query view sequence, top-1 and
//! recall@5 of the class-specific nearest neighbour. A measurement aid until `gcnloc eval`.
//!
//! `cargo run --release -p gcnloc-teacher --example single_view -- <map spec> <query spec> [teacher…]`

use gcnloc_teacher::database::{Exclude, MapDatabase};
use gcnloc_teacher::ranking::ranks;
use gcnloc_truth::dataset::decode_all;
use gcnloc_truth::traversal::{GroundTruthArgs, PairProtocol, Traversal};
use std::time::Instant;

fn describe_all(
    t: &mut dyn gcnloc_teacher::Teacher,
    data: &Traversal,
    which: &[usize],
) -> Vec<f32> {
    let mut out = vec![0f32; which.len() * t.dim()];
    for (k, &i) in which.iter().enumerate() {
        let (w, h, px) = decode_all(data.reader().image(&data.frames()[i]).unwrap()).unwrap();
        let dim = t.dim();
        t.describe(&px, w, h, &mut out[k * dim..(k + 1) * dim])
            .unwrap();
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (map_spec, query_spec) = (&args[0], &args[1]);
    let teachers: Vec<&str> = if args.len() > 2 {
        args[2..].iter().map(|s| s.as_str()).collect()
    } else {
        vec!["hog", "thumbnail"]
    };
    let gt = GroundTruthArgs::default();
    let map = Traversal::open(map_spec, &gt.class_settings()).unwrap();
    let query = Traversal::open(query_spec, &gt.class_settings()).unwrap();
    let pair = PairProtocol::new(&map, &query, &gt).unwrap();
    let classes = &pair.classes;
    let map_idx: Vec<usize> = pair.map_frames.iter().map(|(i, _)| *i).collect();
    let map_classes: Vec<u32> = pair.map_frames.iter().map(|(_, c)| *c).collect();
    let scored = &pair.queries;
    println!(
        "{} classes, {} map images, {} query sequences",
        classes.len(),
        map_idx.len(),
        scored.len()
    );
    for name in teachers {
        let mut t = gcnloc_teacher::create(name).unwrap();
        let t0 = Instant::now();
        if t.needs_fit() {
            // As build-map does: evenly spread map images.
            let step = map_idx.len().div_ceil(t.fit_images().max(1)).max(1);
            let images: Vec<_> = map_idx
                .iter()
                .step_by(step)
                .map(|&i| decode_all(map.reader().image(&map.frames()[i]).unwrap()).unwrap())
                .map(|(w, h, px)| (px, w, h))
                .collect();
            t.fit(&images).unwrap();
        }
        let db = MapDatabase::new(
            t.dim(),
            describe_all(t.as_mut(), &map, &map_idx),
            map_classes.clone(),
            classes.len(),
        )
        .unwrap();
        let qi: Vec<usize> = scored.iter().map(|(i, _)| *i).collect();
        let q = describe_all(t.as_mut(), &query, &qi);
        let d = db
            .class_distances_batch(&q, &vec![Exclude::None; qi.len()])
            .unwrap();
        let (mut top1, mut top5) = (0, 0);
        for (k, (_, truth)) in scored.iter().enumerate() {
            let r = ranks(&d[k * classes.len()..(k + 1) * classes.len()]);
            if let Some(c) = truth {
                top1 += (r[*c as usize] == 0) as usize;
                top5 += (r[*c as usize] < 5) as usize;
            }
        }
        let n = scored.len() as f64;
        println!(
            "{name:<10} dim {:>5}  top-1 {:.3}  recall@5 {:.3}  ({:.1} s)",
            t.dim(),
            top1 as f64 / n,
            top5 as f64 / n,
            t0.elapsed().as_secs_f64()
        );
    }
}
