//! `gcnloc protocol`: the message protocol, generated from the code (`--json` for every
//! field's offset, the limits and the event ids; this summary for people).

use gcnloc_shared::protocol::Protocol;

/// The topics and the layouts' sizes.
pub fn summary(p: &Protocol) -> String {
    let mut out = format!(
        "services {}, files {}*, nodes {}\n",
        p.service_name, p.file_prefix, p.node_names
    );
    for l in [
        &p.frame_header,
        &p.stats_message,
        &p.graph_prefix,
        &p.localization,
    ] {
        out += &format!(
            "{:<40} {:>4} bytes, {} fields\n",
            l.type_name,
            l.size,
            l.fields.len()
        );
    }
    for t in &p.topics {
        out += &format!(
            "{:<20} payload {}{}, header {}\n",
            t.topic,
            t.payload_type,
            if t.payload_is_slice { " (slice)" } else { "" },
            t.user_header_type.as_deref().unwrap_or("none")
        );
    }
    out + "(gcnloc protocol --json for every field's offset, the limits and the event ids)\n"
}
