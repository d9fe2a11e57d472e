"""The trained MLP as a `mate_client.Policy`, for `mate-policy` and `mate eval --policy cmd:…`:

    mate eval --task bottle-handoff --no-image --partners episodes/ --policy \\
      "cmd:mate-policy mate_train.policy:MlpPolicy model.npz {endpoint} {session} --robot {robot} --session {session} --connect {endpoint}"

(with `python/` on `PYTHONPATH`). The observation carries the robot's own 46-D state; the
partner-conditioned part of the input (the objects' and articulations' positions, the partner's
base pose) is what the dataset's `partner.*` columns hold, so the policy reads it from the mesh
the same way the recorder does: the authority's `world/state` and the partner's
`robot/{p}/state`, each through a ring of one (the newest sample), matched to the observation's
tick. The partner is the lowest-indexed other robot, as in `mate export`.
"""

from __future__ import annotations

import time

import numpy as np
import zenoh

from mate_client import Policy, protocol
from mate_client.runner import zenoh_config
from mate_train import data
from mate_train.mlp import Model

WorldState = protocol.message("WorldState")
RobotState = protocol.message("RobotState")
OBJECT_KIND = 2  # mate.v1.BodyKind.BODY_KIND_OBJECT
# How long an observation waits for the world state of its own tick before it takes the newest
# one there is (the two come over different links).
SCENE_WAIT_SECS = 0.05


def scene_of(world, widths: dict) -> tuple[np.ndarray, np.ndarray]:
    """Objects' positions and articulation positions of a WorldState, zero-padded to `widths`
    (as `mate export` pads them to the widest scene of the dataset)."""
    objects = np.zeros(widths["objects"], np.float32)
    values = []
    for b in world.bodies:
        if b.kind == OBJECT_KIND:
            p = b.world_from_body.position_m
            values.extend([p.x, p.y, p.z])
    values = values[: len(objects)]
    objects[: len(values)] = values
    articulations = np.zeros(widths["articulations"], np.float32)
    positions = [a.position for a in world.articulations][: len(articulations)]
    articulations[: len(positions)] = positions
    return objects, articulations


def pose_of(state) -> np.ndarray:
    """(x, y, z, qw, qx, qy, qz) of a RobotState's base, as `partner.base_pose`."""
    if not state.HasField("world_from_base"):
        return np.zeros(data.PARTNER_POSE_DIM, np.float32)
    pose = state.world_from_base
    p = pose.position_m
    if pose.HasField("orientation"):
        q = pose.orientation
        quat = [q.w, q.x, q.y, q.z]
    else:
        quat = [1.0, 0.0, 0.0, 0.0]
    return np.asarray([p.x, p.y, p.z, *quat], np.float32)


class Latest:
    """The newest sample of one key, decoded on demand."""

    def __init__(self, z, key: str, message):
        self.subscriber = z.declare_subscriber(key, zenoh.handlers.RingChannel(1))
        self.message = message
        self.value = None

    def newest(self, tick: int, wait_secs: float):
        """The newest message, waiting up to `wait_secs` for one of `tick` or later."""
        deadline = time.monotonic() + wait_secs
        while True:
            sample = self.subscriber.try_recv()
            if sample is not None:
                self.value = self.message.FromString(sample.payload.to_bytes())
            if self.value is not None and self.value.tick >= tick:
                return self.value
            if time.monotonic() >= deadline:
                return self.value
            time.sleep(0.0005)


class MlpPolicy(Policy):
    """`MlpPolicy(model.npz, endpoint, session)`: answers each observation with the model's
    action chunk for it."""

    def __init__(self, model_path: str, endpoint: str, session: str = "eval"):
        self.model = Model.load(model_path)
        self.widths = self.model.meta["widths"]
        self.fps = float(self.model.meta["fps"])
        self.endpoint = endpoint
        self.session = session
        self.z = zenoh.open(zenoh_config(connect=[endpoint]))
        self.world = Latest(self.z, f"{protocol.ROOT}/{session}/world/state", WorldState)
        self.partner = None

    def reset(self, instruction: str) -> None:
        pass

    def features(self, obs) -> np.ndarray:
        if self.partner is None:
            p = 1 if obs.robot == 0 else 0
            self.partner = Latest(
                self.z, f"{protocol.ROOT}/{self.session}/robot/{p}/state", RobotState
            )
        world = self.world.newest(obs.tick, SCENE_WAIT_SECS)
        partner = self.partner.newest(obs.tick, SCENE_WAIT_SECS)
        if world is None:
            objects = np.zeros(self.widths["objects"], np.float32)
            articulations = np.zeros(self.widths["articulations"], np.float32)
        else:
            objects, articulations = scene_of(world, self.widths)
        pose = pose_of(partner) if partner is not None else np.zeros(data.PARTNER_POSE_DIM)
        return data.feature_vector(
            np.asarray(obs.state, np.float32)[None, :],
            objects[None, :],
            articulations[None, :],
            np.asarray(pose, np.float32)[None, :],
            np.asarray([[obs.tick / self.fps]], np.float32),
        )

    def act(self, obs):
        return self.model.predict(self.features(obs))[0]

    def __del__(self):
        try:
            self.z.close()
        except Exception:
            pass
