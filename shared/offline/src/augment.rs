//! Changed copies of a map frame — darker, brighter, flatter, blurred, noisy, shifted — that
//! the default student trains on, ranked against the unchanged map: a map image ranked
//! against its own map always finds itself first, a query from another season does not
//! (docs/results.md, "the default student").
//!
//! Each change is deterministic (the noise is seeded by the frame's position), so a training
//! run is reproducible.

/// Goes into the descriptor cache's key of every changed frame: bump it when a change's
/// parameters change, or old entries would be taken for new ones.
pub const VERSION: u32 = 1;

/// One change of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Augment {
    /// Gamma 2 and 70 % contrast: dusk, an overcast winter day.
    Dark,
    /// Gamma 0.5: snow, an over-exposed frame.
    Bright,
    /// Half the contrast around the mean, then a 3 × 3 box blur: haze, a dirty lens.
    Flat,
    /// Gaussian-like noise of σ ≈ 12 grey levels.
    Noise,
    /// Three pixels to the right (the left edge repeated), gamma 1.3: a slightly different
    /// position and light.
    Shift,
    /// A random chain, drawn per frame from (frame, n): gamma 0.5–2, contrast 0.5–1.1, a
    /// 3 × 3 box blur half the time, noise of σ 0–16, a shift of −3..3 pixels and, half the
    /// time, a grey block over up to a fifth of the frame. Much harder than the fixed changes: closer to how
    /// far another season's frame is from the map's (docs/results.md).
    Mix(u8),
}

impl Augment {
    /// Every change, in the order their versions are numbered.
    pub const ALL: [Augment; 5] = [
        Augment::Dark,
        Augment::Bright,
        Augment::Flat,
        Augment::Noise,
        Augment::Shift,
    ];

    pub fn name(self) -> String {
        match self {
            Augment::Dark => "dark".into(),
            Augment::Bright => "bright".into(),
            Augment::Flat => "flat".into(),
            Augment::Noise => "noise".into(),
            Augment::Shift => "shift".into(),
            Augment::Mix(n) => format!("mix{n}"),
        }
    }

    /// `dark`, `bright`, `flat`, `noise`, `shift` or `mix<N>` (N < 256).
    pub fn parse(s: &str) -> Option<Self> {
        if let Some(n) = s.strip_prefix("mix") {
            return n.parse().ok().map(Augment::Mix);
        }
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// The changed copy of an RGB8 frame of `w` × `h` pixels; `seed` varies the noise.
    pub fn apply(self, rgb: &[u8], w: u32, h: u32, seed: u64) -> Vec<u8> {
        let gamma = |g: f32, contrast: f32| tone(rgb, g, contrast);
        match self {
            Augment::Mix(n) => mix(rgb, w as usize, h as usize, seed, n),
            Augment::Dark => gamma(2.0, 0.7),
            Augment::Bright => gamma(0.5, 1.0),
            Augment::Flat => {
                let mean = rgb.iter().map(|&v| v as f32).sum::<f32>() / rgb.len().max(1) as f32;
                let flat: Vec<u8> = rgb
                    .iter()
                    .map(|&v| (mean + (v as f32 - mean) * 0.5).round() as u8)
                    .collect();
                box_blur(&flat, w as usize, h as usize, 1)
            }
            Augment::Noise => {
                let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
                let mut uniform = || {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s >> 11) as f32 / (1u64 << 53) as f32
                };
                add_noise(rgb, 12.0, &mut uniform)
            }
            Augment::Shift => {
                let (w, h) = (w as usize, h as usize);
                let lit = gamma(1.3, 1.0);
                let mut out = vec![0u8; lit.len()];
                for y in 0..h {
                    for x in 0..w {
                        let from = x.saturating_sub(3);
                        out[(y * w + x) * 3..][..3]
                            .copy_from_slice(&lit[(y * w + from) * 3..][..3]);
                    }
                }
                out
            }
        }
    }
}

/// Noise of σ `sd` grey levels per pixel (the same on R, G and B): a sum of four uniforms,
/// close to normal.
fn add_noise(rgb: &[u8], sd: f32, uniform: &mut impl FnMut() -> f32) -> Vec<u8> {
    // The sum of four U(0, 1) has σ = 1/√3.
    let scale = sd * 3f32.sqrt();
    rgb.chunks_exact(3)
        .flat_map(|px| {
            let n = (uniform() + uniform() + uniform() + uniform() - 2.0) * scale;
            px.iter()
                .map(move |&v| (v as f32 + n).round().clamp(0.0, 255.0) as u8)
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Gamma `g`, then `contrast` around mid-grey, through a 256-entry table.
fn tone(rgb: &[u8], g: f32, contrast: f32) -> Vec<u8> {
    let lut: Vec<u8> = (0..256)
        .map(|v| {
            let x = (v as f32 / 255.0).powf(g);
            (((x - 0.5) * contrast + 0.5) * 255.0)
                .round()
                .clamp(0.0, 255.0) as u8
        })
        .collect();
    rgb.iter().map(|&v| lut[v as usize]).collect()
}

/// [`Augment::Mix`].
fn mix(rgb: &[u8], w: usize, h: usize, seed: u64, n: u8) -> Vec<u8> {
    let mut s = (seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (n as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03))
        | 1;
    let mut uniform = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f32 / (1u64 << 53) as f32
    };
    let g = 0.5 + uniform() * 1.5;
    let contrast = 0.5 + uniform() * 0.6;
    let mut img = tone(rgb, g, contrast);
    let radius = (uniform() * 2.0) as usize;
    for _ in 0..radius {
        img = box_blur(&img, w, h, 1);
    }
    img = add_noise(&img, uniform() * 16.0, &mut uniform);
    let dx = (uniform() * 7.0) as isize - 3;
    let mut out = img.clone();
    for y in 0..h {
        for x in 0..w {
            let from = (x as isize - dx).clamp(0, w as isize - 1) as usize;
            out[(y * w + x) * 3..][..3].copy_from_slice(&img[(y * w + from) * 3..][..3]);
        }
    }
    // Half the time, a grey block over up to a fifth of the frame.
    let size = if uniform() < 0.5 { 0.0 } else { 0.45 };
    let (bw, bh) = (
        (uniform() * size * w as f32) as usize,
        (uniform() * size * h as f32) as usize,
    );
    let (bx, by) = (
        (uniform() * (w - bw) as f32) as usize,
        (uniform() * (h - bh) as f32) as usize,
    );
    let grey = (uniform() * 255.0) as u8;
    for y in by..by + bh {
        for x in bx..bx + bw {
            out[(y * w + x) * 3..][..3].fill(grey);
        }
    }
    out
}

/// Mean over a (2r+1) × (2r+1) window of an RGB8 image (edges use the pixels that exist).
fn box_blur(rgb: &[u8], w: usize, h: usize, r: usize) -> Vec<u8> {
    let mut out = vec![0u8; rgb.len()];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let (mut sum, mut n) = (0u32, 0u32);
                for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                    for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                        sum += rgb[(yy * w + xx) * 3 + c] as u32;
                        n += 1;
                    }
                }
                out[(y * w + x) * 3 + c] = ((sum + n / 2) / n) as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: u32, h: u32) -> Vec<u8> {
        (0..w * h)
            .flat_map(|i| [((i % w) * 255 / (w - 1)) as u8; 3])
            .collect()
    }

    #[test]
    fn each_change_does_what_its_name_says() {
        let (w, h) = (16, 4);
        let f = ramp(w, h);
        let mean = |v: &[u8]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        let spread = |v: &[u8]| {
            let m = mean(v);
            (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        assert!(mean(&Augment::Dark.apply(&f, w, h, 0)) < mean(&f) - 20.0);
        assert!(mean(&Augment::Bright.apply(&f, w, h, 0)) > mean(&f) + 20.0);
        assert!(spread(&Augment::Flat.apply(&f, w, h, 0)) < spread(&f) * 0.6);
        let noisy = Augment::Noise.apply(&f, w, h, 7);
        let diff: Vec<f64> = noisy
            .iter()
            .zip(&f)
            .map(|(&a, &b)| a as f64 - b as f64)
            .collect();
        let sd = (diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64).sqrt();
        assert!((6.0..18.0).contains(&sd), "noise sd {sd}");
        assert_eq!(noisy, Augment::Noise.apply(&f, w, h, 7), "seeded");
        assert_ne!(noisy, Augment::Noise.apply(&f, w, h, 8));
        // Shift: pixel x shows what pixel x − 3 showed (through gamma 1.3, which keeps order).
        let s = Augment::Shift.apply(&f, w, h, 0);
        assert_eq!(s[3 * 3], s[0]);
        assert!(s[10 * 3] < f[10 * 3]);
        for a in Augment::ALL
            .into_iter()
            .chain([Augment::Mix(0), Augment::Mix(7)])
        {
            assert_eq!(a.apply(&f, w, h, 1).len(), f.len());
            assert_eq!(Augment::parse(&a.name()), Some(a));
        }
        // Mix: each (frame, n) its own chain, the same every time.
        let m = |seed, n| Augment::Mix(n).apply(&f, w, h, seed);
        assert_eq!(m(3, 1), m(3, 1));
        assert_ne!(m(3, 1), m(3, 2));
        assert_ne!(m(3, 1), m(4, 1));
        assert_eq!(Augment::parse("mix300"), None);
    }
}
