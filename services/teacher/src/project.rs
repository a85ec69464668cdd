//! A projection stage for any teacher: `<teacher>+pca=D` describes an image with the teacher,
//! then PCA-whitens the descriptor to D values, L2-normalised ([`crate::pca`], as NetVLAD's
//! `pca=D`), with the mean and axes fitted on the map's images of each attribute and stored
//! in the bundle. A map of 50,000 images then holds D values an image instead of 3780 (HOG),
//! and a query reads D × 50,000 of them (docs/performance.md, docs/results.md).
//!
//! ```
//! use gcnloc_teacher::create;
//! let t = create("thumbnail+pca=8").unwrap();
//! assert_eq!((t.id().as_str(), t.dim(), t.needs_fit()), ("thumbnail:64x32,patch=8+pca=8", 8, true));
//! assert!(create("thumbnail+pca=0").is_err());
//! ```

use crate::pca::Whitening;
use crate::{RgbImage, Teacher, TeacherError};

/// The separator of the projection option in a teacher spec or id.
/// The version of the projection code ([`Teacher::version`]).
pub const VERSION: u32 = 1;
const PCA: &str = "+pca=";

/// Images the whitening is fitted on (at least 2 D + 1: D axes need more than D images).
const FIT_IMAGES: usize = 512;

/// `spec` split into the teacher's own spec and D, when it ends in `+pca=D`.
pub fn split(spec: &str) -> Option<Result<(&str, usize), TeacherError>> {
    let (inner, d) = spec.rsplit_once(PCA)?;
    Some(
        d.parse::<usize>()
            .ok()
            .filter(|&d| d > 0)
            .map(|d| (inner, d))
            .ok_or_else(|| TeacherError::Spec(format!("{spec}: pca={d:?} is not a number ≥ 1"))),
    )
}

/// A teacher id without its settings, but with its projection: `hog:128x64,…` is `hog`,
/// `hog:128x64,…+pca=256` is `hog+pca=256` (the name of eval's rows).
pub fn short_id(id: &str) -> String {
    let name = id.split([':', '+']).next().unwrap_or(id);
    match id.rsplit_once(PCA) {
        Some((_, d)) => format!("{name}{PCA}{d}"),
        None => name.to_string(),
    }
}

/// A teacher followed by a PCA-whitening fitted on the map.
pub struct Projected {
    inner: Box<dyn Teacher>,
    output: usize,
    whitening: Option<Whitening>,
    raw: Vec<f32>,
}

impl Projected {
    pub fn new(inner: Box<dyn Teacher>, output: usize) -> Result<Self, TeacherError> {
        if output > inner.dim() {
            return Err(TeacherError::Spec(format!(
                "pca={output} is more than the {} values of {}",
                inner.dim(),
                inner.id()
            )));
        }
        let raw = vec![0f32; inner.dim()];
        Ok(Self {
            inner,
            output,
            whitening: None,
            raw,
        })
    }
}

impl Teacher for Projected {
    fn id(&self) -> String {
        format!("{}{PCA}{}", self.inner.id(), self.output)
    }

    fn version(&self) -> String {
        format!("{}+pca/{VERSION}", self.inner.version())
    }

    fn dim(&self) -> usize {
        self.output
    }

    fn compute(&mut self, image: RgbImage<'_>, out: &mut [f32]) -> Result<(), TeacherError> {
        let w = self
            .whitening
            .as_ref()
            .ok_or_else(|| TeacherError::Spec(format!("{}: not fitted on a map", self.id())))?;
        self.inner
            .describe(image.pixels, image.width, image.height, &mut self.raw)?;
        w.project(&self.raw, out);
        Ok(())
    }

    fn needs_fit(&self) -> bool {
        true
    }

    fn fit_images(&self) -> usize {
        FIT_IMAGES
            .max(2 * self.output + 1)
            .max(self.inner.fit_images())
    }

    /// Fits the teacher (if it learns), then the whitening on its descriptors of `images`.
    fn fit(&mut self, images: &[(Vec<u8>, u32, u32)]) -> Result<(), TeacherError> {
        if self.inner.needs_fit() {
            self.inner.fit(images)?;
        }
        let raw = self.inner.dim();
        let mut vectors = vec![0f32; images.len() * raw];
        for ((rgb, w, h), out) in images.iter().zip(vectors.chunks_exact_mut(raw)) {
            self.inner.describe(rgb, *w, *h, out)?;
        }
        let fitted = Whitening::fit(&vectors, raw, self.output)
            .map_err(|e| TeacherError::Spec(format!("{}: {e}", self.id())))?;
        self.whitening = Some(fitted);
        Ok(())
    }

    /// The teacher's own state (its length first), then the whitening's mean and axes.
    fn state(&self) -> Vec<f32> {
        let Some(w) = &self.whitening else {
            return Vec::new();
        };
        let inner = self.inner.state();
        std::iter::once(inner.len() as f32)
            .chain(inner)
            .chain(w.state())
            .collect()
    }

    fn restore(&mut self, state: &[f32]) -> Result<(), TeacherError> {
        let id = self.id();
        let bad = |m: String| TeacherError::Spec(format!("{id}: {m}"));
        let (&len, rest) = state
            .split_first()
            .ok_or_else(|| bad("no fitted state in the map (rebuild it)".into()))?;
        let len = len as usize;
        if rest.len() < len {
            return Err(bad(format!(
                "a state of {} values, the teacher's own needs {len}",
                rest.len()
            )));
        }
        self.inner.restore(&rest[..len])?;
        self.whitening =
            Some(Whitening::restore(&rest[len..], self.inner.dim(), self.output).map_err(bad)?);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::short_id;
    use crate::create;

    fn images(n: usize) -> Vec<(Vec<u8>, u32, u32)> {
        (0..n)
            .map(|i| {
                let px = (0..32 * 16)
                    .flat_map(|p| [((p * (i + 3) + i * 7) % 251) as u8; 3])
                    .collect();
                (px, 32, 16)
            })
            .collect()
    }

    #[test]
    fn a_projected_teacher_fits_describes_and_restores_to_the_same_values() {
        let mut t = create("thumbnail+pca=6").unwrap();
        let imgs = images(t.fit_images().min(40));
        assert!(
            t.describe(&imgs[0].0, 32, 16, &mut [0.0; 6]).is_err(),
            "not fitted yet"
        );
        t.fit(&imgs).unwrap();
        let mut a = [0f32; 6];
        t.describe(&imgs[3].0, 32, 16, &mut a).unwrap();
        assert!(
            (a.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-4,
            "L2: {a:?}"
        );
        let mut back = crate::create_from_id(&t.id()).unwrap();
        back.restore(&t.state()).unwrap();
        let mut b = [0f32; 6];
        back.describe(&imgs[3].0, 32, 16, &mut b).unwrap();
        assert_eq!(a, b);
        assert!(back.restore(&t.state()[..3]).is_err());
        assert!(back
            .restore(&[])
            .unwrap_err()
            .to_string()
            .contains("rebuild"));
    }

    #[test]
    fn short_ids_keep_the_name_and_the_projection() {
        assert_eq!(short_id("hog:128x64,block=16"), "hog");
        assert_eq!(short_id("hog:128x64,block=16+pca=256"), "hog+pca=256");
        assert_eq!(short_id("thumbnail"), "thumbnail");
        assert_eq!(crate::for_map("auto", 9_999), "hog");
        assert_eq!(crate::for_map("auto", 10_000), "hog+pca=256");
        assert_eq!(crate::for_map("thumbnail", 50_000), "thumbnail");
    }

    #[test]
    fn bad_projections_are_refused_with_the_spec() {
        for (spec, want) in [
            ("hog+pca=x", "pca=\"x\" is not a number"),
            ("hog+pca=4000", "more than the 3780 values"),
        ] {
            let e = create(spec).err().expect(spec).to_string();
            assert!(e.contains(want), "{spec}: {e}");
        }
        // Fewer map images than axes: said when fitting.
        let mut t = create("thumbnail+pca=30").unwrap();
        let e = t.fit(&images(10)).unwrap_err().to_string();
        assert!(e.contains("needs more than 30 map images"), "{e}");
    }
}
