"""Loads a URDF written by `mate robot urdf` with two third-party readers and checks it against
the expectations the Rust test passes in (tests: services/libs/urdf/tests/third_party.rs).

usage: check_urdf.py ROBOT.urdf EXPECT.json
EXPECT.json: {"links": n, "revolute": [{"name", "lower", "upper", "effort", "velocity"}...],
              "fixed": n, "mass_kg": total, "root_mass_kg": the base link's}
Prints one JSON line with what each reader saw; exits non-zero on any mismatch.
"""

import json
import sys

import mujoco
from urdf_parser_py.urdf import URDF


def main() -> int:
    urdf_path, expect_path = sys.argv[1], sys.argv[2]
    expect = json.load(open(expect_path))
    text = open(urdf_path).read()
    errors = []

    robot = URDF.from_xml_string(text)
    revolute = {j.name: j for j in robot.joints if j.type == "revolute"}
    fixed = [j for j in robot.joints if j.type == "fixed"]
    if len(robot.links) != expect["links"]:
        errors.append(f"urdf_parser_py: {len(robot.links)} links, expected {expect['links']}")
    if len(fixed) != expect["fixed"]:
        errors.append(f"urdf_parser_py: {len(fixed)} fixed joints, expected {expect['fixed']}")
    if len(revolute) != len(expect["revolute"]):
        errors.append(f"urdf_parser_py: {len(revolute)} revolute joints, expected {len(expect['revolute'])}")
    for e in expect["revolute"]:
        j = revolute.get(e["name"])
        if j is None:
            errors.append(f"urdf_parser_py: no joint {e['name']}")
            continue
        got = (j.limit.lower, j.limit.upper, j.limit.effort, j.limit.velocity)
        want = (e["lower"], e["upper"], e["effort"], e["velocity"])
        if any(abs(a - b) > 1e-12 for a, b in zip(got, want)):
            errors.append(f"urdf_parser_py: {e['name']} limits {got} != {want}")
    mass = sum(l.inertial.mass for l in robot.links if l.inertial is not None)
    if abs(mass - expect["mass_kg"]) > 1e-9:
        errors.append(f"urdf_parser_py: total mass {mass} != {expect['mass_kg']}")

    # MuJoCo compiles the URDF into a model: one hinge per revolute joint, fixed frames fused,
    # the root welded to the world (URDF has no floating joint), same total mass.
    model = mujoco.MjModel.from_xml_string(text)
    hinges = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    if sorted(hinges) != sorted(e["name"] for e in expect["revolute"]):
        errors.append(f"mujoco: joints {sorted(hinges)}")
    for e in expect["revolute"]:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, e["name"])
        lo, hi = model.jnt_range[jid]
        if abs(lo - e["lower"]) > 1e-6 or abs(hi - e["upper"]) > 1e-6:
            errors.append(f"mujoco: {e['name']} range {lo, hi} != {e['lower'], e['upper']}")
    # The root link, welded to the world and fused into it, leaves its mass out of body_mass.
    mj_mass = float(sum(model.body_mass))
    moving = expect["mass_kg"] - expect["root_mass_kg"]
    if abs(mj_mass - moving) > 1e-6:
        errors.append(f"mujoco: mass of the moving bodies {mj_mass} != {moving}")

    print(json.dumps({
        "urdf_parser_py": {"links": len(robot.links), "revolute": len(revolute), "fixed": len(fixed), "mass_kg": mass},
        "mujoco": {"version": mujoco.__version__, "njnt": int(model.njnt), "nbody": int(model.nbody), "ngeom": int(model.ngeom), "mass_kg": mj_mass},
        "errors": errors,
    }))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
