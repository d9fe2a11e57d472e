//! Who drives which robot: the one-to-one operator–humanoid binding.
//!
//! A claim binds (robot index, device id) for the session. A robot already bound to another
//! device, a device already bound to another robot, an unknown robot or another session's claim
//! is refused with a reason. While a claim lives, its robot goes back only to the holder of its
//! token: the same device claiming again with the claim's token (a restarted or reconnected
//! gateway) gets a new token, which voids the old one, so commands of the previous connection are
//! refused; without the token (or with another) the claim is refused until the lease runs out.
//!
//! Tokens are 128 bits from the operating system's RNG ([`ClaimToken`]): one token says nothing
//! about another, of this run or any other. They live only in the authority's memory and in the
//! claim reply; the authority never publishes one (its history keeps commands without theirs).
//!
//! A claim is a lease ([`Claims::with_lease`]): whatever shows its gateway is there (an accepted
//! command, its liveliness token, a rejoin) renews it, and a claim not renewed for a whole lease
//! is dropped ([`Claims::expire`]): its robot goes into safe hold and another device may claim it.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How long a claim lasts without a sign of its gateway, by default.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(10);

/// A claim token: 128 bits from the OS RNG.
///
/// On the wire, `ClaimReply.claim_token_v2` carries all 16 bytes, and so do
/// `Command.claim_token_v2`, `LeaveRequest.claim_token_v2` and a re-claim's
/// `ClaimRequest.claim_token_v2`; the authority compares them whole, in constant time
/// ([`ClaimToken::matches`]). The deprecated u64 `ClaimReply.claim_token` still carries the
/// first 8 bytes ([`ClaimToken::legacy`]); nothing compares it.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct ClaimToken([u8; 16]);

impl ClaimToken {
    /// A fresh token from the operating system's RNG.
    pub fn random() -> Result<Self, getrandom::Error> {
        let mut bytes = [0u8; 16];
        getrandom::fill(&mut bytes)?;
        Ok(Self(bytes))
    }

    /// The token's 16 bytes (`ClaimReply.claim_token_v2`).
    pub fn bytes(&self) -> [u8; 16] {
        self.0
    }

    /// Whether `shown` (a wire `claim_token_v2`) is this token. The time taken depends on the
    /// length of `shown` only, never on how many leading bytes are right, so that a guesser
    /// learns nothing from the authority's answer times.
    pub fn matches(&self, shown: &[u8]) -> bool {
        if shown.len() != self.0.len() {
            return false;
        }
        let diff = self
            .0
            .iter()
            .zip(shown)
            .fold(0u8, |acc, (a, b)| acc | (a ^ b));
        std::hint::black_box(diff) == 0
    }

    /// The token made of `bytes` (a test's or a fuzz target's fixed token).
    pub fn from_bytes(bytes: [u8; 16]) -> Self {
        Self(bytes)
    }

    /// The first 8 bytes as a little-endian u64 (the deprecated `ClaimReply.claim_token`),
    /// never 0.
    pub fn legacy(&self) -> u64 {
        let mut low = [0u8; 8];
        low.copy_from_slice(&self.0[..8]);
        u64::from_le_bytes(low) | 1
    }
}

impl std::fmt::Debug for ClaimToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // A token in a log line is a token in clear: never print it.
        f.write_str("ClaimToken(..)")
    }
}

/// One accepted binding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claim {
    /// Device id of the operator's interface.
    pub device_id: String,
    /// Operator name for the manifest.
    pub operator: String,
    /// Token every command must carry.
    pub token: ClaimToken,
    /// Last sign of the claim's gateway; the claim ends a lease after it.
    pub renewed: Instant,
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
    /// The robot's device claims it again without the claim's token (or with another one).
    #[error(
        "robot {robot} is already claimed by this device; taking it back needs the claim's token (or wait until its lease runs out)"
    )]
    TokenRequired {
        /// The robot asked for.
        robot: u32,
    },
    /// Another device already drives the robot.
    #[error("robot {robot} is already claimed by device `{device}` (until its lease runs out)")]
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
    /// The operating system's RNG failed: no token can be made.
    #[error("no claim token: the OS random number generator failed ({0})")]
    NoRandomness(String),
}

/// The session's claims.
#[derive(Debug)]
pub struct Claims {
    by_robot: BTreeMap<u32, Claim>,
    lease: Duration,
}

impl Default for Claims {
    fn default() -> Self {
        Self::with_lease(DEFAULT_LEASE)
    }
}

impl Claims {
    /// No claims; each lasts [`DEFAULT_LEASE`] without a sign of its gateway.
    pub fn new() -> Self {
        Self::default()
    }

    /// No claims; each lasts `lease` without a sign of its gateway.
    pub fn with_lease(lease: Duration) -> Self {
        Self {
            by_robot: BTreeMap::new(),
            lease,
        }
    }

    /// Binds `device` to `robot` at `now`, returning the new token. `held` is the token the
    /// device shows (`ClaimRequest.claim_token_v2`, empty for a first claim): a robot still
    /// claimed goes back only to its device showing its claim's token.
    #[allow(clippy::too_many_arguments)]
    pub fn claim(
        &mut self,
        session_ok: Result<(), ClaimError>,
        robot: u32,
        count: u32,
        device: &str,
        operator: &str,
        held: &[u8],
        now: Instant,
    ) -> Result<ClaimToken, ClaimError> {
        session_ok?;
        if robot >= count {
            return Err(ClaimError::NoSuchRobot { robot, count });
        }
        if device.is_empty() || device.len() > 128 || device.chars().any(char::is_control) {
            return Err(ClaimError::BadDevice);
        }
        // A claim whose lease ran out binds nothing, whether or not the sweep came by yet.
        self.expire(now);
        if let Some(existing) = self.by_robot.get(&robot) {
            if existing.device_id != device {
                return Err(ClaimError::RobotTaken {
                    robot,
                    device: existing.device_id.clone(),
                });
            }
            if !existing.token.matches(held) {
                return Err(ClaimError::TokenRequired { robot });
            }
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
        let token = ClaimToken::random().map_err(|e| ClaimError::NoRandomness(e.to_string()))?;
        self.by_robot.insert(
            robot,
            Claim {
                device_id: device.to_owned(),
                operator: operator.to_owned(),
                token,
                renewed: now,
            },
        );
        Ok(token)
    }

    /// Removes `robot`'s claim if `device` and `token` (a wire `claim_token_v2`) match it.
    pub fn leave(&mut self, robot: u32, device: &str, token: &[u8]) -> bool {
        match self.by_robot.get(&robot) {
            Some(c) if c.device_id == device && c.token.matches(token) => {
                self.by_robot.remove(&robot);
                true
            }
            _ => false,
        }
    }

    /// A sign of `robot`'s gateway at `now` (an accepted command, its liveliness token): its
    /// claim's lease starts again.
    pub fn renew(&mut self, robot: u32, now: Instant) {
        if let Some(claim) = self.by_robot.get_mut(&robot) {
            claim.renewed = claim.renewed.max(now);
        }
    }

    /// Drops every claim not renewed for a whole lease before `now`; returns the robots freed.
    pub fn expire(&mut self, now: Instant) -> Vec<(u32, Claim)> {
        let lease = self.lease;
        let gone: Vec<u32> = self
            .by_robot
            .iter()
            .filter(|(_, c)| now.saturating_duration_since(c.renewed) > lease)
            .map(|(r, _)| *r)
            .collect();
        gone.into_iter()
            .filter_map(|r| self.by_robot.remove(&r).map(|c| (r, c)))
            .collect()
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
    use std::time::Duration;

    #[test]
    fn conflicting_device_or_robot_is_refused_and_rejoin_rotates_the_token() {
        let mut c = Claims::new();
        let now = Instant::now();
        let t0 = c.claim(Ok(()), 0, 2, "quest-A", "ann", &[], now).unwrap();
        assert_eq!(
            c.claim(Ok(()), 0, 2, "quest-B", "bob", &[], now),
            Err(ClaimError::RobotTaken {
                robot: 0,
                device: "quest-A".into()
            })
        );
        assert_eq!(
            c.claim(Ok(()), 1, 2, "quest-A", "ann", &[], now),
            Err(ClaimError::DeviceBusy {
                device: "quest-A".into(),
                robot: 0
            })
        );
        assert_eq!(
            c.claim(Ok(()), 2, 2, "quest-C", "cat", &[], now),
            Err(ClaimError::NoSuchRobot { robot: 2, count: 2 })
        );
        assert_eq!(
            c.claim(Ok(()), 1, 2, "", "x", &[], now),
            Err(ClaimError::BadDevice)
        );
        let t1 = c
            .claim(Ok(()), 0, 2, "quest-A", "ann", &t0.bytes(), now)
            .unwrap();
        assert_ne!(t0, t1);
        assert!(!c.leave(0, "quest-A", &t0.bytes()));
        assert!(!c.leave(0, "quest-A", &t1.bytes()[..8]), "half a token");
        assert!(c.leave(0, "quest-A", &t1.bytes()));
        assert!(c.get(0).is_none());
        let wrong = Err(ClaimError::WrongSession {
            got: "x".into(),
            ours: "y".into(),
        });
        assert!(c.claim(wrong, 0, 2, "quest-B", "bob", &[], now).is_err());
    }

    /// The splitmix finalizer the old tokens went through, undone: a token gave away the
    /// counter, and the counter the next token.
    fn unmix(mut z: u64) -> u64 {
        z = (z ^ (z >> 31) ^ (z >> 62)).wrapping_mul(0x3196_42B2_D24D_8EC3);
        z = (z ^ (z >> 27) ^ (z >> 54)).wrapping_mul(0x96DE_1B17_3F11_9089);
        z ^ (z >> 30) ^ (z >> 60)
    }

    fn mix(mut z: u64) -> u64 {
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    #[test]
    fn a_token_does_not_give_away_the_next_one() {
        assert_eq!(unmix(mix(0x1234_5678_9abc_def0)), 0x1234_5678_9abc_def0);
        let mut c = Claims::new();
        let now = Instant::now();
        let first = c.claim(Ok(()), 0, 2, "quest-A", "ann", &[], now).unwrap();
        let second = c
            .claim(Ok(()), 0, 2, "quest-A", "ann", &first.bytes(), now)
            .unwrap();
        assert_ne!(first.bytes(), second.bytes());
        assert_ne!(first.bytes()[8..], [0; 8], "128 bits, not a u64 widened");
        assert_eq!(format!("{first:?}"), "ClaimToken(..)", "never printed");
        let (first, second) = (first.legacy(), second.legacy());
        // The low bit was forced to 1: both values it may have had, then the next counter.
        let predicted: Vec<u64> = [first, first ^ 1]
            .into_iter()
            .map(|t| mix(unmix(t).wrapping_add(0x9E37_79B9_7F4A_7C15)) | 1)
            .collect();
        assert!(
            !predicted.contains(&second),
            "the second token follows from the first"
        );
    }

    #[test]
    fn a_claim_without_a_sign_of_its_gateway_for_a_lease_ends() {
        let lease = Duration::from_secs(10);
        let mut c = Claims::with_lease(lease);
        let t0 = Instant::now();
        c.claim(Ok(()), 0, 2, "quest-A", "ann", &[], t0).unwrap();
        c.claim(Ok(()), 1, 2, "quest-B", "bob", &[], t0).unwrap();
        // Robot 0's gateway shows up (a command, its liveliness) at 8 s; robot 1's never.
        c.renew(0, t0 + Duration::from_secs(8));
        assert!(c.expire(t0 + lease).is_empty(), "a whole lease is kept");
        let gone = c.expire(t0 + Duration::from_secs(11));
        assert_eq!(gone.len(), 1);
        assert_eq!((gone[0].0, gone[0].1.device_id.as_str()), (1, "quest-B"));
        assert!(c.get(0).is_some());
        // Robot 0 is still taken; once its lease ran out another device may claim it, even
        // before a sweep came by.
        let later = t0 + Duration::from_secs(12);
        assert!(matches!(
            c.claim(Ok(()), 0, 2, "quest-C", "cat", &[], later),
            Err(ClaimError::RobotTaken { .. })
        ));
        let after = t0 + Duration::from_secs(19);
        assert!(c.claim(Ok(()), 0, 2, "quest-C", "cat", &[], after).is_ok());
        assert_eq!(c.get(0).map(|c| c.device_id.as_str()), Some("quest-C"));
    }

    /// A restarted gateway (same device, its saved token) gets its robot back while the lease
    /// lives; the same device without the token, or with another, does not (before, any rejoin
    /// of the device id took the robot, and device ids are not secret); after the lease anyone
    /// may claim it.
    #[test]
    fn a_claim_goes_back_only_to_the_holder_of_its_token_while_the_lease_lives() {
        let lease = Duration::from_secs(10);
        let mut c = Claims::with_lease(lease);
        let t0 = Instant::now();
        let token = c.claim(Ok(()), 0, 2, "gw-0", "ann", &[], t0).unwrap();
        let soon = t0 + Duration::from_secs(3);
        assert_eq!(
            c.claim(Ok(()), 0, 2, "gw-0", "ann", &[], soon),
            Err(ClaimError::TokenRequired { robot: 0 })
        );
        let mut forged = token.bytes();
        forged[15] ^= 1;
        assert_eq!(
            c.claim(Ok(()), 0, 2, "gw-0", "ann", &forged, soon),
            Err(ClaimError::TokenRequired { robot: 0 })
        );
        assert!(matches!(
            c.claim(Ok(()), 0, 2, "gw-x", "eve", &token.bytes(), soon),
            Err(ClaimError::RobotTaken { .. })
        ));
        let back = c
            .claim(Ok(()), 0, 2, "gw-0", "ann", &token.bytes(), soon)
            .unwrap();
        assert_ne!(back, token, "a new token voids the old connection's");
        assert!(c.get(0).is_some_and(|k| k.token == back));
        // The old token is spent.
        assert_eq!(
            c.claim(Ok(()), 0, 2, "gw-0", "ann", &token.bytes(), soon),
            Err(ClaimError::TokenRequired { robot: 0 })
        );
        // The lease counts from the re-claim; once it ran out, anyone may claim.
        let after = soon + lease + Duration::from_secs(1);
        let other = c.claim(Ok(()), 0, 2, "gw-y", "bob", &[], after).unwrap();
        assert!(
            c.get(0)
                .is_some_and(|k| k.token == other && k.device_id == "gw-y")
        );
    }

    #[test]
    fn a_token_matches_only_its_own_sixteen_bytes() {
        let t = ClaimToken::from_bytes([7; 16]);
        assert!(t.matches(&[7; 16]));
        assert!(!t.matches(&[7; 15]));
        assert!(!t.matches(&[7; 17]));
        assert!(!t.matches(&[]));
        let mut last = [7; 16];
        last[15] = 8;
        assert!(!t.matches(&last));
    }
}
