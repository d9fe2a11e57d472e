//! Physics tick benchmark of the articulated world: every task scene with its two robots and
//! open floors with 2, 4 and 8 humanoids. `cargo run --release -p mate-world --example
//! physics_bench [ticks]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ticks = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    // The task scenes present in sim-scenes/ (only bottle-handoff so far).
    let tasks = ["bottle-handoff"];
    let report = mate_world::bench_physics(ticks, &tasks, &[2, 4, 8])?;
    println!("{report}");
    Ok(())
}
