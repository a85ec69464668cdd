//! Reading a recording (`gcnloc record`'s MCAP) as a stream: one chunk in memory at a time,
//! not the file, so a recording of any length is replayed, recovered or counted in bounded
//! memory. Images are `foxglove.RawImage` in protobuf ([`super::raw_image`]); everything
//! else, and the images of recordings made before, JSON ([`super::foxglove`]).

use gcnloc_shared::messages::FrameHeader;
use gcnloc_shared::topics::Topic;
use std::io::BufReader;
use std::path::Path;

/// What a chunk that cannot be read means to a user.
fn unreadable(e: mcap::McapError) -> String {
    match e {
        mcap::McapError::UnsupportedCompression(c) => format!(
            "its chunks are {c}-compressed, which this build does not read (gcnloc records \
             LZ4; zstd recordings of earlier versions are read with the gcnloc crate's \
             default `zstd` feature: cargo build --release -p gcnloc)"
        ),
        e => e.to_string(),
    }
}

/// Calls `each` with every message of `file` in the order they were written, and returns
/// what was wrong with the file's end, if anything: a file whose recorder was killed has no
/// summary and an unfinished last chunk, and every message of the chunks before it is read
/// (the recorder finishes a chunk at least once a second). A file that cannot be opened, is
/// not MCAP, or is damaged before any message is an error, as is the first error of `each`.
pub fn for_each(
    file: &Path,
    mut each: impl FnMut(mcap::Message<'static>) -> Result<(), String>,
) -> Result<Option<String>, String> {
    let f = std::fs::File::open(file).map_err(|e| e.to_string())?;
    let mut read = 0usize;
    for m in mcap::io::MessageReader::new(BufReader::with_capacity(1 << 20, f)) {
        match m {
            Ok(m) => {
                each(m)?;
                read += 1;
            }
            Err(e) if read > 0 => {
                return Ok(Some(format!(
                    "it ends after {read} complete messages in a damaged or unfinished record: \
                     {e} (a recorder that was killed)"
                )));
            }
            Err(e) => return Err(unreadable(e)),
        }
    }
    Ok(None)
}

/// A recorded message, decoded: its topic, header and payload bytes as a writer loans them.
pub type Decoded = (Topic, FrameHeader, Vec<u8>);

/// A recorded message of a pipeline topic, decoded. `None` for a channel that is not a
/// pipeline topic.
pub fn decode(m: &mcap::Message<'_>) -> Option<Result<Decoded, String>> {
    let topic = Topic::parse(&m.channel.topic)?;
    let bad = |e: String| format!("a {} message: {e}", topic.name());
    Some(
        match m.channel.message_encoding.as_str() {
            super::raw_image::MESSAGE_ENCODING => super::raw_image::decode(&m.data),
            "json" => serde_json::from_slice(&m.data)
                .map_err(|e| e.to_string())
                .and_then(|v| super::foxglove::decode(topic, &v)),
            other => Err(format!(
                "message encoding {other:?} (gcnloc records protobuf and json)"
            )),
        }
        .map(|(h, payload)| (topic, h, payload))
        .map_err(bad),
    )
}
