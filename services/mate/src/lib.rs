//! The `mate` command line as a library: the composition of the services into one process
//! ([`inproc`]), the scripted operator sources it hands the gateways ([`operators`]), running an
//! episode on a mesh that is up ([`orchestrate`]), policy evaluation trials ([`evaluate`]), the
//! access probe ([`probe`]) and the mesh benchmark ([`bench`]). `main.rs` and `cmd/` only parse arguments and call these or the
//! service crates; the end-to-end tests call them directly.

pub mod bench;
pub mod evaluate;
pub mod inproc;
pub mod operators;
pub mod orchestrate;
pub mod probe;
