//! What of gcnloc needs OpenCV beside the attribute filters: model files (ONNX) run through
//! OpenCV's dnn module — where to find them, and loading them
//! with errors that name the file.
//!
//! The repository ships its models in `models/` (see docs/models.md). A service finds a
//! model given by name in, in order: `$GCNLOC_MODELS`, a `models/` folder beside the binary
//! or up to four folders above it (so the checkout a binary was built in), and `./models`.

pub mod espnet;
pub mod video;

use opencv::core::{Mat, Vector};
use opencv::dnn;
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// A model file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model file {0} does not exist")]
    Missing(PathBuf),
    #[error("model {name} not found (looked in {looked})")]
    NotFound { name: String, looked: String },
    #[error("cannot load model {path}: {reason}")]
    Load { path: PathBuf, reason: String },
    #[error("model {path} has outputs {found:?}, expected {expected:?}")]
    Outputs {
        path: PathBuf,
        expected: Vec<String>,
        found: Vec<String>,
    },
    #[error("model {path}: {reason}")]
    Run { path: PathBuf, reason: String },
    #[error(
        "model {path} is not the file {sums} names: its SHA-256 is {found}, expected {expected} \
         (a damaged copy? fetch it again, or use your own model from a folder without SHA256SUMS)"
    )]
    Checksum {
        path: PathBuf,
        sums: PathBuf,
        expected: String,
        found: String,
    },
}

/// The file beside a model that lists the SHA-256 of the known models (`sha256sum` format).
pub const CHECKSUMS: &str = "SHA256SUMS";

/// Checks `path` against the SHA-256 its folder's [`CHECKSUMS`] file lists for its name. A
/// model the file does not list (or a folder without one: a user's own model) is not
/// checked; a listed model whose bytes differ is an error.
pub fn verify_checksum(path: &Path) -> Result<(), ModelError> {
    use sha2::{Digest, Sha256};
    let sums = path.with_file_name(CHECKSUMS);
    let Ok(text) = std::fs::read_to_string(&sums) else {
        return Ok(());
    };
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let Some(expected) = text.lines().find_map(|l| {
        let (sum, file) = l.split_once(char::is_whitespace)?;
        (file.trim_start().trim_start_matches('*') == name).then(|| sum.to_ascii_lowercase())
    }) else {
        return Ok(());
    };
    let bytes = std::fs::read(path).map_err(|e| ModelError::Load {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let found: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    if found != expected {
        return Err(ModelError::Checksum {
            path: path.to_path_buf(),
            sums,
            expected,
            found,
        });
    }
    Ok(())
}

/// The folders searched for a model given by name.
pub fn search_path() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("GCNLOC_MODELS") {
        dirs.push(PathBuf::from(d));
    }
    if let Ok(exe) = std::env::current_exe() {
        // Beside the binary, and up to the checkout it was built in (target/<profile>/ and
        // target/<profile>/deps/ for tests).
        dirs.extend(exe.ancestors().skip(1).take(4).map(|d| d.join("models")));
    }
    dirs.push(PathBuf::from("models"));
    dirs
}

/// The model file to use: `given` as it is, or `default_name` from [`search_path`].
pub fn locate(given: Option<&Path>, default_name: &str) -> Result<PathBuf, ModelError> {
    if let Some(p) = given {
        return if p.is_file() {
            Ok(p.to_path_buf())
        } else {
            Err(ModelError::Missing(p.to_path_buf()))
        };
    }
    let dirs = search_path();
    dirs.iter()
        .map(|d| d.join(default_name))
        .find(|p| p.is_file())
        .ok_or_else(|| ModelError::NotFound {
            name: default_name.to_string(),
            looked: dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// An ONNX network loaded in OpenCV's dnn, with the outputs it is asked for.
pub struct OnnxNet {
    net: dnn::Net,
    path: PathBuf,
    outputs: Vector<String>,
}

impl OnnxNet {
    /// Loads `path` and checks that the network has every output in `outputs` (none given:
    /// the network's own outputs).
    pub fn load(path: &Path, outputs: &[&str]) -> Result<Self, ModelError> {
        if !path.is_file() {
            return Err(ModelError::Missing(path.to_path_buf()));
        }
        verify_checksum(path)?;
        let load_err = |e: opencv::Error| ModelError::Load {
            path: path.to_path_buf(),
            reason: e.message,
        };
        let path_str = path.to_str().ok_or_else(|| ModelError::Load {
            path: path.to_path_buf(),
            reason: "the path is not UTF-8".into(),
        })?;
        let net = dnn::read_net_from_onnx(path_str).map_err(load_err)?;
        if net.empty().map_err(load_err)? {
            return Err(ModelError::Load {
                path: path.to_path_buf(),
                reason: "OpenCV read no layers".into(),
            });
        }
        let found: Vec<String> = net
            .get_unconnected_out_layers_names()
            .map_err(load_err)?
            .iter()
            .collect();
        let all_layers: Vec<String> = net.get_layer_names().map_err(load_err)?.iter().collect();
        // An output may also be an inner layer's name (ESPNet's `features`).
        if !outputs
            .iter()
            .all(|o| found.iter().chain(&all_layers).any(|f| f == o))
        {
            return Err(ModelError::Outputs {
                path: path.to_path_buf(),
                expected: outputs.iter().map(|s| s.to_string()).collect(),
                found,
            });
        }
        let outputs = if outputs.is_empty() {
            Vector::from_iter(found.iter().map(String::as_str))
        } else {
            Vector::from_iter(outputs.iter().copied())
        };
        Ok(Self {
            net,
            path: path.to_path_buf(),
            outputs,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Runs the network on one input tensor of shape `shape` (row-major f32), returning the
    /// requested outputs in order.
    pub fn run(&mut self, input: &[f32], shape: &[i32]) -> Result<Vec<Mat>, ModelError> {
        let run_err = |e: opencv::Error| ModelError::Run {
            path: self.path.clone(),
            reason: e.message,
        };
        let expected: i32 = shape.iter().product();
        if expected as usize != input.len() {
            return Err(ModelError::Run {
                path: self.path.clone(),
                reason: format!("input of {} values for shape {shape:?}", input.len()),
            });
        }
        let blob = Mat::new_nd_with_data(shape, input).map_err(run_err)?;
        self.net
            .set_input(&blob, "", 1.0, opencv::core::Scalar::default())
            .map_err(run_err)?;
        let mut outs: Vector<Mat> = Vector::new();
        self.net
            .forward(&mut outs, &self.outputs)
            .map_err(run_err)?;
        Ok(outs.to_vec())
    }
}

/// An RGB8 buffer that does not match its size.
#[derive(Debug, thiserror::Error)]
pub enum ImageInputError {
    #[error("RGB input has {actual} bytes, expected {expected} for {width}x{height}")]
    Size {
        width: u32,
        height: u32,
        expected: usize,
        actual: usize,
    },
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// An RGB8 frame at the size its attribute images are made at (a map's, whatever the
/// camera's: `gcnloc_contract::attributes::AttributeSize`): the frame itself when it is that
/// size, else a copy made by [`resize_rgb`], kept here and reused frame to frame.
pub struct AtSize {
    resized: Mat,
}

impl Default for AtSize {
    fn default() -> Self {
        Self {
            resized: Mat::default(),
        }
    }
}

impl AtSize {
    /// `rgb` (`width × height`) at `out_w × out_h`.
    pub fn frame<'a>(
        &'a mut self,
        rgb: &'a [u8],
        (width, height): (u32, u32),
        (out_w, out_h): (u32, u32),
    ) -> Result<&'a [u8], ImageInputError> {
        if (width, height) == (out_w, out_h) {
            return Ok(rgb);
        }
        resize_rgb(rgb, width, height, out_w, out_h, &mut self.resized)?;
        Ok(self.resized.data_bytes()?)
    }
}

/// Resizes an RGB8 frame (`height × width × 3`) to `out_w × out_h` into `resized` (CV_8UC3).
/// Downscaling averages pixel areas (anti-aliased, like the PIL resize the reference
/// inputs were made with); upscaling is bilinear.
pub fn resize_rgb(
    rgb: &[u8],
    width: u32,
    height: u32,
    out_w: u32,
    out_h: u32,
    resized: &mut Mat,
) -> Result<(), ImageInputError> {
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected || width == 0 || height == 0 {
        return Err(ImageInputError::Size {
            width,
            height,
            expected,
            actual: rgb.len(),
        });
    }
    let src = Mat::new_rows_cols_with_data(height as i32, width as i32 * 3, rgb)?;
    let src = src.reshape(3, height as i32)?;
    let interpolation = if out_w < width || out_h < height {
        opencv::imgproc::INTER_AREA
    } else {
        opencv::imgproc::INTER_LINEAR
    };
    opencv::imgproc::resize(
        &src,
        resized,
        opencv::core::Size::new(out_w as i32, out_h as i32),
        0.0,
        0.0,
        interpolation,
    )?;
    Ok(())
}

/// The values of a float tensor output (continuous, any number of dimensions).
pub fn tensor_values(m: &Mat) -> opencv::Result<&[f32]> {
    let n = m.total();
    let ptr = m.ptr(0)? as *const f32;
    if m.typ() != opencv::core::CV_32F || !m.is_continuous() {
        return Err(opencv::Error::new(
            opencv::core::StsBadArg,
            "expected a continuous CV_32F tensor",
        ));
    }
    // SAFETY: a continuous CV_32F Mat holds `total()` f32 values from its first byte, alive
    // as long as the borrow of `m`.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

/// The shape of a tensor output.
pub fn tensor_shape(m: &Mat) -> Vec<i32> {
    let sizes = m.mat_size();
    (0..m.dims()).map(|i| sizes[i as usize]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_and_corrupt_models_name_the_file() {
        let e = OnnxNet::load(Path::new("/no/such/model.onnx"), &["x"])
            .err()
            .unwrap();
        assert!(e.to_string().contains("/no/such/model.onnx"), "{e}");
        let bad =
            std::env::temp_dir().join(format!("gcnloc-bad-model-{}.onnx", std::process::id()));
        std::fs::write(&bad, b"this is not an onnx protobuf at all").unwrap();
        let e = OnnxNet::load(&bad, &["x"]).err().unwrap();
        assert!(e.to_string().contains(bad.to_str().unwrap()), "{e}");
        let e = locate(None, "no-such-model.onnx").unwrap_err();
        assert!(e.to_string().contains("no-such-model.onnx"), "{e}");
    }
}
