//! Runs the paper-scale EAIS benchmark (2,500 synthetic episodes, ≈ 4.35 M frames) and prints
//! its figures: `cargo run --release -p mate-eais --example eais_paper_scale [THREADS]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let threads = match std::env::args().nth(1) {
        Some(arg) => arg.parse()?,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let report = mate_eais::bench::paper_scale(threads)?;
    println!("{report}");
    Ok(())
}
