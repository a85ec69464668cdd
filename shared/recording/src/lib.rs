//! gcnloc's recordings (`gcnloc record`'s MCAP), both ways, for the tools that write, play
//! and show them (record, replay, view): each topic's channels and their JSON in Foxglove's
//! schemas ([`foxglove`]), images as `foxglove.RawImage` in protobuf ([`raw_image`]), and a
//! recording read as a stream: one chunk in memory at a time, not the file, so a recording of
//! any length is replayed, recovered or counted in bounded memory ([`messages`]). Everything
//! but images, and the images of recordings made before, is JSON.

pub mod foxglove;
pub mod raw_image;

use gcnloc_contract::messages::FrameHeader;
use gcnloc_contract::topics::Topic;
use std::borrow::Cow;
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

/// The messages of a recording in the order they were written, read as a stream. A file
/// whose recorder was killed has no summary and an unfinished last chunk: every message of
/// the chunks before it is read, then the iteration ends and [`Messages::damage`] says what
/// was wrong (the recorder finishes a chunk at least once a second). A file that is not MCAP,
/// or damaged before any message, yields one error.
pub struct Messages {
    reader: mcap::io::MessageReader<BufReader<std::fs::File>>,
    read: usize,
    damage: Option<String>,
}

/// [`Messages`] of `file`, or why it cannot be opened.
pub fn messages(file: &Path) -> Result<Messages, String> {
    let f = std::fs::File::open(file).map_err(|e| e.to_string())?;
    Ok(Messages {
        reader: mcap::io::MessageReader::new(BufReader::with_capacity(1 << 20, f)),
        read: 0,
        damage: None,
    })
}

impl Messages {
    /// What was wrong with the end of the file, once the iteration has ended there.
    pub fn damage(&self) -> Option<&str> {
        self.damage.as_deref()
    }
}

impl Iterator for Messages {
    type Item = Result<mcap::Message<'static>, String>;

    fn next(&mut self) -> Option<Self::Item> {
        // The reader yields nothing after its first error.
        match self.reader.next()? {
            Ok(m) => {
                self.read += 1;
                Some(Ok(m))
            }
            Err(e) if self.read > 0 => {
                self.damage = Some(format!(
                    "it ends after {} complete messages in a damaged or unfinished record: {e} \
                     (its recorder stopped before it finished the file: killed, or out of room)",
                    self.read
                ));
                None
            }
            Err(e) => Some(Err(unreadable(e))),
        }
    }
}

/// The pipeline topic of a recorded message, `None` for a channel that is not one.
pub fn topic(m: &mcap::Message<'_>) -> Option<Topic> {
    Topic::parse(&m.channel.topic)
}

/// A recorded message of `topic`, decoded: its header and payload bytes as a writer loans
/// them (an image's pixels borrowed from the message, not copied).
pub fn decode<'m>(
    topic: Topic,
    m: &'m mcap::Message<'_>,
) -> Result<(FrameHeader, Cow<'m, [u8]>), String> {
    match m.channel.message_encoding.as_str() {
        crate::raw_image::MESSAGE_ENCODING => {
            crate::raw_image::decode(&m.data).map(|(h, px)| (h, Cow::Borrowed(px)))
        }
        "json" => serde_json::from_slice(&m.data)
            .map_err(|e| e.to_string())
            .and_then(|v| crate::foxglove::decode(topic, &v))
            .map(|(h, px)| (h, Cow::Owned(px))),
        other => Err(format!(
            "message encoding {other:?} (gcnloc records protobuf and json)"
        )),
    }
    .map_err(|e| format!("a {} message: {e}", topic.name()))
}
