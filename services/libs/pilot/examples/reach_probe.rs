//! Prints where the right palm can reach (base frame), by iterating the IK to convergence:
//! `cargo run -p mate-pilot --example reach_probe`.

#![allow(clippy::unwrap_used)]

use mate_kinematics::{IkConfig, IkSolver, IkTargets, RobotModel};
use nalgebra::{Isometry3, Translation3};

fn main() {
    let model = RobotModel::builtin_g1().unwrap();
    let poses = model.forward(&model.default_body(), &model.default_hands());
    let palm = *poses.base_from_right_palm();
    let wrist = *poses.base_from_right_wrist();
    println!("rest right palm {:?}", palm.translation.vector);
    println!("rest right wrist {:?}", wrist.translation.vector);
    println!(
        "head camera {:?}",
        poses.base_from_head_camera().translation.vector
    );
    let palm_from_wrist = palm.inverse() * wrist;
    let grip_rot = palm_from_wrist.inverse().rotation;
    let ik = IkSolver::new(&model, IkConfig::default()).unwrap();
    for z in [-0.1, 0.0, 0.1, 0.2] {
        let mut line = format!("z {z:+.2}:");
        for x in [0.2, 0.3, 0.4, 0.5, 0.6] {
            for y in [-0.2, 0.0] {
                let target = Isometry3::from_parts(Translation3::new(x, y, z), grip_rot);
                let mut q = model.default_body();
                for _ in 0..300 {
                    let t = IkTargets {
                        base_from_right_wrist: Some(target * palm_from_wrist),
                        ..IkTargets::default()
                    };
                    q = ik
                        .solve(&q, &t, mate_proto::DEFAULT_PERIOD_SECS)
                        .unwrap()
                        .q_body;
                }
                let p = model.forward(&q, &model.default_hands());
                let err = (p.base_from_right_palm().translation.vector - target.translation.vector)
                    .norm();
                line += &format!(" ({x:.1},{y:+.1}) {:.0}mm", err * 1000.0);
            }
        }
        println!("{line}");
    }
}
