//! A live query's attribute images must be made as its map's were: before anything starts,
//! the settings the pipeline's filters declare (`--ports`: what their own argument parsers
//! took, defaults included) are checked against the settings the teacher's map bundle
//! records, and a pipeline that would make them otherwise is refused with both settings
//! named.

use super::pipeline::Pipeline;
use super::plan::Plan;
use super::RunError;
use gcnloc_shared::attributes::AttributeSettings;
use gcnloc_shared::dataflow::Makes;
use gcnloc_shared::map::MapBundle;
use gcnloc_shared::messages::Attribute;

/// What the pipeline's filters make: the attributes and their settings, as each declared
/// them (`--ports`: the settings its own argument parser took).
fn live_settings(plan: &Plan) -> (AttributeSettings, Vec<Attribute>) {
    let mut live = AttributeSettings::default();
    let mut made = vec![Attribute::Rgb];
    for n in &plan.nodes {
        match &n.ports.makes {
            Some(Makes::Canny(params)) => {
                made.push(Attribute::Canny);
                live.canny = *params;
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
/// teacher's map was made. A map that cannot be read is left to the teacher service, which
/// says why.
pub(super) fn check_attribute_settings(pipeline: &Pipeline, plan: &Plan) -> Result<(), RunError> {
    let Some(map) = plan.nodes.iter().find_map(|n| n.ports.map.as_ref()) else {
        return Ok(());
    };
    let path = pipeline.workdir.join(map);
    let Ok(bundle) = MapBundle::read(&path) else {
        return Ok(());
    };
    let (live, made) = live_settings(plan);
    let ranked: Vec<Attribute> = made
        .into_iter()
        .filter(|a| bundle.attribute(*a).is_ok())
        .collect();
    bundle
        .attribute_settings
        .check_query(
            &live,
            &ranked,
            &format!(
                "pipeline file {} (map {})",
                pipeline.path.display(),
                path.display()
            ),
        )
        .map_err(RunError::Settings)
}
