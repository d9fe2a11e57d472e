//! Who drives which robot: the one-to-one operator–humanoid binding.
//!
//! A claim binds (robot index, device id) for the session. A robot already bound to another
//! device, a device already bound to another robot, an unknown robot or another session's claim
//! is refused with a reason. The same device claiming the same robot again (a rejoin) gets a new
//! token, which voids the old one, so commands of the previous connection are refused.

use std::collections::BTreeMap;

/// One accepted binding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claim {
    /// Device id of the operator's interface.
    pub device_id: String,
    /// Operator name for the manifest.
    pub operator: String,
    /// Token every command must carry.
    pub token: u64,
}

/// Why a claim is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClaimError {
    /// The claim names another session.
    #[error("unknown session `{got}` (this authority serves `{ours}`)")]
    WrongSession {
        /// The session asked for.
        got: String,
        /// The authority's session.
        ours: String,
    },
    /// The robot index is outside the scene.
    #[error("robot {robot} does not exist (the scene has {count} robots)")]
    NoSuchRobot {
        /// The robot asked for.
        robot: u32,
        /// Robots in the scene.
        count: u32,
    },
    /// The device id is empty or not printable.
    #[error("device id must be 1-128 printable characters")]
    BadDevice,
    /// Another device already drives the robot.
    #[error("robot {robot} is already claimed by device `{device}`")]
    RobotTaken {
        /// The robot asked for.
        robot: u32,
        /// Its current device.
        device: String,
    },
    /// The device already drives another robot.
    #[error("device `{device}` already drives robot {robot}")]
    DeviceBusy {
        /// The device.
        device: String,
        /// The robot it drives.
        robot: u32,
    },
}

/// The session's claims.
#[derive(Debug, Default)]
pub struct Claims {
    by_robot: BTreeMap<u32, Claim>,
    next_token: u64,
}

impl Claims {
    /// No claims; tokens derive from `token_seed` so that they are not guessable across runs.
    pub fn new(token_seed: u64) -> Self {
        Self {
            by_robot: BTreeMap::new(),
            next_token: token_seed | 1,
        }
    }

    /// Binds `device` to `robot`, returning the new token.
    pub fn claim(
        &mut self,
        session_ok: Result<(), ClaimError>,
        robot: u32,
        count: u32,
        device: &str,
        operator: &str,
    ) -> Result<u64, ClaimError> {
        session_ok?;
        if robot >= count {
            return Err(ClaimError::NoSuchRobot { robot, count });
        }
        if device.is_empty() || device.len() > 128 || device.chars().any(char::is_control) {
            return Err(ClaimError::BadDevice);
        }
        if let Some(existing) = self.by_robot.get(&robot)
            && existing.device_id != device
        {
            return Err(ClaimError::RobotTaken {
                robot,
                device: existing.device_id.clone(),
            });
        }
        if let Some((&other, _)) = self
            .by_robot
            .iter()
            .find(|(r, c)| **r != robot && c.device_id == device)
        {
            return Err(ClaimError::DeviceBusy {
                device: device.to_owned(),
                robot: other,
            });
        }
        // A splitmix step keeps tokens distinct and unpredictable without a RNG dependency.
        self.next_token = self.next_token.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.next_token;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        let token = (z ^ (z >> 31)) | 1;
        self.by_robot.insert(
            robot,
            Claim {
                device_id: device.to_owned(),
                operator: operator.to_owned(),
                token,
            },
        );
        Ok(token)
    }

    /// Removes `robot`'s claim if `device` and `token` match it.
    pub fn leave(&mut self, robot: u32, device: &str, token: u64) -> bool {
        match self.by_robot.get(&robot) {
            Some(c) if c.device_id == device && c.token == token => {
                self.by_robot.remove(&robot);
                true
            }
            _ => false,
        }
    }

    /// The claim of `robot`.
    pub fn get(&self, robot: u32) -> Option<&Claim> {
        self.by_robot.get(&robot)
    }

    /// Claimed robots, in index order.
    pub fn robots(&self) -> impl Iterator<Item = u32> + '_ {
        self.by_robot.keys().copied()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn conflicting_device_or_robot_is_refused_and_rejoin_rotates_the_token() {
        let mut c = Claims::new(1);
        let t0 = c.claim(Ok(()), 0, 2, "quest-A", "ann").unwrap();
        assert_eq!(
            c.claim(Ok(()), 0, 2, "quest-B", "bob"),
            Err(ClaimError::RobotTaken {
                robot: 0,
                device: "quest-A".into()
            })
        );
        assert_eq!(
            c.claim(Ok(()), 1, 2, "quest-A", "ann"),
            Err(ClaimError::DeviceBusy {
                device: "quest-A".into(),
                robot: 0
            })
        );
        assert_eq!(
            c.claim(Ok(()), 2, 2, "quest-C", "cat"),
            Err(ClaimError::NoSuchRobot { robot: 2, count: 2 })
        );
        assert_eq!(c.claim(Ok(()), 1, 2, "", "x"), Err(ClaimError::BadDevice));
        let t1 = c.claim(Ok(()), 0, 2, "quest-A", "ann").unwrap();
        assert_ne!(t0, t1);
        assert!(!c.leave(0, "quest-A", t0));
        assert!(c.leave(0, "quest-A", t1));
        assert!(c.get(0).is_none());
        let wrong = Err(ClaimError::WrongSession {
            got: "x".into(),
            ours: "y".into(),
        });
        assert!(c.claim(wrong, 0, 2, "quest-B", "bob").is_err());
    }
}
