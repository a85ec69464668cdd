//! Changed copies of a map frame — darker, brighter, flatter, blurred, noisy, shifted — that
//! the default student trains on, ranked against the unchanged map: a map image ranked
//! against its own map always finds itself first, a query from another season does not
//! (docs/results.md, "the default student").
//!
//! Each change is deterministic (the noise is seeded by the frame's position), so a training
//! run is reproducible.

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

    pub fn name(self) -> &'static str {
        match self {
            Augment::Dark => "dark",
            Augment::Bright => "bright",
            Augment::Flat => "flat",
            Augment::Noise => "noise",
            Augment::Shift => "shift",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// The changed copy of an RGB8 frame of `w` × `h` pixels; `seed` varies the noise.
    pub fn apply(self, rgb: &[u8], w: u32, h: u32, seed: u64) -> Vec<u8> {
        let gamma = |g: f32, contrast: f32| -> Vec<u8> {
            let lut: Vec<u8> = (0..256)
                .map(|v| {
                    let x = (v as f32 / 255.0).powf(g);
                    (((x - 0.5) * contrast + 0.5) * 255.0).round().clamp(0.0, 255.0) as u8
                })
                .collect();
            rgb.iter().map(|&v| lut[v as usize]).collect()
        };
        match self {
            Augment::Dark => gamma(2.0, 0.7),
            Augment::Bright => gamma(0.5, 1.0),
            Augment::Flat => {
                let mean = rgb.iter().map(|&v| v as f32).sum::<f32>() / rgb.len().max(1) as f32;
                let flat: Vec<u8> = rgb
                    .iter()
                    .map(|&v| (mean + (v as f32 - mean) * 0.5).round() as u8)
                    .collect();
                box_blur(&flat, w as usize, h as usize)
            }
            Augment::Noise => {
                let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
                let mut uniform = || {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    (s >> 11) as f32 / (1u64 << 53) as f32
                };
                rgb.chunks_exact(3)
                    .flat_map(|px| {
                        // A sum of four uniforms: close to normal, σ ≈ 12 after scaling.
                        let n = (uniform() + uniform() + uniform() + uniform() - 2.0) * 20.8;
                        px.iter()
                            .map(move |&v| (v as f32 + n).round().clamp(0.0, 255.0) as u8)
                            .collect::<Vec<_>>()
                    })
                    .collect()
            }
            Augment::Shift => {
                let (w, h) = (w as usize, h as usize);
                let lit = gamma(1.3, 1.0);
                let mut out = vec![0u8; lit.len()];
                for y in 0..h {
                    for x in 0..w {
                        let from = x.saturating_sub(3);
                        out[(y * w + x) * 3..][..3].copy_from_slice(&lit[(y * w + from) * 3..][..3]);
                    }
                }
                out
            }
        }
    }
}

/// 3 × 3 mean of an RGB8 image (edges use the pixels that exist).
fn box_blur(rgb: &[u8], w: usize, h: usize) -> Vec<u8> {
    let mut out = vec![0u8; rgb.len()];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let (mut sum, mut n) = (0u32, 0u32);
                for yy in y.saturating_sub(1)..(y + 2).min(h) {
                    for xx in x.saturating_sub(1)..(x + 2).min(w) {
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
        let diff: Vec<f64> = noisy.iter().zip(&f).map(|(&a, &b)| a as f64 - b as f64).collect();
        let sd = (diff.iter().map(|d| d * d).sum::<f64>() / diff.len() as f64).sqrt();
        assert!((6.0..18.0).contains(&sd), "noise sd {sd}");
        assert_eq!(noisy, Augment::Noise.apply(&f, w, h, 7), "seeded");
        assert_ne!(noisy, Augment::Noise.apply(&f, w, h, 8));
        // Shift: pixel x shows what pixel x − 3 showed (through gamma 1.3, which keeps order).
        let s = Augment::Shift.apply(&f, w, h, 0);
        assert_eq!(s[3 * 3], s[0]);
        assert!(s[10 * 3] < f[10 * 3]);
        for a in Augment::ALL {
            assert_eq!(a.apply(&f, w, h, 1).len(), f.len());
            assert_eq!(Augment::parse(a.name()), Some(a));
        }
    }
}
