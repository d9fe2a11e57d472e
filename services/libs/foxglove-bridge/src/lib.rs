//! The MATE mesh as Foxglove sees it. [`view`] turns `mate.v1` samples into Foxglove's
//! well-known schemas (camera frames as `foxglove.CompressedImage` with their
//! `foxglove.CameraCalibration`, every robot link with its collision primitives in
//! `foxglove.SceneUpdate`, transforms, the scene's static boxes): the one conversion the recorder
//! writes into every episode file and the live bridge serves. With the `live` feature, [`live`]
//! is `mate foxglove`: a running session's keys served through Foxglove's WebSocket server
//! (`foxglove.sdk.v1`, formerly `foxglove.websocket.v1`) on the same channels, with the same
//! schemas, as a recording.

pub mod view;

#[cfg(feature = "live")]
pub mod live;

pub use view::{Derived, RobotGeometry, Source, View};
