//! A live query's attribute images must be made as its map's were: before anything starts,
//! the settings the pipeline's filters declare (`--ports`: what their own argument parsers
//! took, defaults included) are checked against the settings of the teacher's map bundle
//! (which the teacher declares from the bundle it read), and a pipeline that would make them
//! otherwise is refused with both settings named.

use super::pipeline::Pipeline;
use super::plan::Plan;
use super::RunError;
use gcnloc_shared::attributes::{AttributeSettings, CannySize};
use gcnloc_shared::dataflow::Makes;
use gcnloc_shared::messages::Attribute;
use gcnloc_shared::topics::Topic;

/// What the pipeline's filters make: the attributes and their settings, as each declared
/// them (`--ports`: the settings its own argument parser took).
fn live_settings(plan: &Plan) -> (AttributeSettings, Vec<Attribute>) {
    let mut live = AttributeSettings::default();
    let mut made = vec![Attribute::Rgb];
    for n in &plan.nodes {
        match &n.ports.makes {
            Some(Makes::Canny(params, size)) => {
                made.push(Attribute::Canny);
                live.canny = *params;
                live.canny_size = *size;
            }
            Some(Makes::Segment(size)) => {
                made.push(Attribute::Segment);
                live.segment_size = size.clone();
            }
            Some(Makes::Depth(pct)) => {
                made.push(Attribute::Depth);
                live.depth = *pct;
            }
            None => {}
        }
    }
    (live, made)
}

/// Refuses a pipeline whose filters make an attribute the teacher ranks otherwise than the
/// teacher's map was made (the settings the teacher declared from its bundle). A canny entry
/// that was not told a size follows the map: the returned size is what the launcher passes it
/// (`--size`), so that Canny images of a camera frame of any size are made at the map's.
pub(super) fn check_attribute_settings(
    pipeline: &Pipeline,
    plan: &Plan,
) -> Result<Option<CannySize>, RunError> {
    let Some((teacher, map_settings)) = plan
        .nodes
        .iter()
        .find_map(|n| n.ports.map_settings.as_ref().map(|m| (n, m)))
    else {
        return Ok(None);
    };
    let (mut live, made) = live_settings(plan);
    let follow = match (map_settings.canny_size, live.canny_size) {
        (CannySize::At(w, h), CannySize::Frame) if made.contains(&Attribute::Canny) => {
            live.canny_size = CannySize::At(w, h);
            Some(CannySize::At(w, h))
        }
        _ => None,
    };
    // The attributes the teacher ranks: those whose images it reads.
    let ranked: Vec<Attribute> = made
        .into_iter()
        .filter(|&a| teacher.ports.input(Topic::frame(a)).is_some())
        .collect();
    let map = teacher.ports.map.as_ref().map_or(String::new(), |m| {
        format!(" (map {})", pipeline.workdir.join(m).display())
    });
    map_settings
        .check_query(
            &live,
            &ranked,
            &format!("pipeline file {}{map}", pipeline.path.display()),
        )
        .map_err(RunError::Settings)?;
    Ok(follow)
}
