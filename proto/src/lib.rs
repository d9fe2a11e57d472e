//! The `mate.v1` protobuf contract of the MATE mesh, compiled at build time with protox and
//! prost-build (no system `protoc`), plus the FileDescriptorSet the recorder embeds in MCAP files
//! and the conversions from wire messages to validated domain values ([`domain`]) and the
//! model-facing 46-D state / 78-D action views ([`layout`]).
//!
//! Wire types stay at the edge: services decode a message with `mate-codec`, then convert it with
//! `TryFrom` into a domain value, where a missing or non-finite field is an error, not a default.

pub mod domain;
pub mod layout;

/// Generated `mate.v1` messages. Field documentation (units, frames) is in `proto/mate/v1/*.proto`.
#[allow(missing_docs, clippy::all)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/mate.v1.rs"));
}

/// The serialized `google.protobuf.FileDescriptorSet` of every `mate.v1` file (with imports),
/// embedded in MCAP files as the schema of every protobuf channel.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/mate_v1_descriptor.bin"));

/// The default control period (ns): 50 Hz. The one literal of the tick period in the workspace:
/// at run time the period is the authority's (`Tick.period_nanos`, `EpisodeStarted.period_nanos`);
/// this is only the default an authority starts with and what offline tools assume when a
/// recording does not say.
pub const DEFAULT_PERIOD_NANOS: u64 = 20_000_000;
/// [`DEFAULT_PERIOD_NANOS`] in seconds.
pub const DEFAULT_PERIOD_SECS: f64 = DEFAULT_PERIOD_NANOS as f64 / 1e9;
/// Ticks per second at [`DEFAULT_PERIOD_NANOS`].
pub const DEFAULT_TICK_HZ: f64 = 1e9 / DEFAULT_PERIOD_NANOS as f64;

/// Ticks in `secs` seconds at `period_secs` per tick, rounded to the nearest tick.
pub fn ticks_in(secs: f64, period_secs: f64) -> u64 {
    (secs / period_secs).round().max(0.0) as u64
}

/// Number of body joints of a G1-class humanoid (Unitree SDK order).
pub const BODY_JOINTS: usize = 29;
/// Number of hand joints (two 7-joint Dex3-style hands, left then right).
pub const HAND_JOINTS: usize = 14;
