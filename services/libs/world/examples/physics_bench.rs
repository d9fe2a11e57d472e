//! Physics tick benchmark of the articulated world: every task scene with its two robots and
//! open floors with 2, 4 and 8 humanoids. `cargo run --release -p mate-world --example
//! physics_bench [ticks]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ticks = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    // Every task scene in sim-scenes/ (the scenes with a success condition).
    let names: Vec<String> = mate_scene::scene_names()
        .into_iter()
        .filter(|t| mate_scene::load_scene(t).is_ok_and(|s| s.success.is_some()))
        .collect();
    let tasks: Vec<&str> = names.iter().map(String::as_str).collect();
    let report = mate_world::bench_physics(ticks, &tasks, &[2, 4, 8])?;
    println!("{report}");
    Ok(())
}
