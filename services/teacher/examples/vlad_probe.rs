//! Why is VLAD over ESPNet features weak on Nordland? A probe: single-view accuracy
//! (the protocol of the `single_view` example) of VLAD and of plain average pooling over
//! the `features` output of models/espnet_cityscapes.onnx, for input sizes and cluster counts.
//!
//! `cargo run --release -p gcnloc-teacher --example vlad_probe -- <map spec> <query spec>`

use gcnloc_teacher::database::{Exclude, MapDatabase};
use gcnloc_teacher::ranking::ranks;
use gcnloc_teacher::vlad::{l2_normalise_rows, Vlad};
use gcnloc_truth::dataset::decode_all;
use gcnloc_truth::traversal::{GroundTruthArgs, PairProtocol, Traversal};
use gcnloc_vision::espnet::{preprocess, WorkSize};
use gcnloc_vision::{locate, tensor_shape, tensor_values, OnnxNet};
use opencv::core::Mat;

/// Local features (M × 256, L2-normalised) of every frame in `which`.
fn locals(net: &mut OnnxNet, data: &Traversal, which: &[usize], size: WorkSize) -> Vec<Vec<f32>> {
    let (mut resized, mut tensor) = (Mat::default(), Vec::new());
    which
        .iter()
        .map(|&i| {
            let (w, h, px) = decode_all(data.reader().image(&data.frames()[i]).unwrap()).unwrap();
            preprocess(&px, w, h, size, &mut resized, &mut tensor).unwrap();
            let out = net
                .run(&tensor, &[1, 3, size.height as i32, size.width as i32])
                .unwrap();
            let shape = tensor_shape(&out[0]);
            let (c, m) = (shape[1] as usize, (shape[2] * shape[3]) as usize);
            let v = tensor_values(&out[0]).unwrap();
            // Channel-major [C, H, W] → one row of C values per location.
            let mut rows = vec![0f32; m * c];
            for ch in 0..c {
                for loc in 0..m {
                    rows[loc * c + ch] = v[ch * m + loc];
                }
            }
            l2_normalise_rows(&mut rows, c);
            rows
        })
        .collect()
}

fn score(db: &MapDatabase, queries: &[Vec<f32>], truth: &[Option<u32>], c: usize) -> (f64, f64) {
    let (mut t1, mut t5) = (0, 0);
    for (q, t) in queries.iter().zip(truth) {
        let r = ranks(&db.class_distances(q, Exclude::None).unwrap());
        if let Some(t) = t {
            t1 += (r[*t as usize] == 0) as usize;
            t5 += (r[*t as usize] < 5) as usize;
        }
    }
    let _ = c;
    (
        t1 as f64 / queries.len() as f64,
        t5 as f64 / queries.len() as f64,
    )
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let gt = GroundTruthArgs::default();
    let map = Traversal::open(&args[0], &gt.class_settings()).unwrap();
    let query = Traversal::open(&args[1], &gt.class_settings()).unwrap();
    let pair = PairProtocol::new(&map, &query, &gt).unwrap();
    let classes = &pair.classes;
    let map_idx: Vec<usize> = pair.map_frames.iter().map(|(i, _)| *i).collect();
    let map_cls: Vec<u32> = pair.map_frames.iter().map(|(_, c)| *c).collect();
    let (q_idx, truth): (Vec<usize>, Vec<Option<u32>>) = pair.queries.iter().copied().unzip();
    let mut net = OnnxNet::load(
        &locate(None, "espnet_cityscapes.onnx").unwrap(),
        &["features"],
    )
    .unwrap();
    for size in ["256x128", "512x256"] {
        let size = WorkSize::parse(size).unwrap();
        let m_loc = locals(&mut net, &map, &map_idx, size);
        let q_loc = locals(&mut net, &query, &q_idx, size);
        let d = 256;
        // Average pooling, L2-normalised.
        let pool = |l: &Vec<f32>| {
            let mut v = vec![0f32; d];
            for row in l.chunks_exact(d) {
                v.iter_mut().zip(row).for_each(|(a, b)| *a += b);
            }
            l2_normalise_rows(&mut v, d);
            v
        };
        let db = MapDatabase::new(
            d,
            m_loc.iter().flat_map(pool).collect(),
            map_cls.clone(),
            classes.len(),
        )
        .unwrap();
        let (t1, t5) = score(
            &db,
            &q_loc.iter().map(pool).collect::<Vec<_>>(),
            &truth,
            classes.len(),
        );
        println!("{size} avg-pool      dim {d:>6}  top-1 {t1:.3}  recall@5 {t5:.3}");
        // A k-means sample: every 16th location of every map image (k-means is O(N·K·D) per round).
        let sample: Vec<f32> = m_loc
            .iter()
            .flat_map(|l| {
                l.chunks_exact(d)
                    .step_by(16)
                    .flatten()
                    .copied()
                    .collect::<Vec<_>>()
            })
            .collect();
        for k in [8, 16, 64] {
            let v = Vlad::fit(&sample, d, k, 1, 10);
            let enc = |l: &Vec<f32>| {
                let mut o = vec![0f32; k * d];
                v.encode(l, &mut o);
                o
            };
            let db = MapDatabase::new(
                k * d,
                m_loc.iter().flat_map(enc).collect(),
                map_cls.clone(),
                classes.len(),
            )
            .unwrap();
            let (t1, t5) = score(
                &db,
                &q_loc.iter().map(enc).collect::<Vec<_>>(),
                &truth,
                classes.len(),
            );
            println!(
                "{size} vlad k={k:<3}    dim {:>6}  top-1 {t1:.3}  recall@5 {t5:.3}  (alpha {:.1})",
                k * d,
                v.alpha
            );
        }
    }
}
