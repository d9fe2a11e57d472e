//! A scene in a few lines: its task, the robots' roles, what is in it and what has to happen.
//! This is what a task listing prints; it reads only the validated [`Scene`].

use crate::scene::Scene;
use crate::task::Condition;
use std::fmt;

/// A short human-readable summary of a scene ([`Scene::describe`]), shown with `Display`:
///
/// ```text
/// bottle-into-cart: Partner pushes the cart; the focal robot puts the bottle inside (50 s)
///   robots: 0 partner, 1 focal
///   objects: bottle
///   articulations: cart (planar)
///   stages of partner: grip-cart (grasp: grasped cart), position-cart (push: in_region cart)
///   stages of focal: grasp (grasp: grasped bottle), place (place: in_region bottle)
///   success: in_region bottle
/// ```
///
/// Lines with nothing to list are left out; the robots line is always there.
#[derive(Debug, Clone, Copy)]
pub struct Description<'a> {
    scene: &'a Scene,
}

impl Scene {
    /// The scene's summary: task, roles by robot index, objects, articulations, stages, success.
    pub fn describe(&self) -> Description<'_> {
        Description { scene: self }
    }
}

/// `{kind} {target}`, and ` by {role}` where the condition is about one robot.
fn condition(c: &Condition) -> String {
    match &c.role {
        Some(role) => format!("{} {} by {role}", c.kind.name(), c.target),
        None => format!("{} {}", c.kind.name(), c.target),
    }
}

impl fmt::Display for Description<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.scene;
        let header = &s.scene;
        write!(
            f,
            "{}: {} ({} s)",
            header.name, header.description, header.duration_secs
        )?;
        let roles: Vec<String> = s
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| format!("{i} {}", r.role))
            .collect();
        write!(f, "\n  robots: {}", roles.join(", "))?;
        let objects: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
        if !objects.is_empty() {
            write!(f, "\n  objects: {}", objects.join(", "))?;
        }
        let articulations: Vec<String> = s
            .articulations
            .iter()
            .map(|a| format!("{} ({})", a.name, a.kind.name()))
            .collect();
        if !articulations.is_empty() {
            write!(f, "\n  articulations: {}", articulations.join(", "))?;
        }
        for robot in &s.robots {
            let stages: Vec<String> = robot
                .stages
                .iter()
                .map(|c| {
                    let phase = c.phase.map_or("", |p| p.name());
                    format!("{} ({phase}: {} {})", c.name, c.kind.name(), c.target)
                })
                .collect();
            if !stages.is_empty() {
                write!(f, "\n  stages of {}: {}", robot.role, stages.join(", "))?;
            }
        }
        if let Some(success) = &s.success {
            write!(f, "\n  success: {}", condition(success))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::scene::{Scene, load_scene, scene_names};
    use std::path::Path;

    #[test]
    fn a_task_scene_is_described_in_full() {
        let text = r#"
[scene]
name = "t"
description = "Hand the bottle over"
duration_secs = 20.0

[[object]]
name = "bottle"
half_extents_m = [0.03, 0.03, 0.1]
mass_kg = 0.4
position_m = [0.5, 0.0, 0.85]

[[articulation]]
name = "cart"
kind = "planar"
center_m = [-1.0, -0.8, 0.35]
half_extents_m = [0.3, 0.2, 0.35]
mass_kg = 20.0

[[robot]]
role = "partner"
spawn_m = [0.0, 0.5]

[[robot.stage]]
name = "grip"
phase = "grasp"
kind = "grasped"
target = "bottle"

[[robot]]
role = "focal"
spawn_m = [0.0, -0.5]

[[robot.stage]]
name = "roll"
phase = "push"
kind = "articulation_at_least"
target = "cart/x"
value = 0.5

[success]
kind = "released"
target = "bottle"
"#;
        let scene = Scene::from_toml_str(text, Path::new("t.toml")).unwrap();
        assert_eq!(
            scene.describe().to_string(),
            "t: Hand the bottle over (20 s)\n  robots: 0 partner, 1 focal\n  objects: bottle\n  \
             articulations: cart (planar)\n  stages of partner: grip (grasp: grasped bottle)\n  \
             stages of focal: roll (push: articulation_at_least cart/x)\n  success: released bottle"
        );
    }

    #[test]
    fn every_shipped_scene_names_each_robot_role() {
        for task in scene_names() {
            let scene = load_scene(&task).unwrap();
            let text = scene.describe().to_string();
            assert!(text.starts_with(&format!("{task}: ")), "{text}");
            for (i, robot) in scene.robots.iter().enumerate() {
                assert!(text.contains(&format!("{i} {}", robot.role)), "{text}");
            }
        }
    }
}
