//! docs/protocol.md against `gcnloc protocol --json`, which is generated from the types the
//! services use: a stranger who writes a client from the page gets the layouts, sizes, type
//! names and limits the code has.

use gcnloc_tests::*;
use serde_json::Value;

fn doc() -> String {
    std::fs::read_to_string(repo().join("docs/protocol.md")).unwrap()
}

/// The text of the section whose heading contains `heading`, to the next heading.
fn section<'a>(doc: &'a str, heading: &str) -> &'a str {
    let start = doc
        .find(heading)
        .unwrap_or_else(|| panic!("no section {heading:?}"));
    let rest = &doc[start + heading.len()..];
    &rest[..rest.find("\n## ").unwrap_or(rest.len())]
}

/// The field names of a section's first table, in order (`a`, `b` in one row are two).
fn table_fields(section: &str) -> Vec<String> {
    section
        .lines()
        .skip_while(|l| !l.starts_with("| field |"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .flat_map(|l| {
            let first = l.split('|').nth(1).unwrap_or("");
            first
                .split(',')
                .map(|f| f.trim().trim_matches('`').to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

fn names(layout: &Value) -> Vec<String> {
    layout["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap().to_string())
        .collect()
}

fn limits_line(l: &Value) -> String {
    format!(
        "{} publishers, {} subscribers, {} nodes, subscriber buffer {}, {} borrowed samples per reader, history {}",
        l["max_publishers"],
        l["max_subscribers"],
        l["max_nodes"],
        l["subscriber_max_buffer_size"],
        l["subscriber_max_borrowed_samples"],
        l["history_size"]
    )
}

#[test]
fn the_protocol_page_says_what_the_code_does() {
    let out = gcnloc(&["protocol", "--json"]);
    let p: Value = serde_json::from_slice(&out.stdout).unwrap();
    let doc = doc();
    // Flatten the line breaks of the page's paragraphs for phrase checks.
    let flat = doc.split_whitespace().collect::<Vec<_>>().join(" ");

    let header = &p["frame_header"];
    let frames = section(&doc, "## Image and vector topics: header `FrameHeader`");
    assert!(
        doc.contains(&format!("header `FrameHeader` ({} bytes", header["size"])),
        "the FrameHeader size"
    );
    assert_eq!(table_fields(frames), names(header), "FrameHeader fields");

    let stats = &p["stats_message"];
    assert!(doc.contains(&format!("payload `StatsMessage` ({} bytes", stats["size"])));
    let stats_section = section(&doc, "## `stats`");
    assert_eq!(
        table_fields(stats_section),
        names(stats),
        "StatsMessage fields"
    );

    assert!(
        flat.contains(&format!("Payload, {} bytes", p["localization"]["size"])),
        "the localization size"
    );
    let pose = &p["pose"];
    assert!(
        flat.contains(&format!("Payload, {} bytes, little endian", pose["size"])),
        "the pose size"
    );
    assert_eq!(
        table_fields(section(&doc, "## `pose`")),
        names(pose),
        "pose fields"
    );
    assert!(
        doc.contains(&format!(
            "| {}.. | N × F f32 node features",
            p["graph_prefix"]["size"]
        )),
        "the graph prefix size"
    );

    // Type names, prefix, limits.
    for name in [&header["type_name"], &stats["type_name"]] {
        assert!(doc.contains(name.as_str().unwrap()), "{name}");
    }
    let prefix = p["file_prefix"].as_str().unwrap();
    assert_eq!(prefix, "gcnloc_<namespace>_");
    assert!(doc.contains(prefix));
    let topics = p["topics"].as_array().unwrap();
    let rgb = topics.iter().find(|t| t["topic"] == "frame/rgb").unwrap();
    let stats_topic = topics.iter().find(|t| t["topic"] == "stats").unwrap();
    assert!(
        flat.contains(&format!(
            "Limits (`FRAME_LIMITS`): {}",
            limits_line(&rgb["limits"])
        )),
        "frame limits: {}",
        limits_line(&rgb["limits"])
    );
    assert!(
        flat.contains(&format!(
            "Limits (`STATS_LIMITS`): {}",
            limits_line(&stats_topic["limits"])
        )),
        "stats limits: {}",
        limits_line(&stats_topic["limits"])
    );
    let e = &rgb["event"];
    let events = format!(
        "event ids up to {}, {} notifiers, {} listeners, {} nodes",
        e["event_id_max_value"], e["max_notifiers"], e["max_listeners"], e["max_nodes"]
    );
    assert!(flat.contains(&events), "event limits: {events}");
    // Every topic the code has is on the page.
    for t in topics {
        let name = t["topic"].as_str().unwrap();
        assert!(
            doc.contains(&format!("`{name}`"))
                || name.starts_with("rank/")
                || name.starts_with("images/"),
            "{name}"
        );
    }
}

/// The copies the Python client keeps of the code's protocol stay the code's: the package's
/// `protocol.json` (what `check_protocol` compares its layouts with when no binary is at
/// hand) is `gcnloc protocol --json`, and the decoders' test input
/// `clients/python/tests/data/samples.json` is `gcnloc protocol --samples`. Refresh both with
/// `gcnloc protocol --json > clients/python/gcnloc_client/protocol.json` and
/// `gcnloc protocol --samples > clients/python/tests/data/samples.json`.
#[test]
fn the_python_clients_copies_of_the_protocol_are_the_codes() {
    for (flag, copy) in [
        ("--json", "clients/python/gcnloc_client/protocol.json"),
        ("--samples", "clients/python/tests/data/samples.json"),
    ] {
        let out = std::process::Command::new(bin("gcnloc"))
            .args(["protocol", flag])
            .output()
            .unwrap();
        assert!(out.status.success(), "gcnloc protocol {flag}");
        let code: Value = serde_json::from_slice(&out.stdout).unwrap();
        let kept: Value =
            serde_json::from_str(&std::fs::read_to_string(repo().join(copy)).unwrap()).unwrap();
        assert!(
            code == kept,
            "{copy} is not what `gcnloc protocol {flag}` prints now: refresh it"
        );
    }
}

/// `gcnloc protocol --samples | head`: the reader stopped reading, and gcnloc ends quietly
/// with 0, as `cat` would, not with a panic's backtrace (issue 41) — every command that
/// prints, whichever crate prints. The reader here has closed its end before gcnloc writes,
/// so every write meets the closed pipe.
#[test]
fn output_into_a_reader_that_stopped_ends_quietly() {
    use std::os::fd::FromRawFd as _;
    let data = repo().join("data/nordland/summer");
    let summer = format!("nordland:{}", data.display());
    let cache = std::env::temp_dir().join(format!("gcnloc-quiet-cache-{}", std::process::id()));
    std::fs::create_dir_all(&cache).unwrap();
    let commands: Vec<Vec<String>> = [
        vec!["protocol", "--samples"],
        vec!["protocol", "--json"],
        vec!["protocol"],
        vec!["dataset", "info", &summer],
        vec!["dataset", "folds", &summer, "--folds", "4"],
        vec!["cache", "info", "--cache", cache.to_str().unwrap()],
        vec!["eval", "--help"],
    ]
    .into_iter()
    .map(|c| c.into_iter().map(str::to_string).collect())
    .collect();
    for args in &commands {
        let mut fds = [0 as libc::c_int; 2];
        // SAFETY: pipe(2) into a two-int array; the read end closed, the write end owned by
        // the Stdio made of it (and closed with it).
        let stdout = unsafe {
            assert_eq!(libc::pipe(fds.as_mut_ptr()), 0);
            libc::close(fds[0]);
            std::process::Stdio::from_raw_fd(fds[1])
        };
        let out = std::process::Command::new(bin("gcnloc"))
            .args(args)
            .stdout(stdout)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&cache);
}
