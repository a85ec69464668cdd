//! Datasets replayed by the source and read by the offline commands.
//!
//! A dataset is chosen by a spec string: `nordland:<season folder>` (files
//! `images-NNNNN.png`, frames aligned across seasons by file number), `folder:<dir>` (any
//! images, in name order), or a bare path, whose layout is detected. Every reader gives the
//! same thing: the frames in order, with the path each came from and what is known of it.

use image::{ColorType, ImageDecoder, ImageReader};
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// One frame of a dataset, before its image is read.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// Position in the dataset's order (0-based).
    pub index: u64,
    pub path: PathBuf,
    /// WGS84 degrees; NaN when unknown.
    pub latitude: f64,
    pub longitude: f64,
    /// Distance travelled from the first frame, metres; NaN when unknown.
    pub odometry_m: f64,
    /// Ground-truth place class, when the dataset defines one.
    pub class_id: Option<u32>,
}

impl FrameRecord {
    fn at(index: usize, path: PathBuf) -> Self {
        Self {
            index: index as u64,
            path,
            latitude: f64::NAN,
            longitude: f64::NAN,
            odometry_m: f64::NAN,
            class_id: None,
        }
    }
}

/// A dataset that can be listed: its frames in order. Readers for more layouts (RobotCar)
/// implement this trait.
pub trait FrameReader: Send {
    /// What the spec named, e.g. `nordland:data/nordland/summer`.
    fn describe(&self) -> String;
    fn frames(&self) -> &[FrameRecord];
}

/// A dataset spec that could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset folder {0} does not exist")]
    NotFound(PathBuf),
    #[error("dataset path {0} is not a folder")]
    NotAFolder(PathBuf),
    #[error("cannot list dataset folder {path}: {source}")]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("dataset folder {path} holds no {what}")]
    Empty { path: PathBuf, what: &'static str },
    #[error(
        "unknown dataset kind {kind:?} in spec {spec:?} (use nordland:<folder> or folder:<folder>)"
    )]
    UnknownKind { kind: String, spec: String },
}

/// Opens the dataset named by `spec` (see the module docs).
pub fn open(spec: &str) -> Result<Box<dyn FrameReader>, DatasetError> {
    match spec.split_once(':') {
        Some(("nordland", path)) => Ok(Box::new(Nordland::open(Path::new(path))?)),
        Some(("folder", path)) => Ok(Box::new(ImageFolder::open(Path::new(path))?)),
        Some((kind, _)) if !Path::new(spec).exists() && !kind.contains('/') => {
            Err(DatasetError::UnknownKind {
                kind: kind.to_string(),
                spec: spec.to_string(),
            })
        }
        _ => {
            let path = Path::new(spec);
            match Nordland::open(path) {
                Ok(n) => Ok(Box::new(n)),
                Err(DatasetError::Empty { .. }) => Ok(Box::new(ImageFolder::open(path)?)),
                Err(e) => Err(e),
            }
        }
    }
}

fn list_dir(path: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    if !path.exists() {
        return Err(DatasetError::NotFound(path.to_path_buf()));
    }
    if !path.is_dir() {
        return Err(DatasetError::NotAFolder(path.to_path_buf()));
    }
    let list_err = |source| DatasetError::List {
        path: path.to_path_buf(),
        source,
    };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(path).map_err(list_err)? {
        let p = entry.map_err(list_err)?.path();
        if p.is_file() {
            out.push(p);
        }
    }
    Ok(out)
}

/// One season of the Nordland layout: `images-NNNNN.png`, ordered by file number.
pub struct Nordland {
    folder: PathBuf,
    frames: Vec<FrameRecord>,
}

/// The file number of a Nordland frame name (`images-00180.png` → 180).
pub fn nordland_number(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    name.strip_prefix("images-")?
        .strip_suffix(".png")?
        .parse()
        .ok()
}

impl Nordland {
    pub fn open(folder: &Path) -> Result<Self, DatasetError> {
        let mut numbered: Vec<(u64, PathBuf)> = list_dir(folder)?
            .into_iter()
            .filter_map(|p| nordland_number(&p).map(|n| (n, p)))
            .collect();
        if numbered.is_empty() {
            return Err(DatasetError::Empty {
                path: folder.to_path_buf(),
                what: "Nordland frames (images-NNNNN.png)",
            });
        }
        numbered.sort();
        let frames = numbered
            .into_iter()
            .enumerate()
            .map(|(i, (_, p))| FrameRecord::at(i, p))
            .collect();
        Ok(Self {
            folder: folder.to_path_buf(),
            frames,
        })
    }
}

impl FrameReader for Nordland {
    fn describe(&self) -> String {
        format!("nordland:{}", self.folder.display())
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
}

/// Any folder of images (png, jpg, jpeg), in file-name order.
pub struct ImageFolder {
    folder: PathBuf,
    frames: Vec<FrameRecord>,
}

fn is_image(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

impl ImageFolder {
    pub fn open(folder: &Path) -> Result<Self, DatasetError> {
        let mut paths: Vec<PathBuf> = list_dir(folder)?
            .into_iter()
            .filter(|p| is_image(p))
            .collect();
        if paths.is_empty() {
            return Err(DatasetError::Empty {
                path: folder.to_path_buf(),
                what: "images (.png, .jpg, .jpeg)",
            });
        }
        paths.sort();
        let frames = paths
            .into_iter()
            .enumerate()
            .map(|(i, p)| FrameRecord::at(i, p))
            .collect();
        Ok(Self {
            folder: folder.to_path_buf(),
            frames,
        })
    }
}

impl FrameReader for ImageFolder {
    fn describe(&self) -> String {
        format!("folder:{}", self.folder.display())
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
}

/// An image file that could not be read or decoded.
#[derive(Debug, thiserror::Error)]
#[error("cannot read image {path}: {reason}")]
pub struct ImageError {
    pub path: PathBuf,
    pub reason: String,
}

/// Decodes the pixels into a buffer of the right size.
type Decode = Box<dyn FnOnce(&mut [u8]) -> Result<(), String>>;

/// An image file whose header has been read: its size is known, its pixels not yet decoded.
/// Decoding goes straight into a caller's buffer (for the source: shared memory).
pub struct PendingImage {
    path: PathBuf,
    decoder: Decode,
    pub width: u32,
    pub height: u32,
}

impl PendingImage {
    /// Reads the file and its header.
    pub fn open(path: &Path) -> Result<Self, ImageError> {
        let err = |reason: String| ImageError {
            path: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        let reader = ImageReader::new(Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| err(e.to_string()))?;
        let decoder = reader.into_decoder().map_err(|e| err(e.to_string()))?;
        let (width, height) = decoder.dimensions();
        let direct = decoder.color_type() == ColorType::Rgb8;
        let decode = move |out: &mut [u8]| -> Result<(), String> {
            if direct {
                decoder.read_image(out).map_err(|e| e.to_string())
            } else {
                // Grey, RGBA or 16-bit files: convert through a buffer.
                let img = image::DynamicImage::from_decoder(decoder).map_err(|e| e.to_string())?;
                out.copy_from_slice(img.to_rgb8().as_raw());
                Ok(())
            }
        };
        Ok(Self {
            path: path.to_path_buf(),
            decoder: Box::new(decode),
            width,
            height,
        })
    }

    /// Bytes of the RGB8 image.
    pub fn rgb_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Decodes the pixels as RGB8 into `out`, which must be [`Self::rgb_bytes`] long.
    pub fn decode_rgb_into(self, out: &mut [u8]) -> Result<(), ImageError> {
        let err = |reason: String| ImageError {
            path: self.path.clone(),
            reason,
        };
        if out.len() != self.rgb_bytes() {
            return Err(err(format!(
                "buffer of {} bytes for a {}x{} RGB image",
                out.len(),
                self.width,
                self.height
            )));
        }
        (self.decoder)(out).map_err(err)
    }
}

/// Reads a whole image as RGB8 (width, height, pixels).
pub fn read_rgb(path: &Path) -> Result<(u32, u32, Vec<u8>), ImageError> {
    let img = PendingImage::open(path)?;
    let (w, h) = (img.width, img.height);
    let mut buf = vec![0; img.rgb_bytes()];
    img.decode_rgb_into(&mut buf)?;
    Ok((w, h, buf))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gcnloc-dataset-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn write_png(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) {
        let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb(f(x, y)));
        img.save(path).unwrap();
    }

    #[test]
    fn nordland_frames_are_ordered_by_file_number() {
        let d = temp_dir("order");
        for n in [1000, 20, 300] {
            write_png(&d.join(format!("images-{n:05}.png")), 4, 2, |_, _| {
                [1, 2, 3]
            });
        }
        std::fs::write(d.join("notes.txt"), "not a frame").unwrap();
        let ds = open(&format!("nordland:{}", d.display())).unwrap();
        let numbers: Vec<u64> = ds
            .frames()
            .iter()
            .map(|f| nordland_number(&f.path).unwrap())
            .collect();
        assert_eq!(numbers, [20, 300, 1000]);
        assert_eq!(ds.frames()[2].index, 2);
        // A bare path with the Nordland layout is detected as Nordland.
        assert!(open(d.to_str().unwrap())
            .unwrap()
            .describe()
            .starts_with("nordland:"));
    }

    #[test]
    fn missing_and_empty_folders_name_the_path() {
        let e = open("nordland:/no/such/place").err().unwrap();
        assert!(e.to_string().contains("/no/such/place"), "{e}");
        let d = temp_dir("empty");
        let e = open(&format!("folder:{}", d.display())).err().unwrap();
        assert!(e.to_string().contains(d.to_str().unwrap()), "{e}");
        let e = open("robotcar2:/x").err().unwrap();
        assert!(e.to_string().contains("robotcar2"), "{e}");
    }

    #[test]
    fn decoding_gives_the_pixels_written_grey_files_too() {
        let d = temp_dir("decode");
        let p = d.join("a.png");
        write_png(&p, 5, 3, |x, y| [x as u8 * 10, y as u8 * 20, 7]);
        let (w, h, px) = read_rgb(&p).unwrap();
        assert_eq!((w, h), (5, 3));
        assert_eq!(&px[(5 + 2) * 3..(5 + 2) * 3 + 3], &[20, 20, 7]);
        let g = d.join("g.png");
        image::GrayImage::from_fn(2, 2, |x, _| image::Luma([x as u8 * 100]))
            .save(&g)
            .unwrap();
        let (_, _, px) = read_rgb(&g).unwrap();
        assert_eq!(px, [0, 0, 0, 100, 100, 100, 0, 0, 0, 100, 100, 100]);
        std::fs::write(d.join("bad.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = read_rgb(&d.join("bad.png")).unwrap_err();
        assert!(e.to_string().contains("bad.png"), "{e}");
    }
}
