//! A live query's attribute images must be made as its map's were: before anything starts,
//! the settings the pipeline's filters declare (`--ports`: what their own argument parsers
//! took, defaults included) are checked against the settings of the teacher's map bundle
//! (which the teacher declares from the bundle it read), and a pipeline that would make them
//! otherwise is refused with both settings named.

use super::pipeline::Pipeline;
use super::plan::Plan;
use crate::error::RunError;
use gcnloc_contract::attributes::{AttributeSettings, AttributeSize};
use gcnloc_contract::dataflow::Makes;
use gcnloc_contract::messages::Attribute;
use gcnloc_contract::topics::Topic;

/// What each of the pipeline's filters makes: the attribute, its entry and its settings, as
/// the entry declared them (`--ports`: the settings its own argument parser took).
fn live_settings(plan: &Plan) -> (Vec<(Attribute, usize, AttributeSettings)>, Vec<usize>) {
    let (mut made, mut unsized_segment) = (Vec::new(), Vec::new());
    for (i, n) in plan.nodes.iter().enumerate() {
        let mut live = AttributeSettings::default();
        let attribute = match &n.ports.makes {
            Some(Makes::Canny(params, size)) => {
                (live.canny, live.attribute_size) = (*params, *size);
                Attribute::Canny
            }
            Some(Makes::Segment(work, size)) => {
                live.attribute_size = *size;
                match work {
                    Some(w) => live.segment_size = w.clone(),
                    None => unsized_segment.push(i),
                }
                Attribute::Segment
            }
            Some(Makes::Depth(pct, size)) => {
                (live.depth, live.attribute_size) = (*pct, *size);
                Attribute::Depth
            }
            None => continue,
        };
        made.push((attribute, i, live));
    }
    (made, unsized_segment)
}

/// Refuses a pipeline whose filters make an attribute the teacher ranks otherwise than the
/// teacher's map was made (the settings the teacher declared from its bundle). A filter entry
/// that was not told the size it makes its images at follows the map, as does a segment
/// entry not told its working size: the returned entries (by plan node) and arguments are
/// what the launcher passes them (`--attribute-size`, `--size`), so that the attribute images
/// of a camera frame of any size are made as the map's.
pub(super) fn check_attribute_settings(
    pipeline: &Pipeline,
    plan: &Plan,
) -> Result<Vec<(usize, [String; 2])>, RunError> {
    let Some((teacher, map_settings)) = plan
        .nodes
        .iter()
        .find_map(|n| n.ports.map_settings.as_ref().map(|m| (n, m)))
    else {
        return Ok(Vec::new());
    };
    let map = teacher.ports.map.as_ref().map_or(String::new(), |m| {
        format!(" (map {})", pipeline.workdir.join(m).display())
    });
    let mut follow = Vec::new();
    let (made, unsized_segment) = live_settings(plan);
    for (attribute, node, mut live) in made {
        if let (AttributeSize::At(..), AttributeSize::Frame) =
            (map_settings.attribute_size, live.attribute_size)
        {
            live.attribute_size = map_settings.attribute_size;
            let size = map_settings.attribute_size.to_string();
            follow.push((node, ["--attribute-size".to_string(), size]));
        }
        if unsized_segment.contains(&node) {
            live.segment_size = map_settings.segment_size.clone();
            follow.push((node, ["--size".to_string(), live.segment_size.clone()]));
        }
        // The attributes the teacher ranks: those whose images it reads.
        if teacher.ports.input(Topic::frame(attribute)).is_none() {
            continue;
        }
        map_settings
            .check_query(
                &live,
                &[attribute],
                &format!("pipeline file {}{map}", pipeline.path.display()),
            )
            .map_err(RunError::Settings)?;
    }
    Ok(follow)
}
