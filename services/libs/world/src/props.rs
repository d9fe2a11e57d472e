//! Scene props shared by every world: fixed boxes and free box objects, built the same way (and
//! drawing the same random numbers in the same order) whichever robots stand among them.

use mate_rng::SplitMix64;
use mate_scene::{SceneObject, SceneStatic};
use rapier3d::prelude::*;

/// Inserts a fixed box; `groups` restricts what it collides with (`None`: everything).
pub(crate) fn insert_static(
    physics: &mut PhysicsWorld,
    s: &SceneStatic,
    user_data: u128,
    groups: Option<InteractionGroups>,
) {
    let [hx, hy, hz] = s.half_extents_m.map(|v| v as f32);
    let [cx, cy, cz] = s.center_m.map(|v| v as f32);
    let body = physics.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(cx, cy, cz)));
    let mut collider = ColliderBuilder::cuboid(hx, hy, hz)
        .friction(0.8)
        .user_data(user_data);
    if let Some(groups) = groups {
        collider = collider.collision_groups(groups);
    }
    physics
        .colliders
        .insert_with_parent(collider, body, &mut physics.bodies);
}

/// Inserts a free box object at its scene position plus a seeded offset in x and y (two draws
/// from `rng`, x first: part of the seed contract).
pub(crate) fn insert_object(
    physics: &mut PhysicsWorld,
    o: &SceneObject,
    rng: &mut SplitMix64,
    user_data: u128,
    groups: Option<InteractionGroups>,
) -> RigidBodyHandle {
    let dx = rng.symmetric(o.randomize_xy_m);
    let dy = rng.symmetric(o.randomize_xy_m);
    let [hx, hy, hz] = o.half_extents_m.map(|v| v as f32);
    let p = Vector::new(
        (o.position_m[0] + dx) as f32,
        (o.position_m[1] + dy) as f32,
        o.position_m[2] as f32,
    );
    let body = physics.insert_body(RigidBodyBuilder::dynamic().translation(p));
    let mut collider = ColliderBuilder::cuboid(hx, hy, hz)
        .mass(o.mass_kg as f32)
        .friction(o.friction as f32)
        .user_data(user_data);
    if let Some(groups) = groups {
        collider = collider.collision_groups(groups);
    }
    physics
        .colliders
        .insert_with_parent(collider, body, &mut physics.bodies);
    body
}

/// The pairs of entities touching after a step, each ordered `(a, b)` with `a < b`; contacts with
/// `floor`, pairs of one entity with itself, and colliders `entity` does not know are left out.
pub(crate) fn touching<E: Ord + Copy>(
    physics: &PhysicsWorld,
    entity: impl Fn(u128) -> Option<E>,
    floor: E,
) -> std::collections::BTreeSet<(E, E)> {
    let of = |h: ColliderHandle| physics.colliders.get(h).and_then(|c| entity(c.user_data));
    physics
        .narrow_phase
        .contact_pairs()
        .filter(|pair| pair.has_any_active_contact())
        .filter_map(|pair| Some((of(pair.collider1)?, of(pair.collider2)?)))
        .filter(|&(a, b)| a != floor && b != floor && a != b)
        .map(|(a, b)| if a <= b { (a, b) } else { (b, a) })
        .collect()
}

/// One contact event per pair that started (acquired) or stopped touching, acquisitions first,
/// each in pair order.
pub(crate) fn contact_changes<E: Ord + Copy>(
    before: &std::collections::BTreeSet<(E, E)>,
    now: &std::collections::BTreeSet<(E, E)>,
    mut event: impl FnMut(E, E, bool) -> crate::WorldEvent,
) -> Vec<crate::WorldEvent> {
    let acquired = now
        .difference(before)
        .map(|&(a, b)| event(a, b, true))
        .collect::<Vec<_>>();
    let released = before.difference(now).map(|&(a, b)| event(a, b, false));
    acquired
        .into_iter()
        .chain(released.collect::<Vec<_>>())
        .collect()
}
