//! Held ticks with hand contact, per task and holding robot: what the solver sees (what
//! `WorldState.contacts` held before docs/decisions/0032) against what the world publishes now.
//! Both roles scripted, the authority's lockstep loop without the mesh.
//!
//! `cargo run -p mate-pilot --example contact_figures -- [seed]` (default seed 5).

use mate_kinematics::RobotModel;
use mate_pilot::run_lockstep;
use mate_proto::DEFAULT_TICK_HZ;
use mate_world::World;
use std::sync::Arc;

/// The EAIS worker's rule for a hand or wrist link (spec section 1).
fn is_hand_link(link: &str) -> bool {
    [
        "hand", "wrist", "palm", "finger", "thumb", "index", "middle",
    ]
    .iter()
    .any(|p| link.contains(p))
}

/// Whether robot `r`'s hand touches `body` among `pairs`.
fn hand_on<'a>(mut pairs: impl Iterator<Item = (&'a str, &'a str)>, r: usize, body: &str) -> bool {
    let prefix = format!("robot{r}/");
    pairs.any(|(a, b)| {
        let on = |me: &str, other: &str| {
            other == body && me.strip_prefix(&prefix).is_some_and(is_hand_link)
        };
        on(a, b) || on(b, a)
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args().nth(1).map_or(Ok(5), |s| s.parse())?;
    let model = Arc::new(RobotModel::builtin_g1()?);
    println!(
        "seed {seed}: task, robot, body: held ticks, with solver contact (before), published (after)"
    );
    for task in mate_pilot::tasks::TASKS {
        let scene = mate_scene::load_scene(task)?;
        // (robot, body) -> [held, solver, published]
        let mut counts: std::collections::BTreeMap<(usize, String), [u64; 3]> =
            std::collections::BTreeMap::new();
        let ticks = (scene.scene.duration_secs * DEFAULT_TICK_HZ) as u64;
        let (world, _) = run_lockstep(&scene, Arc::clone(&model), seed, ticks, |_, world| {
            let state = world.world_state();
            let solver = world.solver_contacts();
            let held: std::collections::BTreeSet<(usize, &str)> = state
                .grasps
                .iter()
                .map(|g| (g.robot_index as usize, g.body.as_str()))
                .collect();
            for (r, body) in held {
                let c = counts.entry((r, body.to_owned())).or_default();
                c[0] += 1;
                if hand_on(
                    solver.iter().map(|(a, b)| (a.as_str(), b.as_str())),
                    r,
                    body,
                ) {
                    c[1] += 1;
                }
                let published = state
                    .contacts
                    .iter()
                    .map(|c| (c.body_a.as_str(), c.body_b.as_str()));
                if hand_on(published, r, body) {
                    c[2] += 1;
                }
            }
        })?;
        for ((r, body), [held, solver, published]) in &counts {
            println!("{task}, robot {r}, {body}: {held}, {solver}, {published}");
        }
        println!("{task}: outcome {:?}", world.outcome());
    }
    Ok(())
}
