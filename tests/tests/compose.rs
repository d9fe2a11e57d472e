//! The mesh as separate hosts: every service in its own container (`deploy/compose.yaml`), joined
//! through two Zenoh routers over mutual TLS with access control, the gateways at a "remote
//! site" behind their own router. Each scenario starts its own Compose project, runs scripted
//! episodes through `mate episode`, reads the recordings back and prints its figures:
//!
//! - `compose_episode_…`: an episode end to end, then a clean shutdown of everything, every
//!   recording verified with 0 ticks missing;
//! - `wan_…`: tc netem between the remote site and the core (80 ms RTT ± 10 ms, 1 % loss):
//!   command apply rate, command age p50/p99, ticks recorded;
//! - `faults_…`: a renderer killed, a gateway partitioned for 2 s, the recorder restarted, the
//!   site router killed and started again, in one episode;
//! - `access_control_…`: a gateway holding robot 0's credentials (and a renderer's) tries to
//!   claim and drive robot 1 and to read robot 1's and another session's streams.
//!
//! They run only under `MATE_DOCKER=1` and skip, saying so, otherwise or when there is no Docker
//! engine. They need the `mate` binary built (`cargo build -p mate`; `MATE_BIN` overrides its
//! path). Scenarios run one at a time (a lock): the CI machine has 2 cores.

// A test crate's root looks for modules beside it, where cargo would take each file for a test
// of its own: the scenarios live in `compose/`.
#[path = "compose/access.rs"]
mod access;
#[path = "compose/episode.rs"]
mod episode;
#[path = "compose/faults.rs"]
mod faults;
#[path = "compose/harness.rs"]
mod harness;
#[path = "compose/wan.rs"]
mod wan;
