//! The messages of the server's WebSocket stream (`/api/robots/{id}/stream`), which the
//! dashboard reads.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::event::Event;
use crate::health::HealthReport;
use crate::state::Sample;

/// One message: `{"type": "state" | "health" | "event", "data": ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", content = "data", rename_all = "snake_case")]
pub enum StreamMessage {
    /// The latest state, decimated to the stream's rate.
    State(Box<Sample>),
    /// The latest health report.
    Health(HealthReport),
    /// An event of the robot's bridge or of the server, as it happens.
    Event(Event),
}

/// Which message of [`StreamMessage`] a payload is: its `type`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StreamKind {
    /// [`StreamMessage::State`].
    State,
    /// [`StreamMessage::Health`].
    Health,
    /// [`StreamMessage::Event`].
    Event,
}

impl StreamKind {
    /// The `type` of the message.
    pub fn as_str(self) -> &'static str {
        match self {
            StreamKind::State => "state",
            StreamKind::Health => "health",
            StreamKind::Event => "event",
        }
    }
}

impl StreamMessage {
    /// The message of `kind` around `data`, its payload's JSON as the bridge or the server
    /// already encoded it: the text [`StreamMessage`]'s own serialization gives, without
    /// decoding and encoding the payload again (the server forwards the bridge's state and
    /// health as they arrive, at the stream's rate, to every client). `data` must be one JSON
    /// value of that kind's payload.
    pub fn wrap(kind: StreamKind, data: &str) -> String {
        format!("{{\"type\":\"{}\",\"data\":{data}}}", kind.as_str())
    }

    /// The kind of this message.
    pub fn kind(&self) -> StreamKind {
        match self {
            StreamMessage::State(_) => StreamKind::State,
            StreamMessage::Health(_) => StreamKind::Health,
            StreamMessage::Event(_) => StreamKind::Event,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `wrap` writes around a payload's own JSON is what serde writes for the whole
    /// message: the oracle is the tagged enum's derived encoding, not `wrap`.
    #[test]
    fn a_wrapped_payload_is_the_messages_own_encoding() {
        let event = Event::CycleFinished {
            cycle: 3,
            duration: 13.7,
        };
        let messages = [
            StreamMessage::State(Box::default()),
            StreamMessage::Health(HealthReport::default()),
            StreamMessage::Event(event),
        ];
        for m in messages {
            let data = match &m {
                StreamMessage::State(s) => serde_json::to_string(s),
                StreamMessage::Health(h) => serde_json::to_string(h),
                StreamMessage::Event(e) => serde_json::to_string(e),
            }
            .unwrap();
            let wrapped = StreamMessage::wrap(m.kind(), &data);
            let expected = serde_json::to_value(&m).unwrap();
            assert_eq!(
                serde_json::from_str::<serde_json::Value>(&wrapped).unwrap(),
                expected,
                "{wrapped}"
            );
            assert_eq!(serde_json::from_str::<StreamMessage>(&wrapped).unwrap(), m);
            assert_eq!(
                serde_json::to_value(m.kind()).unwrap(),
                expected["type"],
                "the kind's name is the message's tag"
            );
        }
    }
}
