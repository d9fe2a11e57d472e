//! Writes the compiled `mate.v1` FileDescriptorSet where the Python client ships it
//! (`python/mate_client/mate_client/mate_v1.binpb`), or to the path given:
//! `cargo run -p mate-proto --example descriptor_set [-- <path>]`. The test
//! `proto/tests/python_descriptor.rs` fails until the shipped copy is rewritten this way after a
//! change to `proto/`.

fn main() -> std::io::Result<()> {
    let path = std::env::args().nth(1).map_or_else(
        || {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../python/mate_client/mate_client/mate_v1.binpb")
        },
        std::path::PathBuf::from,
    );
    std::fs::write(&path, mate_proto::FILE_DESCRIPTOR_SET)?;
    println!(
        "{} ({} bytes)",
        path.display(),
        mate_proto::FILE_DESCRIPTOR_SET.len()
    );
    Ok(())
}
