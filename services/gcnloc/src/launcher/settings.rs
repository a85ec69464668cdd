//! A live query's attribute images must be made as its map's were: before anything starts,
//! the settings the pipeline's filter entries give (their options, else the services'
//! defaults, which live in `gcnloc_shared::attributes`) are checked against the settings the
//! teacher's map bundle records, and a pipeline that would make them otherwise is refused
//! with both settings named.

use super::pipeline::Pipeline;
use super::RunError;
use gcnloc_shared::attributes::AttributeSettings;
use gcnloc_shared::map::MapBundle;
use gcnloc_shared::messages::Attribute;

/// The value of option `name` in `args` (`--name value` or `--name=value`), the last one
/// given.
fn option<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    let mut found = None;
    for (i, a) in args.iter().enumerate() {
        if a == name {
            found = args.get(i + 1).map(String::as_str);
        } else if let Some(v) = a.strip_prefix(name).and_then(|r| r.strip_prefix('=')) {
            found = Some(v);
        }
    }
    found
}

/// Sets `field` from option `name` when it is given and parses (the service itself has
/// already accepted its arguments, [`super::check_service_args`]).
fn set<T: std::str::FromStr>(field: &mut T, args: &[String], name: &str) {
    if let Some(v) = option(args, name).and_then(|v| v.parse().ok()) {
        *field = v;
    }
}

/// What the pipeline's filters make: the attributes and their settings.
fn live_settings(pipeline: &Pipeline) -> (AttributeSettings, Vec<Attribute>) {
    let mut live = AttributeSettings::default();
    let mut made = vec![Attribute::Rgb];
    for s in &pipeline.services {
        let args = &s.args;
        match s.kind.name {
            "canny" => {
                made.push(Attribute::Canny);
                set(&mut live.canny.low, args, "--low");
                set(&mut live.canny.high, args, "--high");
                set(&mut live.canny.aperture, args, "--aperture");
                live.canny.l2_gradient |= args.iter().any(|a| a == "--l2-gradient");
            }
            "segment" => {
                made.push(Attribute::Segment);
                set(&mut live.segment_size, args, "--size");
            }
            // Stereo depth is another method altogether; its settings are not a bundle's.
            "depth" if !args.iter().any(|a| a == "--stereo") => {
                made.push(Attribute::Depth);
                set(&mut live.depth.low, args, "--low-percentile");
                set(&mut live.depth.high, args, "--high-percentile");
            }
            _ => {}
        }
    }
    (live, made)
}

/// Refuses a pipeline whose filters make an attribute the teacher ranks otherwise than the
/// teacher's map (`--map`) was made. A map that cannot be read is left to the teacher
/// service, which says why.
pub(super) fn check_attribute_settings(pipeline: &Pipeline) -> Result<(), RunError> {
    let Some(teacher) = pipeline.services.iter().find(|s| s.kind.name == "teacher") else {
        return Ok(());
    };
    let Some(map) = option(&teacher.args, "--map") else {
        return Ok(());
    };
    let path = pipeline.workdir.join(map);
    let Ok(bundle) = MapBundle::read(&path) else {
        return Ok(());
    };
    let (live, made) = live_settings(pipeline);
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

#[cfg(test)]
mod tests {
    use super::option;

    #[test]
    fn options_are_read_in_both_forms_the_last_one_counting() {
        let args: Vec<String> = ["--low", "50", "--size=256x128", "--low", "60"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(option(&args, "--low"), Some("60"));
        assert_eq!(option(&args, "--size"), Some("256x128"));
        assert_eq!(option(&args, "--high"), None);
        // A prefix of another option is not that option.
        assert_eq!(option(&args, "--si"), None);
    }
}
