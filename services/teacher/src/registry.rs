//! Every teacher by its spec (the `--teacher` option): [`create`] names each one, and the
//! default a map gets. Adding a teacher is a new module with an `impl Teacher` and one line
//! in [`create`].

use crate::teacher::{Teacher, TeacherError};
use crate::{hog, netvlad, onnx, project, thumbnail};

/// build-map's and eval's default teacher: `auto`, by the map's size ([`for_map`]).
pub const DEFAULT_TEACHER: &str = "auto";

/// The teacher spec `spec` stands for on a map of `images` images: `auto` is `hog`, or
/// `hog+pca=256` for a large map ([`gcnloc_contract::map::LARGE_MAP_IMAGES`]); any other spec
/// is itself.
pub fn for_map(spec: &str, images: usize) -> &str {
    match spec {
        "auto" if images >= gcnloc_contract::map::LARGE_MAP_IMAGES => "hog+pca=256",
        "auto" => "hog",
        other => other,
    }
}

/// The teachers [`create`] knows.
pub const TEACHERS: &str =
    "hog, thumbnail, netvlad[:k=K,size=WxH,pca=D], onnx:<file>[,size=WxH][,scale=s][,mean=r/g/b][,bgr][,l2], and any of them +pca=D (PCA-whitened to D values, fitted on the map)";

/// A comma-separated list of teacher specs (`gcnloc eval --teachers`, `gcnloc bench
/// teacher`): a spec's own options also use commas (`onnx:m.onnx,size=64x32,l2`,
/// `netvlad:k=16,size=256x128`), so a part starts a new spec only when it begins with a
/// teacher's name (`hog`, `thumbnail`, `netvlad`, `onnx:`, `auto`, with any `+pca=D`);
/// others belong to the spec before. Empty parts are dropped. Teachers joined by `&`
/// (`hog&onnx:m.onnx,size=64x32,l2`, read together by one student) stay one entry.
pub fn split_specs(list: &str) -> Vec<String> {
    let starts_spec = |p: &str| {
        let p = p.split('&').next().unwrap_or(p);
        let name = p.split([':', '+']).next().unwrap_or(p);
        matches!(name, "hog" | "thumbnail" | "netvlad" | "auto") || p.starts_with("onnx:")
    };
    let mut specs: Vec<String> = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match specs.last_mut() {
            Some(last) if !starts_spec(part) => {
                last.push(',');
                last.push_str(part);
            }
            _ => specs.push(part.to_string()),
        }
    }
    specs
}

/// The teacher named `spec` (see [`TEACHERS`]).
pub fn create(spec: &str) -> Result<Box<dyn Teacher>, TeacherError> {
    if let Some(split) = project::split(spec) {
        let (inner, d) = split?;
        return Ok(Box::new(project::Projected::new(create(inner)?, d)?));
    }
    match spec {
        "hog" => Ok(Box::new(hog::Hog::new()?)),
        "thumbnail" => Ok(Box::new(thumbnail::Thumbnail::default())),
        "netvlad" => Ok(Box::new(netvlad::NetVlad::open("")?)),
        other => {
            if let Some(rest) = other.strip_prefix("onnx:") {
                Ok(Box::new(onnx::OnnxTeacher::open(rest)?))
            } else if let Some(rest) = other.strip_prefix("netvlad:") {
                Ok(Box::new(netvlad::NetVlad::open(rest)?))
            } else {
                Err(TeacherError::Unknown(other.to_string(), TEACHERS))
            }
        }
    }
}

/// The teacher that a map bundle's teacher id names. The id is itself a spec for teachers
/// whose settings are options (netvlad); otherwise the teacher is found by its name and its
/// id must be the bundle's (a map built by differently-configured code is refused).
pub fn create_from_id(id: &str) -> Result<Box<dyn Teacher>, TeacherError> {
    if let Some(split) = project::split(id) {
        let (inner, d) = split?;
        return Ok(Box::new(project::Projected::new(
            create_from_id(inner)?,
            d,
        )?));
    }
    if let Ok(t) = create(id) {
        return Ok(t);
    }
    if id.starts_with("onnx:") {
        return Err(TeacherError::Spec(format!(
            "the map was built by teacher {id:?}, an ONNX model: its id names the file but \
             not where it is, so give the spec it was built with (--teacher onnx:<file>,…)"
        )));
    }
    let name = id.split(':').next().unwrap_or_default();
    let t = create(name)?;
    if t.id() != id {
        return Err(TeacherError::Spec(format!(
            "the map was built by teacher {id:?}; this gcnloc's {name} is {:?}: rebuild the map",
            t.id()
        )));
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::split_specs;

    #[test]
    fn a_spec_list_keeps_each_specs_own_options() {
        assert_eq!(
            split_specs("hog, onnx:m.onnx,size=64x32,l2,netvlad:k=16,size=256x128,hog+pca=256,"),
            [
                "hog",
                "onnx:m.onnx,size=64x32,l2",
                "netvlad:k=16,size=256x128",
                "hog+pca=256"
            ]
        );
        assert_eq!(split_specs("thumbnail"), ["thumbnail"]);
        assert_eq!(
            split_specs("hog,hog&onnx:m.onnx,size=64x32,l2,onnx:a.onnx,l2&hog"),
            ["hog", "hog&onnx:m.onnx,size=64x32,l2", "onnx:a.onnx,l2&hog"]
        );
        assert!(split_specs(" , ").is_empty());
    }
}
