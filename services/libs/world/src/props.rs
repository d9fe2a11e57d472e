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

/// What a pair of touching entities does over one tick: the published `Contact`'s point and
/// normal force.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Touch {
    /// A representative contact point, world frame (m): the mean of the solver contacts'
    /// points (each the midpoint of its two surface points) after the tick's last substep.
    pub point_m: [f64; 3],
    /// The sum of the pair's normal impulses over the tick's substeps (N·s); divided by the
    /// tick period it is the mean normal force.
    pub impulse_n_s: f64,
}

/// The touching pairs of the tick, keyed `(a, b)` with `a < b`.
pub(crate) type Touches<E> = std::collections::BTreeMap<(E, E), Touch>;

/// The pairs of entities touching after a substep, each ordered `(a, b)` with `a < b`, with that
/// substep's normal impulse; contacts with `floor`, pairs of one entity with itself, and
/// colliders `entity` does not know are left out. With `points` the representative point is
/// computed too (once per tick, after the last substep: it costs a pass over the solver
/// contacts).
pub(crate) fn touching<E: Ord + Copy>(
    physics: &PhysicsWorld,
    entity: impl Fn(u128) -> Option<E>,
    floor: E,
    points: bool,
) -> Touches<E> {
    let of = |h: ColliderHandle| physics.colliders.get(h).and_then(|c| entity(c.user_data));
    // Point sums and counts per pair, to average the points of every collider pair of it.
    let mut out: std::collections::BTreeMap<(E, E), (Touch, [f64; 3], usize)> =
        std::collections::BTreeMap::new();
    for pair in physics.narrow_phase.contact_pairs() {
        if !pair.has_any_active_contact() {
            continue;
        }
        let (Some(a), Some(b)) = (of(pair.collider1), of(pair.collider2)) else {
            continue;
        };
        if a == floor || b == floor || a == b {
            continue;
        }
        let key = if a <= b { (a, b) } else { (b, a) };
        let slot = out.entry(key).or_default();
        slot.0.impulse_n_s += f64::from(pair.total_impulse_magnitude());
        if points {
            for m in pair.solver_manifolds() {
                for c in &m.data.solver_contacts {
                    let (p1, p2) = m.data.solver_contact_world_points(c, &physics.bodies);
                    let mid = (p1 + p2) * 0.5;
                    for (sum, v) in slot.1.iter_mut().zip([mid.x, mid.y, mid.z]) {
                        *sum += f64::from(v);
                    }
                    slot.2 += 1;
                }
            }
            if slot.2 == 0 {
                // Active without solver contacts (not seen in practice): the midpoint of the
                // two colliders stands in.
                let at = |h: ColliderHandle| {
                    physics
                        .colliders
                        .get(h)
                        .map_or(Vector::ZERO, |c| c.position().translation)
                };
                let mid = (at(pair.collider1) + at(pair.collider2)) * 0.5;
                for (sum, v) in slot.1.iter_mut().zip([mid.x, mid.y, mid.z]) {
                    *sum += f64::from(v);
                }
                slot.2 += 1;
            }
        }
    }
    out.into_iter()
        .map(|(key, (mut touch, sum, n))| {
            if n > 0 {
                touch.point_m = sum.map(|v| v / n as f64);
            }
            (key, touch)
        })
        .collect()
}

/// Adds each pair's substep impulse to `into`, the tick's running sums.
pub(crate) fn add_impulses<E: Ord + Copy>(
    into: &mut std::collections::BTreeMap<(E, E), f64>,
    substep: &Touches<E>,
) {
    for (key, touch) in substep {
        *into.entry(*key).or_default() += touch.impulse_n_s;
    }
}

/// The tick's contacts: the pairs touching after the last substep (`last`, with their points),
/// each with the impulse it received over all of the tick's substeps.
pub(crate) fn tick_touches<E: Ord + Copy>(
    mut last: Touches<E>,
    earlier_impulses: &std::collections::BTreeMap<(E, E), f64>,
) -> Touches<E> {
    for (key, touch) in &mut last {
        touch.impulse_n_s += earlier_impulses.get(key).copied().unwrap_or(0.0);
    }
    last
}

/// The published contact of a pair: its names, point and mean normal force over `dt_secs`.
pub(crate) fn contact_message(
    (body_a, body_b): (String, String),
    touch: &Touch,
    dt_secs: f64,
) -> mate_proto::v1::Contact {
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    let [x, y, z] = touch.point_m.map(finite);
    mate_proto::v1::Contact {
        body_a,
        body_b,
        point_m: Some(mate_proto::domain::vec3(x, y, z)),
        normal_force_n: if dt_secs > 0.0 {
            finite(touch.impulse_n_s / dt_secs)
        } else {
            0.0
        },
    }
}

/// One contact event per pair that started (acquired) or stopped touching, acquisitions first,
/// each in pair order.
pub(crate) fn contact_changes<E: Ord + Copy>(
    before: &Touches<E>,
    now: &Touches<E>,
    mut event: impl FnMut(E, E, bool) -> crate::WorldEvent,
) -> Vec<crate::WorldEvent> {
    let acquired = now
        .keys()
        .filter(|k| !before.contains_key(k))
        .map(|&(a, b)| event(a, b, true))
        .collect::<Vec<_>>();
    let released = before
        .keys()
        .filter(|k| !now.contains_key(k))
        .map(|&(a, b)| event(a, b, false));
    acquired
        .into_iter()
        .chain(released.collect::<Vec<_>>())
        .collect()
}
