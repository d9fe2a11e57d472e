//! The one codec of the mesh: the only crate that calls prost.
//!
//! Every payload on a data or control key is a `mate.v1` protobuf message, tagged with the Zenoh
//! encoding `application/protobuf;<schema>` where `<schema>` is the message's fully qualified name
//! (`mate.v1.RobotState`). The recorder reads that tag to write MCAP schemas; receivers check it
//! before decoding, so a payload of the wrong type is refused by name rather than mis-decoded.

use prost::{Message, Name};
use zenoh::bytes::Encoding;

pub use mate_proto::v1;

/// Why a payload does not decode.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    /// The payload is tagged with another encoding or schema than the one expected.
    #[error("expected schema {expected}, got encoding `{got}`")]
    WrongSchema {
        /// Expected fully qualified message name.
        expected: String,
        /// The encoding the payload carried.
        got: String,
    },
    /// The bytes are not a valid protobuf message of the expected type.
    #[error("payload is not a valid {schema}")]
    Malformed {
        /// Expected fully qualified message name.
        schema: String,
        /// The decoder's complaint.
        #[source]
        source: prost::DecodeError,
    },
}

/// A message of the wire contract.
pub trait Wire: Message + Name + Default {}
impl<M: Message + Name + Default> Wire for M {}

/// Prefix of every mesh payload's encoding.
pub const PROTOBUF_ENCODING: &str = "application/protobuf";

/// The Zenoh encoding of message type `M`: `application/protobuf;mate.v1.M`.
pub fn encoding_of<M: Name>() -> Encoding {
    Encoding::APPLICATION_PROTOBUF.with_schema(M::full_name())
}

/// The schema name a payload's encoding carries, if it is a protobuf encoding.
pub fn schema_of(encoding: &Encoding) -> Option<String> {
    let text = encoding.to_string();
    let (kind, schema) = text.split_once(';')?;
    (kind == PROTOBUF_ENCODING && !schema.is_empty()).then(|| schema.to_owned())
}

/// Encodes a message; pair it with [`encoding_of`] when putting.
pub fn encode<M: Wire>(message: &M) -> Vec<u8> {
    message.encode_to_vec()
}

/// Decodes a payload tagged with `encoding` as `M`, refusing any other schema.
pub fn decode<M: Wire>(payload: &[u8], encoding: &Encoding) -> Result<M, CodecError> {
    let expected = M::full_name();
    match schema_of(encoding) {
        Some(schema) if schema == expected => decode_untagged(payload),
        _ => Err(CodecError::WrongSchema {
            expected,
            got: encoding.to_string(),
        }),
    }
}

/// Decodes bytes as `M` without an encoding tag (MCAP files, query payloads already routed by key).
pub fn decode_untagged<M: Wire>(payload: &[u8]) -> Result<M, CodecError> {
    M::decode(payload).map_err(|source| CodecError::Malformed {
        schema: M::full_name(),
        source,
    })
}

/// The leading `tick` field (tag 1) shared by `Tick` (as `seq`), `RobotState`, `WorldState`,
/// `Event` and `CameraFrame`.
#[derive(Clone, PartialEq, prost::Message)]
struct TickHeader {
    #[prost(uint64, tag = "1")]
    tick: u64,
}

/// `Command.target_tick` (tag 4).
#[derive(Clone, PartialEq, prost::Message)]
struct CommandHeader {
    #[prost(uint64, tag = "4")]
    target_tick: u64,
}

/// The tick a payload of schema `schema` belongs to, for time-stamping recordings: the tick of
/// states, events and frames; for a command, the tick it was computed from (its target minus
/// one), so that a recorded state and the command answering it share one log time.
pub fn tick_of(schema: &str, payload: &[u8]) -> Option<u64> {
    match schema {
        "mate.v1.Tick"
        | "mate.v1.RobotState"
        | "mate.v1.WorldState"
        | "mate.v1.Event"
        | "mate.v1.CameraFrame" => TickHeader::decode(payload).ok().map(|h| h.tick),
        "mate.v1.Command" => CommandHeader::decode(payload)
            .ok()
            .map(|h| h.target_tick.saturating_sub(1)),
        _ => None,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    #[test]
    fn tick_of_reads_the_shared_header() {
        let state = v1::RobotState {
            tick: 42,
            robot_index: 1,
            ..Default::default()
        };
        assert_eq!(tick_of("mate.v1.RobotState", &encode(&state)), Some(42));
        let cmd = v1::Command {
            target_tick: 10,
            ..Default::default()
        };
        assert_eq!(tick_of("mate.v1.Command", &encode(&cmd)), Some(9));
        let closed = v1::EpisodeClosed {
            episode_id: "e".into(),
            ..Default::default()
        };
        assert_eq!(tick_of("mate.v1.EpisodeClosed", &encode(&closed)), None);
    }

    use super::*;

    #[test]
    fn round_trip_carries_schema_name() {
        let tick = v1::Tick {
            seq: 7,
            episode_id: "e".into(),
            ..Default::default()
        };
        let enc = encoding_of::<v1::Tick>();
        assert_eq!(schema_of(&enc).as_deref(), Some("mate.v1.Tick"));
        let back: v1::Tick = decode(&encode(&tick), &enc).unwrap();
        assert_eq!(back, tick);
    }

    #[test]
    fn wrong_schema_is_refused_by_name() {
        let bytes = encode(&v1::Tick::default());
        let err = decode::<v1::Command>(&bytes, &encoding_of::<v1::Tick>()).unwrap_err();
        assert!(matches!(err, CodecError::WrongSchema { .. }), "{err}");
        let err = decode::<v1::Command>(&bytes, &Encoding::TEXT_PLAIN).unwrap_err();
        assert!(matches!(err, CodecError::WrongSchema { .. }));
    }

    #[test]
    fn garbage_is_malformed_not_a_panic() {
        let garbage = [0xff_u8, 0xff, 0xff, 0xff, 0x0f, 0x01];
        let err = decode::<v1::Command>(&garbage, &encoding_of::<v1::Command>()).unwrap_err();
        assert!(matches!(err, CodecError::Malformed { .. }), "{err}");
    }
}
