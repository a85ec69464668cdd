//! `gcnloc map images`: a map's frames and attribute images as PNG files, made as the live
//! pipeline makes them — each frame decoded as its dataset's reader decodes it (a RobotCar
//! frame demosaiced and cropped, as the source publishes it), each attribute image by the filter's
//! own library code with the bundle's settings (`gcnloc map info`'s `settings`). An outside
//! teacher describes these to make its map (docs/clients.md): what it then sees live on
//! `frame/<attribute>` is made the same way.

use crate::error::BoxError;
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_offline::describe::AttributeMaker;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct MapImagesArgs {
    /// The map bundle (`gcnloc build-map`).
    pub bundle: PathBuf,
    /// Folder to write into: `<out>/<attribute>/<position>.png` for each map frame, the
    /// position being the frame's in `gcnloc map info`'s `frames` (5 digits).
    #[arg(long)]
    pub out: PathBuf,
    /// Attributes, comma-separated (rgb, canny, segment, depth; default: the bundle's).
    #[arg(long)]
    pub attributes: Option<String>,
}

/// What was written: the files of each attribute, in the bundle's frame order.
#[derive(Serialize, Debug)]
pub struct MapImages {
    pub map_id: String,
    pub attributes: std::collections::BTreeMap<String, Vec<PathBuf>>,
}

/// The file of map frame `position`'s `attribute` image under `out`.
pub fn image_path(out: &Path, attribute: Attribute, position: usize) -> PathBuf {
    out.join(attribute.name())
        .join(format!("{position:05}.png"))
}

pub fn run(a: &MapImagesArgs) -> Result<MapImages, BoxError> {
    let bundle = MapBundle::read(&a.bundle)?;
    let attributes = match &a.attributes {
        Some(list) => Attribute::parse_list(list).map_err(|e| format!("--attributes: {e}"))?,
        None => bundle
            .attributes
            .iter()
            .map(|d| {
                Attribute::parse(&d.attribute)
                    .ok_or_else(|| format!("{}: attribute {:?}", a.bundle.display(), d.attribute))
            })
            .collect::<Result<_, _>>()?,
    };
    let mut maker = AttributeMaker::new(&attributes, &bundle.attribute_settings)?;
    // Absolute, so the printed files open from any folder.
    let out = std::path::absolute(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    for &attr in &attributes {
        let dir = out.join(attr.name());
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let mut written: std::collections::BTreeMap<String, Vec<PathBuf>> = attributes
        .iter()
        .map(|a| (a.name().to_string(), Vec::new()))
        .collect();
    let total = bundle.frames.len();
    for (position, frame) in bundle.frames.iter().enumerate() {
        let (w, h, rgb) = gcnloc_truth::dataset::open_frame(&bundle.dataset, &frame.path)
            .and_then(gcnloc_truth::dataset::decode_all)
            .map_err(|e| {
                format!(
                    "{}: map frame {position} ({}): {e}",
                    a.bundle.display(),
                    frame.path.display()
                )
            })?;
        for &attr in &attributes {
            let image = maker.image(attr, &rgb, w, h)?;
            let (w, h) = maker.size_of(attr, w, h);
            let path = image_path(&out, attr, position);
            let saved = match attr {
                // Edges and depth are grey: one channel of the R = G = B image.
                Attribute::Canny | Attribute::Depth => {
                    let grey: Vec<u8> = image.iter().step_by(3).copied().collect();
                    image::save_buffer(&path, &grey, w, h, image::ColorType::L8)
                }
                Attribute::Rgb | Attribute::Segment => {
                    image::save_buffer(&path, &image, w, h, image::ColorType::Rgb8)
                }
            };
            saved.map_err(|e| format!("{}: {e}", path.display()))?;
            written.get_mut(attr.name()).expect("listed").push(path);
        }
        if (position + 1) % 100 == 0 || position + 1 == total {
            eprintln!("gcnloc map images: {}/{total} frames", position + 1);
        }
    }
    Ok(MapImages {
        map_id: format!("{:08x}", bundle.map_id()),
        attributes: written,
    })
}
