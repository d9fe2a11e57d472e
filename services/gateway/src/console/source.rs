//! The console's operator source: the newest browser input, retargeted once per tick.

use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use std::time::{Duration, Instant};
use tokio::sync::watch;

use crate::operator::OperatorSource;
use crate::retarget::{DesktopInput, RetargetConfig, RetargetError, Retargeter, XrFrame};

/// Input older than this is treated as gone (a closed tab, a dropped socket): the base stops
/// and the arms hold where they are.
pub const INPUT_STALE_AFTER: Duration = Duration::from_millis(500);

/// What the browser last sent.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum OperatorInput {
    /// Nothing yet.
    #[default]
    None,
    /// Keyboard or gamepad.
    Desktop(DesktopInput),
    /// A WebXR frame (or a synthetic one, through the same path).
    Xr(XrFrame),
}

/// Browser input with its arrival time.
#[derive(Debug, Clone)]
pub struct StampedInput {
    /// The input.
    pub input: OperatorInput,
    /// When the gateway received it.
    pub received: Instant,
    /// Bumped by the browser's "calibrate" request.
    pub calibration: u64,
}

impl Default for StampedInput {
    fn default() -> Self {
        Self {
            input: OperatorInput::None,
            received: Instant::now(),
            calibration: 0,
        }
    }
}

/// What the source did on its last tick, for the console's status bar.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SourceStatus {
    /// "none", "desktop" or "xr".
    pub mode: &'static str,
    /// Age of the input the last command was computed from (ms).
    pub input_age_ms: f64,
    /// Whether that input was stale (base stopped).
    pub input_stale: bool,
    /// IK solve time of the last tick (µs).
    pub ik_solve_us: f64,
    /// Whether the last IK step failed (posture held).
    pub ik_failed: bool,
    /// Remaining wrist errors (m), left and right.
    pub wrist_error_m: [f64; 2],
    /// Target tick of the last command.
    pub target_tick: u64,
}

/// Commands from the operator console: desktop keys/gamepad or XR poses, through the IK.
pub struct ConsoleSource {
    input: watch::Receiver<StampedInput>,
    status: watch::Sender<SourceStatus>,
    retargeter: Retargeter,
    calibration: u64,
}

impl ConsoleSource {
    /// A source reading `input` and reporting on `status`.
    pub fn new(
        input: watch::Receiver<StampedInput>,
        status: watch::Sender<SourceStatus>,
        period_secs: f64,
    ) -> Result<Self, RetargetError> {
        Ok(Self {
            input,
            status,
            retargeter: Retargeter::new(RetargetConfig::default(), period_secs)?,
            calibration: 0,
        })
    }
}

impl OperatorSource for ConsoleSource {
    fn command(&mut self, target_tick: u64, _state: Option<&v1::RobotState>) -> BodyCommand {
        // Clone out of the watch so the browser side is never blocked by an IK solve.
        let stamped = self.input.borrow().clone();
        if stamped.calibration != self.calibration {
            self.calibration = stamped.calibration;
            self.retargeter.recalibrate();
        }
        let age = stamped.received.elapsed();
        let stale = age > INPUT_STALE_AFTER;
        let (mode, (cmd, report)) = match (&stamped.input, stale) {
            (OperatorInput::None, _) => ("none", self.retargeter.hold()),
            (OperatorInput::Desktop(_), true) => ("desktop", self.retargeter.hold()),
            (OperatorInput::Xr(_), true) => ("xr", self.retargeter.hold()),
            (OperatorInput::Desktop(d), false) => ("desktop", self.retargeter.desktop(d)),
            (OperatorInput::Xr(x), false) => ("xr", self.retargeter.xr(x)),
        };
        self.status.send_replace(SourceStatus {
            mode,
            input_age_ms: age.as_secs_f64() * 1e3,
            input_stale: stale && stamped.input != OperatorInput::None,
            ik_solve_us: report.solve_us,
            ik_failed: report.ik_failed,
            wrist_error_m: [report.left_wrist_error_m, report.right_wrist_error_m],
            target_tick,
        });
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_input_stops_the_base() {
        let (input_tx, input_rx) = watch::channel(StampedInput::default());
        let (status_tx, status_rx) = watch::channel(SourceStatus::default());
        let mut source = ConsoleSource::new(input_rx, status_tx, mate_proto::DEFAULT_PERIOD_SECS)
            .expect("source");
        let forward = DesktopInput {
            base: [1.0, 0.0, 0.0],
            ..DesktopInput::default()
        };
        input_tx.send_replace(StampedInput {
            input: OperatorInput::Desktop(forward.clone()),
            received: Instant::now(),
            calibration: 0,
        });
        assert!(source.command(1, None).base_vx_mps > 0.0);
        assert_eq!(status_rx.borrow().mode, "desktop");
        input_tx.send_replace(StampedInput {
            input: OperatorInput::Desktop(forward),
            received: Instant::now() - Duration::from_secs(2),
            calibration: 0,
        });
        assert_eq!(source.command(2, None).base_vx_mps, 0.0);
        assert!(status_rx.borrow().input_stale);
    }
}
