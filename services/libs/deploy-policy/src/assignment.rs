//! Who is who in a deployment: the assignment file, parsed and checked.
//!
//! Every common name becomes a file name (`{cn}.crt`, `client-{cn}.json5`) and an
//! access-control subject, so [`Assignment::check`] refuses names that are not `[A-Za-z0-9-]+`,
//! a name used twice, and a robot given to two gateways, before anything is generated.

use mate_keyspace::Keys;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Who is who in a deployment (`deploy/config/assignment.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Assignment {
    /// Session id every rule is scoped to.
    pub session: String,
    /// Common names of the mesh's own services (authority, recorder, EAIS worker, console):
    /// full access on the core router.
    pub services: Vec<String>,
    /// Common name shared by the renderer pool (camera frames and calibrations only).
    pub renderer: String,
    /// The core router (beside the authority).
    pub core_router: RouterSpec,
    /// The edge router of the remote site (the gateways' only way in).
    pub site_router: RouterSpec,
    /// One entry per operator: the common name of its gateway's certificate and its robot.
    pub gateway: Vec<GatewaySpec>,
    /// How fast a dead router or client is noticed and a link replaced (defaults when absent).
    #[serde(default)]
    pub links: LinkTimings,
}

/// Failure detection and reconnection of every generated config (`[links]`).
///
/// Zenoh's defaults (10 s lease, reconnect attempts backing off to 4 s) leave a gateway whose
/// router died waiting on TCP's retransmission backoff: in the Compose fault test the gateways
/// were driven again 0.1–3.9 s after the site router was back, depending on where the backoff
/// stood. Each party expires a silent link after the lease *the other side announces*, so every
/// config announces the same lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkTimings {
    /// Lease every party announces (ms): its links are dropped after this long without a
    /// message from it (keep-alives go out four times per lease when there is no data).
    pub lease_ms: u64,
    /// Longest wait between two attempts to reconnect (ms); the first attempt is immediate,
    /// the next after 100 ms (or this, if smaller), doubling up to this.
    pub reconnect_max_ms: u64,
}

impl Default for LinkTimings {
    fn default() -> Self {
        Self {
            lease_ms: 2_000,
            reconnect_max_ms: 500,
        }
    }
}

/// One router of the deployment.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterSpec {
    /// Common name (and DNS name) of its certificate.
    pub cn: String,
    /// Endpoint it listens on, e.g. `tls/0.0.0.0:7447`.
    pub listen: String,
    /// Endpoint others use to reach it, e.g. `tls/router-core:7447`.
    pub endpoint: String,
}

/// One operator's gateway.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewaySpec {
    /// The operator (for the record; rules go by the common name).
    pub operator: String,
    /// Common name of the gateway's client certificate.
    pub cn: String,
    /// The one robot it may drive.
    pub robot: u32,
}

/// Why an assignment cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum AssignmentError {
    /// The assignment file cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The assignment file is not a valid assignment.
    #[error("invalid assignment {path}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: toml::de::Error,
    },
    /// The assignment is inconsistent.
    #[error("invalid assignment: {0}")]
    Invalid(String),
    /// The session id cannot be part of a key.
    #[error("invalid session id")]
    Session(#[from] mate_keyspace::KeyError),
}

impl Assignment {
    /// Reads and checks an assignment file.
    pub fn load(path: &Path) -> Result<Self, AssignmentError> {
        let text = std::fs::read_to_string(path).map_err(|source| AssignmentError::Read {
            path: path.to_owned(),
            source,
        })?;
        let assignment: Assignment =
            toml::from_str(&text).map_err(|source| AssignmentError::Parse {
                path: path.to_owned(),
                source,
            })?;
        assignment.check()?;
        Ok(assignment)
    }

    /// One robot per gateway, one gateway per robot, and no common name used twice.
    pub fn check(&self) -> Result<(), AssignmentError> {
        Keys::new(&self.session)?;
        let mut names: Vec<&str> = self.services.iter().map(String::as_str).collect();
        names.extend([
            self.renderer.as_str(),
            self.core_router.cn.as_str(),
            self.site_router.cn.as_str(),
        ]);
        names.extend(self.gateway.iter().map(|g| g.cn.as_str()));
        let mut sorted = names.clone();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(AssignmentError::Invalid(format!(
                "common name `{}` is used twice",
                w[0]
            )));
        }
        if let Some(bad) = names.iter().find(|n| !valid_cn(n)) {
            return Err(AssignmentError::Invalid(format!(
                "common name `{bad}` must be [A-Za-z0-9-]+ (it is also a file name)"
            )));
        }
        let mut robots: Vec<u32> = self.gateway.iter().map(|g| g.robot).collect();
        robots.sort_unstable();
        if let Some(w) = robots.windows(2).find(|w| w[0] == w[1]) {
            return Err(AssignmentError::Invalid(format!(
                "robot {} is assigned to two gateways",
                w[0]
            )));
        }
        let LinkTimings {
            lease_ms,
            reconnect_max_ms,
        } = self.links;
        if !(500..=600_000).contains(&lease_ms) || !(10..=600_000).contains(&reconnect_max_ms) {
            return Err(AssignmentError::Invalid(format!(
                "links: lease_ms must be in [500, 600000] and reconnect_max_ms in [10, 600000] (got {lease_ms}, {reconnect_max_ms})"
            )));
        }
        Ok(())
    }
}

fn valid_cn(name: &str) -> bool {
    !name.is_empty() && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_assignment as assignment;

    #[test]
    fn a_robot_assigned_twice_is_refused() {
        let mut a = assignment();
        a.gateway[1].robot = 0;
        assert!(matches!(a.check(), Err(AssignmentError::Invalid(_))));
        let mut a = assignment();
        a.gateway[1].cn = "gateway-alice".into();
        assert!(matches!(a.check(), Err(AssignmentError::Invalid(_))));
    }
}
