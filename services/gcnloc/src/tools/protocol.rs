//! `gcnloc protocol`: the message protocol, generated from the code (`--json` for every
//! field's offset, the limits and the event ids; this summary for people).

use gcnloc_contract::protocol::Protocol;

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
        &p.pose,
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

/// `gcnloc protocol --samples`: one message of every kind, as gcnloc's own code lays it out
/// in shared memory — the header's bytes (`FrameHeader::to_wire`, the `#[repr(C)]` layout on
/// a little-endian host), the payload's bytes (the graph and localization encoders, a
/// `StatsMessage` as it is), both in hex — beside the values they were made from. A client's
/// decoders are tested against them (clients/python/tests/test_decode.py reads a copy,
/// `clients/python/tests/data/samples.json`, which tests/protocol_samples.rs keeps equal to
/// this output).
pub fn samples() -> serde_json::Value {
    use gcnloc_contract::graph::{GraphKind, GraphMessage, Localization, SceneGraph};
    use gcnloc_contract::messages::{
        Attribute, FrameHeader, PixelFormat, ServiceState, StatsMessage, VectorKind,
    };
    use serde_json::json;

    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    let camera = FrameHeader {
        frame_id: 41,
        stamp_ns: 1_700_000_000_123_456_789,
        dataset_index: 7,
        latitude: 63.25,
        longitude: 10.5,
        odometry_m: 1234.5,
        class_id: 3,
        width: 4,
        height: 2,
        pixel_format: PixelFormat::Rgb8 as u32,
        attribute: Attribute::Rgb as u32,
        id_stride: 1,
        producer_id: 0,
        feature: 0,
        publisher_pid: 4242,
        flags: 0,
    };
    let header_json = |h: &FrameHeader| {
        json!({
            "frame_id": h.frame_id, "stamp_ns": h.stamp_ns, "dataset_index": h.dataset_index,
            "latitude": h.latitude, "longitude": h.longitude, "odometry_m": h.odometry_m,
            "class_id": h.class_id, "width": h.width, "height": h.height,
            "pixel_format": h.pixel_format, "attribute": h.attribute, "id_stride": h.id_stride,
            "producer_id": h.producer_id, "feature": h.feature,
            "publisher_pid": h.publisher_pid, "flags": h.flags,
        })
    };
    let sample = |topic: &str, h: &FrameHeader, payload: &[u8], value: serde_json::Value| {
        json!({
            "topic": topic, "header_hex": hex(&h.to_wire()), "header": header_json(h),
            "payload_hex": hex(payload), "value": value,
        })
    };
    let f32_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let mut out = Vec::new();

    let rgb: Vec<u8> = (0..24).map(|i| (i * 10) as u8).collect();
    out.push(sample("frame/rgb", &camera, &rgb, json!({ "pixels": rgb })));
    let canny = FrameHeader {
        width: 3,
        ..camera.derived(Attribute::Canny, PixelFormat::Gray8)
    };
    let edges = [0u8, 255, 0, 255, 255, 0];
    out.push(sample(
        "frame/canny",
        &canny,
        &edges,
        json!({ "pixels": edges }),
    ));
    let ids = FrameHeader {
        width: 3,
        height: 1,
        ..camera.derived(Attribute::Segment, PixelFormat::ClassId8)
    };
    out.push(sample(
        "frame/segment-ids",
        &ids,
        &[0, 8, 19],
        json!({ "pixels": [0, 8, 19] }),
    ));

    let map_id = 0x1abb_dc1b;
    let ranks = [1.0f32, 0.25, 0.5, 0.2, 1.0 / 3.0];
    let rank = FrameHeader {
        width: ranks.len() as u32,
        height: 1,
        producer_id: map_id,
        feature: VectorKind::ReciprocalRank as u32,
        ..camera.derived(Attribute::Rgb, PixelFormat::F32)
    };
    out.push(sample(
        "rank/rgb",
        &rank,
        &f32_bytes(&ranks),
        json!({ "values": ranks }),
    ));
    let near = [12.0f32, 0.0, 7.0, -1.0];
    let images = FrameHeader {
        width: near.len() as u32,
        id_stride: 2,
        feature: VectorKind::NearestImages as u32,
        ..rank.derived(Attribute::Canny, PixelFormat::F32)
    };
    out.push(sample(
        "images/canny",
        &images,
        &f32_bytes(&near),
        json!({ "positions": [12, 0, 7] }),
    ));

    let message = GraphMessage {
        kind: GraphKind::Mvil,
        first_frame_id: 32,
        last_frame_id: 41,
        joined_ns: 1_700_000_000_200_000_000,
        published_ns: 1_700_000_000_210_000_000,
        graph: SceneGraph {
            nodes: 3,
            dim: 2,
            features: vec![4.0, 9.0, 1.0, -1.0, 0.5, 2.0],
            edges: vec![(0, 1), (1, 2)],
            label: Some(3),
        },
    };
    let mut payload = Vec::new();
    message.write(&mut payload);
    let graph = FrameHeader {
        producer_id: map_id,
        feature: VectorKind::NearestImages as u32,
        flags: 1,
        ..FrameHeader::bytes(41, camera.stamp_ns, payload.len())
    };
    let graph = FrameHeader {
        class_id: 3,
        publisher_pid: 4343,
        ..graph
    };
    out.push(sample(
        "graph",
        &graph,
        &payload,
        json!({
            "kind": message.kind.code(), "first_frame_id": message.first_frame_id,
            "last_frame_id": message.last_frame_id, "joined_ns": message.joined_ns,
            "published_ns": message.published_ns, "nodes": 3, "values_per_node": 2,
            "features": message.graph.features, "edges": message.graph.edges,
        }),
    ));

    let answer = Localization {
        last_frame_id: 41,
        class: 3,
        probability: 0.75,
        top5: vec![(3, 0.75), (4, 0.125), (2, 0.0625)],
        stamps_ns: [
            camera.stamp_ns,
            message.joined_ns,
            message.published_ns,
            1_700_000_000_211_000_000,
            1_700_000_000_215_000_000,
        ],
        unknown: true,
    };
    answer.write(&mut payload);
    let localization = FrameHeader {
        producer_id: 0x5611_9388,
        ..graph
    }
    .with_bytes(payload.len());
    out.push(sample(
        "localization",
        &localization,
        &payload,
        json!({
            "last_frame_id": answer.last_frame_id, "class": answer.class,
            "probability": answer.probability, "top": answer.top5,
            "stamps_ns": answer.stamps_ns, "unknown": answer.unknown,
        }),
    ));

    let pose = gcnloc_contract::pose::Pose {
        last_frame_id: 41,
        class: 3,
        probability: 0.75,
        unknown: true,
        estimate: gcnloc_contract::pose::PoseEstimate {
            positioned: true,
            x_m: 125.5,
            y_m: -40.25,
            heading_rad: 0.5,
            covariance: [12.0, 1.5, 0.0, 1.5, 3.0, 0.0, 0.0, 0.0, 0.0125],
            latitude: 63.251,
            longitude: f64::NAN,
            route_m: 131.0,
        },
        stamp_ns: camera.stamp_ns,
    };
    pose.write(&mut payload);
    // The localization's header: the same ids and the student's id.
    let pose_header = localization.with_bytes(payload.len());
    let e = &pose.estimate;
    out.push(sample(
        "pose",
        &pose_header,
        &payload,
        json!({
            "last_frame_id": pose.last_frame_id, "class": pose.class,
            "probability": pose.probability, "unknown": pose.unknown,
            "positioned": e.positioned, "x_m": e.x_m, "y_m": e.y_m,
            "heading_rad": e.heading_rad, "covariance": e.covariance,
            "latitude": e.latitude, "longitude": null, "route_m": e.route_m,
            "capture_ns": pose.stamp_ns,
        }),
    ));

    let mut stats = StatsMessage {
        instance: 1,
        pid: 4242,
        state: ServiceState::Ready as u32,
        published: 40,
        processed: 41,
        dropped: 1,
        skipped: 2,
        queue_depth: 3,
        window_p50_us: 812.5,
        window_p99_us: 2048.0,
        total_p50_us: 790.25,
        total_p99_us: 3000.0,
        window_rate_hz: 15.5,
        progress_done: 41,
        progress_total: 300,
        last_frame_id: 41,
        stamp_ns: 1_700_000_001_000_000_000,
        ..StatsMessage::default()
    };
    stats.set_service_name("teacher");
    // SAFETY: StatsMessage is `#[repr(C)]` with every padding byte a named field, so all its
    // bytes are initialised: these are the bytes a publisher writes into shared memory.
    let stats_bytes = unsafe {
        std::slice::from_raw_parts(
            (&stats as *const StatsMessage).cast::<u8>(),
            std::mem::size_of::<StatsMessage>(),
        )
    };
    out.push(json!({
        "topic": "stats", "header_hex": "", "header": null, "payload_hex": hex(stats_bytes),
        "value": {
            "service": "teacher", "instance": 1, "pid": 4242, "state": 1, "published": 40,
            "processed": 41, "dropped": 1, "skipped": 2, "queue_depth": 3,
            "window_p50_us": 812.5, "window_p99_us": 2048.0, "total_p50_us": 790.25,
            "total_p99_us": 3000.0, "window_rate_hz": 15.5, "progress_done": 41,
            "progress_total": 300, "last_frame_id": 41, "stamp_ns": 1_700_000_001_000_000_000u64,
        },
    }));
    json!({
        "what": "one message of each kind as gcnloc lays it out in shared memory (gcnloc protocol --samples); a header value null is NaN (unknown position)",
        "samples": out,
    })
}
