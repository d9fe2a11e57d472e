"""MuJoCo beside `physics_bench`: the same robot file, the same scene, the same exercise, timed per
50 Hz tick, so that every rapier figure of the benchmark has a same-run MuJoCo reference.

usage: mujoco_tick.py --urdf G1.urdf --robot-file g1.toml --scene SCENE.toml [--robots N]
                      [--ticks 300] [--content whole|reduced] [--substeps 10] [--dt-secs 0.002]

The URDF is what `mate-urdf` writes from the robot file (`physics_bench` writes it); the robot
file itself gives what URDF does not carry: the SDK joint order, the standing posture and height,
and the PD gain hints. The model:

- every robot of the scene (or N on the benchmark's grid) at its spawn pose: the URDF's bodies
  under a free-floating pelvis held by a soft weld to a mocap body (the balance controller's job,
  as rapier's supported base does it), one position actuator per joint (kp from `pd_hint`,
  force limited by the joint's effort, the URDF's joint damping = the kd hint);
- `whole`: every joint free, every robot geom collides with the floor, statics, objects and other
  robots (never with its own robot); `reduced`: legs and waist welded, arms and hands free, robot
  geoms never touch the floor (rapier's reduced world: what the issue's 6.5x / 16x compared);
- the scene's floor, static boxes, free objects (boxes of their mass) and articulations (a door
  on a hinge, a cart on planar joints);
- per tick: the mocap pelvis moves by the command (0.3 m/s forward, 0.3 rad/s yaw), the arm
  targets swing and the hands open and close every 1.5 s (`bench.rs`'s exercise), then
  `substeps` x `mj_step` of `dt_secs`.

Prints one JSON object: medians of the tick's wall time (ms), the contacts and the model's size.
"""

import argparse
import json
import math
import statistics
import sys
import time
import tomllib

import mujoco

# Collision bits: robot i has bit i (robots up to 28), objects and fixtures bit 29, the floor and
# statics bit 30. A robot's geoms take every bit but their own: they touch other robots and the
# scene, never themselves.
OBJECT_BIT = 1 << 29
FLOOR_BIT = 1 << 30
ALL_BITS = (1 << 31) - 1
MAX_ROBOTS = 28

# The exercise's SDK indices (bench.rs): left/right shoulder pitch and elbow.
LEFT_SHOULDER_PITCH, RIGHT_SHOULDER_PITCH = 15, 22
LEFT_ELBOW, RIGHT_ELBOW = 18, 25
LEGS_AND_WAIST = range(0, 15)


def robot_joints(robot_file):
    """Joint specs of the robot file in SDK order: 29 body joints then 14 hand joints."""
    joints = robot_file["joints"]
    return [
        {
            "name": j["name"],
            "lower": j["limits"]["lower_rad"],
            "upper": j["limits"]["upper_rad"],
            "effort": j["limits"]["effort_n_m"],
            "default": j.get("default_rad", 0.0),
            "kp": j.get("pd_hint", {}).get("kp_n_m_per_rad", 20.0),
        }
        for j in joints
    ]


def yaw_quat(yaw):
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def spawns(scene, robots):
    """Spawn (x, y, yaw) of each robot: the scene's, or `robots` on physics_bench's grid."""
    if robots is None:
        return [(r["spawn_m"][0], r["spawn_m"][1], r.get("spawn_yaw_rad", 0.0)) for r in scene.get("robot", [])]
    return [(-2.0 + 1.2 * (i % 4), -3.0 + 1.5 * (i // 4), 0.0) for i in range(robots)]


def build(urdf_text, robot_file, scene, robots, content, dt_secs):
    joints = robot_joints(robot_file)
    standing_m = robot_file["robot"]["standing_base_height_m"]
    base_link = robot_file["robot"]["base_link"]
    # URDF has no floating joint: MuJoCo would weld and fuse the root. Keep every link a body so
    # the pelvis can float on its support.
    robot_spec = mujoco.MjSpec.from_string(
        urdf_text.replace(
            "</robot>",
            '<mujoco><compiler fusestatic="false" discardvisual="true" balanceinertia="true"/></mujoco></robot>',
        )
    )
    spec = mujoco.MjSpec()
    # Every robot is a copy of the one URDF body tree.
    spec.copy_during_attach = True
    spec.option.timestep = dt_secs
    # implicitfast integrates the joint damping (the kd hints) implicitly: the light finger links
    # stay stable at 2 ms, as MuJoCo's documentation recommends for position-controlled robots.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    world = spec.worldbody
    world.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[30, 30, 0.1], friction=[0.8, 0.005, 0.0001],
        contype=FLOOR_BIT, conaffinity=ALL_BITS if content == "whole" else OBJECT_BIT,
    )
    for s in scene.get("static", []):
        world.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, pos=s["center_m"], size=s["half_extents_m"],
            contype=FLOOR_BIT, conaffinity=ALL_BITS,
        )
    for o in scene.get("object", []):
        body = world.add_body(pos=o["position_m"])
        body.add_freejoint()
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=o["half_extents_m"], mass=o["mass_kg"],
            friction=[o.get("friction", 0.8), 0.005, 0.0001], contype=OBJECT_BIT, conaffinity=ALL_BITS,
        )
    for a in scene.get("articulation", []):
        body = world.add_body(pos=a["center_m"])
        if a.get("kind") == "revolute":
            hinge = a.get("hinge_m", a["center_m"])
            body.add_joint(
                type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                pos=[hinge[i] - a["center_m"][i] for i in range(3)],
                range=a.get("limits_rad", [0.0, 0.0]), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                damping=a.get("damping_n_m_s_per_rad", 1.0),
            )
        else:
            for axis in ([1, 0, 0], [0, 1, 0]):
                body.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, damping=1.0)
            body.add_joint(type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=1.0)
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=a["half_extents_m"], mass=a["mass_kg"],
            contype=OBJECT_BIT, conaffinity=ALL_BITS,
        )
    placed = spawns(scene, robots)
    if len(placed) > MAX_ROBOTS:
        sys.exit(f"at most {MAX_ROBOTS} robots (one collision bit each)")
    pelvis_of = []
    for i, (x, y, yaw) in enumerate(placed):
        prefix = f"r{i}/"
        frame = world.add_frame(pos=[x, y, standing_m], quat=yaw_quat(yaw))
        pelvis = frame.attach_body(robot_spec.worldbody.first_body(), prefix, "")
        pelvis.add_freejoint()
        world.add_body(name=f"{prefix}support", mocap=True, pos=[x, y, standing_m], quat=yaw_quat(yaw))
        weld = spec.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=f"{prefix}support", name2=f"{prefix}{base_link}",
        )
        # The pelvis sits on its support: anchor at the support's origin, no offset, same
        # orientation, full torque (MjSpec's default data is not MJCF's "relative pose at qpos0").
        weld.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0]
        # Soft: a 50 ms time constant, critically damped; contacts can still push the pelvis.
        weld.solref = [0.05, 1.0]
        pelvis_of.append(pelvis)
    for i in range(len(placed)):
        prefix = f"r{i}/"
        for k, j in enumerate(joints):
            name = prefix + j["name"]
            if content == "reduced" and k in LEGS_AND_WAIST:
                continue
            act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=j["kp"])
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-j["effort"], j["effort"]]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [j["lower"], j["upper"]]
    # Contact bits per robot, and the reduced content's welded legs: a joint deleted from the
    # spec makes its child rigid on its parent.
    for i, pelvis in enumerate(pelvis_of):
        bit = 1 << i
        affinity = ALL_BITS & ~bit
        if content == "reduced":
            affinity &= ~FLOOR_BIT
        for geom in pelvis.find_all(mujoco.mjtObj.mjOBJ_GEOM):
            geom.contype = bit
            geom.conaffinity = affinity
            geom.condim = 3
        for joint in pelvis.find_all(mujoco.mjtObj.mjOBJ_JOINT):
            if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
                # Reflected rotor inertia, as MuJoCo Menagerie's G1 has: without it the 1e-6 kg m2
                # finger links are stiff at 2 ms.
                joint.armature = 0.01
        if content == "reduced":
            for k in LEGS_AND_WAIST:
                joint = spec.joint(f"r{i}/{joints[k]['name']}")
                if joint is not None:
                    spec.delete(joint)
    model = spec.compile()
    return model, joints, placed, standing_m


def exercise_targets(joints, robot, t_secs, content):
    """bench.rs's exercise: arm swing, elbows bent, hands closing every other 1.5 s; the other
    joints at the standing posture."""
    q = [j["default"] for j in joints]
    swing = 0.5 * math.sin(t_secs + robot)
    q[LEFT_SHOULDER_PITCH] = swing
    q[RIGHT_SHOULDER_PITCH] = -swing
    q[LEFT_ELBOW] = 0.8
    q[RIGHT_ELBOW] = 0.8
    grip = 0.0 if int(t_secs / 1.5) % 2 == 0 else 1.0
    for h in range(14):
        q[29 + h] = (-1.0 if h < 7 else 1.0) * grip
    if content == "reduced":
        return q[15:]
    return q


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--urdf", required=True)
    p.add_argument("--robot-file", required=True)
    p.add_argument("--scene", required=True)
    p.add_argument("--robots", type=int, default=None)
    p.add_argument("--ticks", type=int, default=300)
    p.add_argument("--content", choices=["whole", "reduced"], default="whole")
    p.add_argument("--substeps", type=int, default=10)
    p.add_argument("--dt-secs", type=float, default=0.002)
    args = p.parse_args()
    with open(args.robot_file, "rb") as f:
        robot_file = tomllib.load(f)
    with open(args.scene, "rb") as f:
        scene = tomllib.load(f)
    with open(args.urdf) as f:
        urdf_text = f.read()
    model, joints, placed, standing_m = build(
        urdf_text, robot_file, scene, args.robots, args.content, args.dt_secs
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    period_secs = args.substeps * args.dt_secs
    poses = [[x, y, yaw] for x, y, yaw in placed]
    vx_mps, yaw_rate_radps = 0.3, 0.3
    per_robot = model.nu // max(1, len(placed))
    tick_ms, contacts, support_error_m = [], [], []
    pelvis_ids = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"r{r}/{robot_file['robot']['base_link']}")
        for r in range(len(placed))
    ]
    for n in range(args.ticks):
        t_secs = n * period_secs
        start = time.perf_counter_ns()
        for r, pose in enumerate(poses):
            pose[0] += vx_mps * math.cos(pose[2]) * period_secs
            pose[1] += vx_mps * math.sin(pose[2]) * period_secs
            pose[2] += yaw_rate_radps * period_secs
            data.mocap_pos[r] = [pose[0], pose[1], standing_m]
            data.mocap_quat[r] = yaw_quat(pose[2])
            data.ctrl[r * per_robot:(r + 1) * per_robot] = exercise_targets(joints, r, t_secs, args.content)
        for _ in range(args.substeps):
            mujoco.mj_step(model, data)
        tick_ms.append((time.perf_counter_ns() - start) / 1e6)
        contacts.append(data.ncon)
        # How far each pelvis is from its support target: the soft weld is doing its job when
        # this stays at centimetres.
        support_error_m.append(max(
            math.dist(data.xpos[b], data.mocap_pos[r]) for r, b in enumerate(pelvis_ids)
        ))
    finite = all(math.isfinite(v) for v in data.qpos)
    median_ms = statistics.median(tick_ms)
    print(json.dumps({
        "mujoco": mujoco.__version__,
        "content": args.content,
        "robots": len(placed),
        "ticks": args.ticks,
        "substeps": args.substeps,
        "dt_secs": args.dt_secs,
        "tick_ms": median_ms,
        "tick_ms_p90": sorted(tick_ms)[int(0.9 * (len(tick_ms) - 1))],
        "realtime_factor": period_secs * 1e3 / max(median_ms, 1e-9),
        "contacts": statistics.median(contacts),
        "support_error_m_max": max(support_error_m),
        "nq": int(model.nq), "nv": int(model.nv), "nu": int(model.nu), "ngeom": int(model.ngeom),
        "finite": finite,
    }))
    return 0 if finite else 1


if __name__ == "__main__":
    sys.exit(main())
