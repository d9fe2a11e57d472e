//! The `mate` command line as a library: the whole mesh in one process ([`inproc`]), running an
//! episode on a mesh that is up ([`orchestrate`]), the offline tools ([`inspect`]) and the
//! benchmarks ([`bench`]). `main.rs` only parses arguments and calls these; the end-to-end
//! tests call them directly.

pub mod acl;
pub mod bench;
pub mod inproc;
pub mod inspect;
pub mod orchestrate;
pub mod probe;
pub mod render_bench;
pub mod replay;
pub mod rerender;
pub mod synthetic;
/// `mate verify` and `mate recover` (the recorder's file checks).
pub use mate_recorder::verify;
