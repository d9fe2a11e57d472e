//! What a scripted operator reads of the world: the latest robot and world states, indexed by
//! body name. A human operator sees the same things through the robot's cameras; the scripts
//! read them from the world state instead, which is what makes them deterministic.

use mate_proto::v1;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// One tick's observation.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The robot's own state.
    pub robot: &'a v1::RobotState,
    /// The world state of the same tick.
    pub world: &'a v1::WorldState,
}

/// A pose message as an isometry (identity when absent).
pub(crate) fn iso(p: Option<&v1::Pose>) -> Isometry3<f64> {
    let Some(p) = p else {
        return Isometry3::identity();
    };
    let t = p.position_m.unwrap_or_default();
    let q = p.orientation.unwrap_or(v1::Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    });
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// The observation of one tick, indexed for the scripts.
pub(crate) struct View<'a> {
    pub world: &'a v1::WorldState,
    pub world_from_base: Isometry3<f64>,
    bodies: HashMap<&'a str, &'a v1::BodyState>,
    artics: HashMap<&'a str, f64>,
}

impl<'a> View<'a> {
    pub fn new(obs: &Observation<'a>) -> Self {
        Self {
            world: obs.world,
            world_from_base: iso(obs.robot.world_from_base.as_ref()),
            bodies: obs
                .world
                .bodies
                .iter()
                .map(|b| (b.name.as_str(), b))
                .collect(),
            artics: obs
                .world
                .articulations
                .iter()
                .map(|a| (a.name.as_str(), a.position))
                .collect(),
        }
    }

    /// World pose of body `name` (identity when unknown).
    pub fn pose(&self, name: &str) -> Isometry3<f64> {
        iso(self
            .bodies
            .get(name)
            .and_then(|b| b.world_from_body.as_ref()))
    }

    /// World position of body `name`.
    pub fn pos(&self, name: &str) -> Vector3<f64> {
        self.pose(name).translation.vector
    }

    /// Articulation coordinate `name` (`door`, `cart/x`), 0 when unknown.
    pub fn artic(&self, name: &str) -> f64 {
        self.artics.get(name).copied().unwrap_or(0.0)
    }

    /// Whether robot `robot` holds `body` with any hand.
    pub fn held_by(&self, robot: usize, body: &str) -> bool {
        self.world
            .grasps
            .iter()
            .any(|g| g.robot_index as usize == robot && g.body == body)
    }

    /// Whether robot `robot` holds `body` with hand `side` (0 left, 1 right).
    pub fn held_with(&self, robot: usize, side: usize, body: &str) -> bool {
        let hand = if side == 0 { "left" } else { "right" };
        self.world
            .grasps
            .iter()
            .any(|g| g.robot_index as usize == robot && g.body == body && g.hand == hand)
    }

    /// Whether anybody holds `body`.
    pub fn held(&self, body: &str) -> bool {
        self.world.grasps.iter().any(|g| g.body == body)
    }

    /// Base yaw in the world (rad).
    pub fn base_yaw(&self) -> f64 {
        yaw_of(&self.world_from_base.rotation)
    }
}

/// Yaw of a rotation (rad).
pub(crate) fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    let x = q * Vector3::x();
    x.y.atan2(x.x)
}
