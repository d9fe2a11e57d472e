//! Router access control and mutual-TLS Zenoh configs generated from the operator → robot
//! assignment (`mate acl`).
//!
//! A deployment's [`Assignment`] (`deploy/config/assignment.toml`) names the certificate common
//! name of every party; [`generate`] turns it into the Zenoh JSON5 configs of the two routers
//! (the core router beside the authority, the edge router of the remote site) and one client
//! config per identity, all with mutual TLS, and [`write`] puts them in a folder. Zenoh 1.10's
//! access control is static and matches common names exactly, so the rules are written out per
//! gateway:
//!
//! - a gateway may put only `robot/{r}/cmd` of its own robot, query only the clock, the scene and
//!   its own robot's `control/claim/{r}` and `control/leave/{r}`, and read only the ticks, its own
//!   robot's state and cameras and the authority's liveliness, all in its own session;
//! - renderers (one pool identity) may put only camera frames and calibrations and read the
//!   session;
//! - the mesh's own services and the other router may do anything (the edge router filters its
//!   gateways before anything reaches the core).
//!
//! The ACL applies only on the router where it is configured: gateways must be clients of the
//! edge router (a peer would bypass it), with scouting and gossip off. Rules use no `**` across
//! `@` chunks; the mesh declares no zenoh-ext advanced publishers (`…/@adv/…`), so none need a
//! rule, and any such declaration is refused by the default deny.
//!
//! Every generated config also bounds message sizes per key and in the transport, and the site
//! router limits how often each gateway queries the authority ([`limits`]).
//!
//! Modules: [`assignment`] reads and checks the assignment, `rules` writes the access-control
//! rules of each identity, [`limits`] the size and rate limits, `zenoh_config` the routers' and
//! clients' configs around them.

pub mod assignment;
pub mod limits;
mod rules;
mod zenoh_config;

pub use assignment::{Assignment, AssignmentError, GatewaySpec, LinkTimings, RouterSpec};
pub use zenoh_config::{PolicyError, generate, tls_section, write};

/// The assignment every unit test starts from: two gateways, one robot each.
#[cfg(test)]
pub(crate) fn test_assignment() -> Assignment {
    toml::from_str(
        r#"
            session = "s"
            services = ["authority", "recorder"]
            renderer = "renderer"
            core_router = { cn = "router-core", listen = "tls/0.0.0.0:7447", endpoint = "tls/router-core:7447" }
            site_router = { cn = "router-site", listen = "tls/0.0.0.0:7447", endpoint = "tls/router-site:7447" }
            [[gateway]]
            operator = "alice"
            cn = "gateway-alice"
            robot = 0
            [[gateway]]
            operator = "bob"
            cn = "gateway-bob"
            robot = 1
            "#,
    )
    .expect("the test assignment parses")
}
