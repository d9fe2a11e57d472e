//! The base's support: what the G1's legs and feet do for its pelvis, as forces on the one
//! dynamic base body (decision 0043).
//!
//! Every substep, for every robot:
//! - **loads**: what the robot's arms carry reaches the base. The arms hang from placed mounts
//!   (decision 0042), so the solver ends their loads at the mount; they are measured instead,
//!   after each substep, from the solver's own impulses: the grasp joints' constraint impulses on
//!   the palms, the normal impulses of every contact on an arm or hand collider, and the arm
//!   links' weight. Summed to a force at the base's centre of mass and a moment about it, they
//!   reach the base through a first-order filter of [`LOAD_FILTER_SECS`]: applied one substep
//!   late and unfiltered, a held body heavier than the base (the 60 kg bed against a 27 kg base)
//!   makes the exchange grow by the mass ratio every substep. The contact and grasp part is
//!   capped at what two arms can hold ([`ARM_MAX_FORCE_N`] each).
//! - **reaction at the feet**: the horizontal part of those loads and of the contacts on the base
//!   itself (a partner's push) is held at the feet, so the feet's reaction adds its moment about
//!   the centre of mass (height × force): a push at the hands tips the robot about its feet, not
//!   about its pelvis.
//! - **traction**: the planar velocity servo (the balance controller's stepping, not modelled
//!   step by step) pushes with at most [`TRACTION_FRICTION`] × the robot's weight; a load past
//!   it makes the robot yield.
//! - **lift**: a velocity servo towards the commanded height, force-limited, carrying the
//!   vertical loads (the base itself is weightless: the legs carry it).
//! - **balance**: roll and pitch are free. A velocity servo turns the base upright, and its moment
//!   is what the feet can give: the robot's weight at a centre of pressure inside the support
//!   region, the bounding box of both feet's soles in the heading frame. The region is measured
//!   from the centre of mass displaced by the lean (height × the tilt of the body's up axis): an
//!   inverted pendulum, so a robot tilted past the region's edge cannot come back, and the
//!   moment tips it further until the fall check (tilt past 0.6 rad) ends the episode.
//! - **yaw**: a velocity servo limited in angular acceleration, as before, from the yaw rate
//!   before the substep's torques (the base's inertia is not diagonal in the world frame, so a
//!   roll or pitch torque also turns it about z).
//!
//! A fallen robot is held where it fell: the episode has ended (`RobotFell`), and its support
//! stops, its base kept still.

use super::Entity;
use super::robot::Robot;
use rapier3d::prelude::*;

/// How a robot's base is supported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SupportModel {
    /// The base is held level (roll and pitch locked) by a virtual wrench towards the commanded
    /// height, planar velocity and yaw rate, up to 500 N; the arms' loads end at their mounts.
    /// Robots cannot tilt or fall (the world before decision 0043, kept as a baseline).
    Level,
    /// The base feels its loads, tilts and falls (the module documentation above): what the
    /// feet can hold, not a wrench. The default.
    #[default]
    Balancing,
}

/// Horizontal force limit of the level support (N).
const LEVEL_MAX_BASE_FORCE_N: f32 = 500.0;

/// Largest force one arm passes to the base (N), about the G1 arm's rated payload (3 kg). The
/// arms hang from placed mounts, so nothing bounds what their contacts and grasps measure the way
/// a real arm's joints yield: a hand started inside a latched door measured 47 N, a carried
/// bottle dragged along a table 60 N, and the spikes more. At 50 N the handoff's carrier still
/// fell on 1 of 10 seeds.
const ARM_MAX_FORCE_N: f32 = 30.0;

/// Time constant of the arm-load filter (s).
pub(super) const LOAD_FILTER_SECS: f32 = 0.1;
/// Friction coefficient of the feet on the floor: the support's horizontal force limit as a
/// fraction of the robot's weight.
pub(super) const TRACTION_FRICTION: f32 = 0.8;
/// Largest vertical support force (N).
const MAX_LIFT_FORCE_N: f32 = 800.0;
/// Largest yaw acceleration of the base support (rad/s²).
const MAX_YAW_ACCEL_RADPS2: f32 = 6.0;
/// Rate at which the balance servo turns the base towards its target lean (1/s).
const UPRIGHT_RATE_PER_SEC: f32 = 8.0;
/// Largest lean the balance controller takes into a load (rad).
const MAX_LEAN_RAD: f32 = 0.12;
const GRAVITY_MPS2: f32 = 9.81;

/// A load on the base: a force at its centre of mass and a moment about it, world frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Load {
    pub force_n: Vector,
    pub torque_n_m: Vector,
    /// The horizontal force held at the feet (the arms' and the base's contacts), N.
    pub held_at_feet_n: Vector,
    /// The moment about the centre of mass of the contacts on the base itself (N·m): the solver
    /// applies them, the balance controller leans against them.
    pub base_torque_n_m: Vector,
    /// The horizontal force of the last substep's contacts on the base itself (N), unfiltered:
    /// the solver applied their moment about the centre of mass at once, so the feet's reaction
    /// to them follows one substep later, not through the arms' filter (filtered, a gait foot
    /// kicking a crate tipped its robot: the solver's moment came at once, the reaction 0.1 s
    /// later).
    pub base_held_n: Vector,
}

/// The lift's impulse over `dt` seconds for a base of `mass_kg` at height `z_m` rising at
/// `vz_mps`: a velocity servo towards `height_m`, carrying `carried_n_s` of load impulse on top,
/// force-limited (both support models).
fn lift_impulse(
    mass_kg: f32,
    height_m: f64,
    z_m: f32,
    vz_mps: f32,
    carried_n_s: f32,
    dt: f32,
) -> f32 {
    let vz_target = (4.0 * (height_m as f32 - z_m)).clamp(-0.5, 0.5);
    let max = MAX_LIFT_FORCE_N * dt;
    (mass_kg * (vz_target - vz_mps) - carried_n_s).clamp(-max, max)
}

/// The yaw rate after a substep of `dt` seconds from `wz_radps` towards `command_radps`,
/// limited in angular acceleration (both support models).
fn yaw_rate_after(wz_radps: f32, command_radps: f64, dt: f32) -> f32 {
    let max_dw = MAX_YAW_ACCEL_RADPS2 * dt;
    wz_radps + (command_radps as f32 - wz_radps).clamp(-max_dw, max_dw)
}

/// One substep's measured loads per robot: impulses (N·s) and their moments (N·m·s).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Measured {
    impulse: Vector,
    moment: Vector,
    held_at_feet: Vector,
    base_moment: Vector,
    base_held: Vector,
    /// The arms' contact and grasp impulses (their weight apart), before the arm cap.
    arm_impulse: Vector,
    arm_moment: Vector,
}

impl Measured {
    fn add(&mut self, impulse: Vector, at: Vector, com: Vector) {
        self.impulse += impulse;
        self.moment += (at - com).cross(impulse);
    }

    fn add_arm(&mut self, impulse: Vector, at: Vector, com: Vector) {
        self.arm_impulse += impulse;
        self.arm_moment += (at - com).cross(impulse);
    }

    /// Adds the arms' contact and grasp impulses, at most what two arms can hold over `dt`.
    fn close(&mut self, dt: f32) {
        let cap = 2.0 * ARM_MAX_FORCE_N * dt;
        let len = self.arm_impulse.length();
        let k = if len > cap { cap / len } else { 1.0 };
        self.impulse += self.arm_impulse * k;
        self.moment += self.arm_moment * k;
        self.held_at_feet += Vector::new(self.arm_impulse.x, self.arm_impulse.y, 0.0) * k;
    }
}

/// Measures, after a substep of `dt` seconds, the loads each robot's arms carry and the
/// horizontal pushes on its base, from the solver's contact and grasp-joint impulses and the arm
/// links' weight. `on_arm[l]`: model link `l` is on an arm.
pub(super) fn measure(
    physics: &PhysicsWorld,
    robots: &[Robot],
    on_arm: &[bool],
    gravity: Vector,
    dt: f32,
) -> Vec<Measured> {
    let com: Vec<Vector> = robots
        .iter()
        .map(|r| {
            physics
                .bodies
                .get(r.base)
                .map_or(Vector::ZERO, |b| b.center_of_mass())
        })
        .collect();
    let mut out = vec![Measured::default(); robots.len()];
    let of = |h: ColliderHandle| {
        physics
            .colliders
            .get(h)
            .and_then(|c| super::untag(c.user_data))
    };
    for pair in physics.narrow_phase.contact_pairs() {
        if !pair.has_any_active_contact() {
            continue;
        }
        // The contact impulse pushes collider 1 along -normal and collider 2 along +normal.
        for (handle, sign) in [(pair.collider1, -1.0f32), (pair.collider2, 1.0)] {
            let Some(Entity::Robot(r, link)) = of(handle) else {
                continue;
            };
            let Some(m) = out.get_mut(r) else { continue };
            for manifold in pair.solver_manifolds() {
                let total: f32 = manifold.points.iter().map(|p| p.data.impulse).sum();
                let impulse = manifold.data.normal * (sign * total);
                let n = manifold.data.solver_contacts.len().max(1) as f32;
                let at = manifold
                    .data
                    .solver_contacts
                    .iter()
                    .map(|c| {
                        let (p1, p2) = manifold
                            .data
                            .solver_contact_world_points(c, &physics.bodies);
                        (p1 + p2) * 0.5
                    })
                    .sum::<Vector>()
                    / n;
                if on_arm.get(link).copied().unwrap_or(false) {
                    m.add_arm(impulse, at, com[r]);
                } else {
                    // On the base: the solver applied it already; the feet hold its
                    // horizontal part.
                    m.base_moment += (at - com[r]).cross(impulse);
                    m.base_held += Vector::new(impulse.x, impulse.y, 0.0);
                }
            }
        }
    }
    for (r, robot) in robots.iter().enumerate() {
        let m = &mut out[r];
        for hold in robot.grasps.iter().flatten() {
            let Some(joint) = physics.impulse_joints.get(hold.joint) else {
                continue;
            };
            let Some(palm) = physics.bodies.get(joint.body1()) else {
                continue;
            };
            // The joint's impulses are in its frame on body 1 (the palm), which receives +them.
            let frame = *palm.position() * joint.data.local_frame1;
            let lin = frame.rotation
                * Vector::new(joint.impulses[0], joint.impulses[1], joint.impulses[2]);
            let ang = frame.rotation
                * Vector::new(joint.impulses[3], joint.impulses[4], joint.impulses[5]);
            m.add_arm(lin, frame.translation, com[r]);
            m.arm_moment += ang;
        }
        for arm in &robot.arms {
            for j in &arm.joints {
                if let Some(b) = physics.bodies.get(j.body) {
                    m.add(gravity * (b.mass() * dt), b.center_of_mass(), com[r]);
                }
            }
        }
        m.close(dt);
    }
    out
}

impl Robot {
    /// Feeds one substep's measured loads (over `dt` seconds) into the load filter.
    pub(super) fn filter_loads(&mut self, measured: &Measured, dt: f32) {
        let a = dt / (LOAD_FILTER_SECS + dt);
        let load = &mut self.support_load;
        load.force_n += (measured.impulse / dt - load.force_n) * a;
        load.torque_n_m += (measured.moment / dt - load.torque_n_m) * a;
        load.held_at_feet_n += (measured.held_at_feet / dt - load.held_at_feet_n) * a;
        load.base_torque_n_m += (measured.base_moment / dt - load.base_torque_n_m) * a;
        load.base_held_n = measured.base_held / dt;
    }

    /// The support's forces on the base for one substep of `dt` seconds (see the module
    /// documentation) on `support`; `fallen`: the robot has fallen and is held where it is.
    pub(super) fn drive_base(
        &self,
        physics: &mut PhysicsWorld,
        dt: f32,
        support: SupportModel,
        fallen: bool,
    ) {
        if support == SupportModel::Level {
            self.drive_level(physics, dt);
            return;
        }
        let feet = self.sole_corners(physics);
        let Some(body) = physics.bodies.get_mut(self.base) else {
            return;
        };
        if fallen {
            body.set_linvel(Vector::ZERO, true);
            body.set_angvel(Vector::ZERO, true);
            return;
        }
        let weight_n = self.total_mass_kg * GRAVITY_MPS2;
        let m = self.base_mass_kg;
        let com = body.center_of_mass();
        let (yaw, _) = super::convert::yaw_and_tilt(body.rotation());
        let (s, c) = (yaw as f32).sin_cos();
        let to_heading = |v: Vector| Vector::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z);
        let from_heading = |v: Vector| Vector::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
        let load = self.support_load;
        // The velocities before this substep's impulses: the servos below feed the loads forward.
        let v = body.linvel();
        let w = body.angvel();

        // Loads from the arms, at the centre of mass.
        body.apply_impulse(load.force_n * dt, true);
        body.apply_torque_impulse(load.torque_n_m * dt, true);

        // Traction: the planar velocity servo, limited by friction.
        let cmd = &self.command;
        let v_target = from_heading(Vector::new(
            cmd.base_vx_mps as f32,
            cmd.base_vy_mps as f32,
            0.0,
        ));
        let mut planar = Vector::new(m * (v_target.x - v.x), m * (v_target.y - v.y), 0.0);
        let max_planar = TRACTION_FRICTION * weight_n * dt;
        if planar.length() > max_planar {
            planar *= max_planar / planar.length();
        }
        // Lift: a velocity servo towards the commanded height that also carries the vertical
        // loads, force-limited.
        let lift = lift_impulse(
            m,
            cmd.base_height_m,
            body.translation().z,
            v.z,
            load.force_n.z * dt,
            dt,
        );
        body.apply_impulse(Vector::new(planar.x, planar.y, lift), true);

        // The feet's reaction to the horizontal loads they hold, about the centre of mass.
        let floor_z = feet.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        let height_m = if floor_z.is_finite() {
            (com.z - floor_z).max(0.05)
        } else {
            0.05
        };
        let held = load.held_at_feet_n + load.base_held_n;
        let held_len = held.length();
        let held = if held_len > TRACTION_FRICTION * weight_n {
            held * (TRACTION_FRICTION * weight_n / held_len)
        } else {
            held
        };
        let reaction = Vector::new(0.0, 0.0, -height_m).cross(-held);
        body.apply_torque_impulse(reaction * dt, true);

        // Balance: roll and pitch rates towards the lean that holds the loads' moment with the
        // centre of pressure at the middle of the support region, within what the feet can give.
        let up = *body.rotation() * Vector::Z;
        let axis = Vector::Z.cross(up);
        let tilt_vec = if axis.length() > 1e-9 {
            axis.normalize() * up.z.clamp(-1.0, 1.0).acos()
        } else {
            Vector::ZERO
        };
        // The support region about the centre of mass (heading frame), and its middle.
        let (mut lo, mut hi) = (
            Vector::splat(f32::INFINITY),
            Vector::splat(f32::NEG_INFINITY),
        );
        for p in &feet {
            let rel = to_heading(*p - com);
            lo = lo.min(rel);
            hi = hi.max(rel);
        }
        let region = lo.x.is_finite() && hi.x.is_finite();
        let held_moment = to_heading(-(load.torque_n_m + load.base_torque_n_m + reaction));
        let lean_target = if region {
            // τx = W·(cy − gy), τy = −W·(cx − gx): the centre of mass displaced to g holds the
            // moment with the centre of pressure c at the region's middle.
            let mid = (lo + hi) * 0.5;
            let g = Vector::new(
                mid.x + held_moment.y / weight_n,
                mid.y - held_moment.x / weight_n,
                0.0,
            );
            let lean = g / height_m;
            let len = lean.length();
            if len > MAX_LEAN_RAD {
                lean * (MAX_LEAN_RAD / len)
            } else {
                lean
            }
        } else {
            Vector::ZERO
        };
        // A lean of the up axis by (ux, uy) is the tilt vector (−uy, ux).
        let tilt_target = from_heading(Vector::new(-lean_target.y, lean_target.x, 0.0));
        let w_target = -(tilt_vec - tilt_target) * UPRIGHT_RATE_PER_SEC;
        let dw = Vector::new(w_target.x - w.x, w_target.y - w.y, 0.0);
        let inertia = body
            .mass_properties()
            .effective_world_inv_inertia
            .inverse_unchecked();
        let wanted = inertia.mul_vec(dw) / dt - load.torque_n_m - reaction;
        // The centre of pressure's range about the centre of mass displaced by the lean.
        let lean = to_heading(Vector::new(up.x, up.y, 0.0)) * height_m;
        let (lo, hi) = (lo - lean, hi - lean);
        let wanted_h = to_heading(wanted);
        let (bx, by) = if region {
            let (x_lo, x_hi) = (weight_n * lo.y, weight_n * hi.y);
            let (y_lo, y_hi) = (-weight_n * hi.x, -weight_n * lo.x);
            (
                wanted_h.x.max(x_lo).min(x_hi),
                wanted_h.y.max(y_lo).min(y_hi),
            )
        } else {
            (0.0, 0.0)
        };
        let balance = from_heading(Vector::new(bx, by, 0.0));
        body.apply_torque_impulse(balance * dt, true);

        // Yaw: a velocity servo limited in angular acceleration, from the yaw rate before this
        // substep's torques (through the base's off-diagonal inertia they would also turn it
        // about z: a robot leaning into a handover turned 1 rad); roll and pitch keep what the
        // impulses above gave them.
        let wz = yaw_rate_after(w.z, cmd.base_yaw_rate_radps, dt);
        let now = body.angvel();
        body.set_angvel(Vector::new(now.x, now.y, wz), true);
    }

    /// The level support for one substep of `dt` seconds ([`SupportModel::Level`]).
    fn drive_level(&self, physics: &mut PhysicsWorld, dt: f32) {
        let Some(body) = physics.bodies.get_mut(self.base) else {
            return;
        };
        let (yaw, tilt) = super::convert::yaw_and_tilt(body.rotation());
        let (s, c) = yaw.sin_cos();
        let cmd = &self.command;
        let vx = (c * cmd.base_vx_mps - s * cmd.base_vy_mps) as f32;
        let vy = (s * cmd.base_vx_mps + c * cmd.base_vy_mps) as f32;
        let v = body.linvel();
        let m = self.base_mass_kg;
        let max_h = LEVEL_MAX_BASE_FORCE_N * dt;
        let ix = (m * (vx - v.x)).clamp(-max_h, max_h);
        let iy = (m * (vy - v.y)).clamp(-max_h, max_h);
        // Height: a velocity servo towards the commanded height, force-limited.
        let iz = lift_impulse(m, cmd.base_height_m, body.translation().z, v.z, 0.0, dt);
        body.apply_impulse(Vector::new(ix, iy, iz), true);
        // Yaw: a velocity servo limited in angular acceleration. Roll and pitch stay zero: the
        // balance controller keeps the pelvis level. (A torque impulse scaled by the principal
        // moment about z was wrong here: the base's principal frame is not aligned with z, and
        // with roll and pitch locked the yaw response had the opposite sign and 7× the size of
        // the command, spinning and tipping walking robots. Regression test
        // `yaw_rate_follows_the_command`.)
        let wz = yaw_rate_after(body.angvel().z, cmd.base_yaw_rate_radps, dt);
        body.set_angvel(Vector::new(0.0, 0.0, wz), true);
        if tilt > 1e-6 {
            body.set_rotation(Rotation::from_rotation_z(yaw as f32), true);
        }
    }

    /// The bottom corners of both feet's sole boxes, world frame (empty without foot boxes).
    fn sole_corners(&self, physics: &PhysicsWorld) -> Vec<Vector> {
        let mut out = Vec::with_capacity(8);
        for h in &self.foot_colliders {
            let Some(c) = physics.colliders.get(*h) else {
                continue;
            };
            let Some(cuboid) = c.shape().as_cuboid() else {
                continue;
            };
            let e = cuboid.half_extents;
            for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                out.push(*c.position() * Vector::new(sx * e.x, sy * e.y, -e.z));
            }
        }
        out
    }
}
