//! The limits every process that opens a topic must agree on, and the event ids of its
//! wake-ups: part of the contract (a stranger's process opening a gcnloc topic with other
//! limits is refused by iceoryx2), set on iceoryx2's builders by the transport.

/// The limits of one topic's iceoryx2 service. Every process that opens the topic must agree
/// on them, so they are constants here and nowhere else.
#[derive(Debug, Clone, Copy)]
pub struct TopicLimits {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub subscriber_buffer: usize,
    pub subscriber_max_borrowed: usize,
    pub history: usize,
    pub safe_overflow: bool,
}

/// Limits of the image topics (`frame/*`).
pub const FRAME_LIMITS: TopicLimits = TopicLimits {
    // Scaled-out instances of one filter all publish the same topic, and a restarted process
    // can open its port before the dead one's is cleaned up.
    max_publishers: 8,
    // Readers of frame/rgb: canny, depth, segment (several instances), teacher, the
    // launcher's monitor, and a user's tool.
    max_subscribers: 8,
    max_nodes: 32,
    // A reader two frames behind is either holding the source back (offline replay) or
    // losing frames (live): a deeper queue would only add latency.
    subscriber_buffer: 2,
    // The frame being processed plus one drained from the buffer, so the queue can be counted.
    subscriber_max_borrowed: 2,
    // A late or restarted reader starts with the next frame: old frames are stale, and a
    // replay of them would hide the frames it really lost.
    history: 0,
    // Overflow is decided per publisher (block for an offline replay, discard and count for a
    // live camera), which iceoryx2 allows only with safe overflow off.
    safe_overflow: false,
};

/// Limits of the `stats` topic.
pub const STATS_LIMITS: TopicLimits = TopicLimits {
    // One publisher per service process.
    max_publishers: 64,
    // The launcher, a bridge out or two (how their host's source ended) and a monitoring
    // tool or two.
    max_subscribers: 8,
    max_nodes: 72,
    // The launcher polls ten times a second; 64 services report once a second.
    subscriber_buffer: 64,
    subscriber_max_borrowed: 4,
    history: 0,
    // Statistics must never block a service: when a reader falls behind, the oldest go.
    safe_overflow: true,
};

/// Event id of "a frame is being written" (sent at loan, in the transport's hybrid wake).
pub const EVENT_ANNOUNCE: usize = 1;
/// Event id of "a frame was sent".
pub const EVENT_SENT: usize = 2;
