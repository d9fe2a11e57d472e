//! The episode as Foxglove sees it: derived channels in Foxglove's well-known schemas, so that a
//! recording opens as a 3-D scene with its cameras without configuration (layout:
//! `deploy/foxglove/mate-layout.json`).
//!
//! The conversion is `mate_foxglove_bridge::view`, the same one the live bridge (`mate
//! foxglove`) serves, so a recording and a running session have the same channels and schemas:
//! transforms and the static scene from world states, every robot link with its collision
//! primitives from robot states, `foxglove.CompressedImage` camera frames and their
//! `foxglove.CameraCalibration`. These views are derived at recording time; the `mate.v1`
//! channels stay the source of truth.

use crate::sample::Message;
use mate_foxglove_bridge::view::Source;
use mate_proto::v1;

pub use mate_foxglove_bridge::view::Derived;
#[cfg(test)]
pub(crate) use mate_foxglove_bridge::view::{image, scene, transforms};

/// The Foxglove view of one open episode file.
pub(crate) struct EpisodeView(mate_foxglove_bridge::View);

impl EpisodeView {
    /// The view of an episode of `scene` (robot geometry from its robot file, its static boxes).
    pub fn new(scene: Option<&v1::SceneDescription>) -> Self {
        let view = mate_foxglove_bridge::View::new(scene);
        if !view.has_geometry() {
            tracing::warn!(
                "the scene's robot file does not load: the Foxglove view has no robot links"
            );
        }
        Self(view)
    }

    /// The derived messages of one admitted sample, logged at `log_time` (sim time).
    pub fn derive(&mut self, message: &Message, log_time: u64) -> Vec<Derived> {
        let source = match message {
            Message::WorldState(world) => Source::WorldState(world),
            Message::RobotState(state) => Source::RobotState(state),
            Message::CameraFrame(frame) => Source::CameraFrame(frame),
            Message::CameraCalibration(calibration) => Source::CameraCalibration(calibration),
            _ => return Vec::new(),
        };
        self.0.derive(source, log_time)
    }
}
