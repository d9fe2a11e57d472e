//! The Python client (`python/mate_client`) builds its messages from a shipped copy of the
//! descriptor set: it must be the one this crate compiles, byte for byte.

#[test]
fn the_python_clients_descriptor_set_is_the_compiled_one() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../python/mate_client/mate_client/mate_v1.binpb");
    let shipped = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        shipped == mate_proto::FILE_DESCRIPTOR_SET,
        "{} is stale ({} bytes, compiled {}): run `cargo run -p mate-proto --example descriptor_set`",
        path.display(),
        shipped.len(),
        mate_proto::FILE_DESCRIPTOR_SET.len()
    );
}
