"""Plays a recorded robot's applied commands back as a policy: the action for each target tick
is the 78-D command the recording applied at that tick (the robot holds after the last one).

    mate-policy examples/replay_policy.py:ReplayPolicy episodes/<episode>.mcap 1 --robot 1 ...

Reads the recording with the `mcap` and `mcap-protobuf-support` packages.
"""

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from mate_client import ACTION_DIM, Policy
from mate_client.layout import (
    ACTION_BASE_HEIGHT,
    ACTION_BODY_TARGET,
    ACTION_BODY_VELOCITY,
    ACTION_HANDS,
)


def action78(cmd) -> np.ndarray:
    a = np.zeros(ACTION_DIM, np.float32)
    a[0:3] = [cmd.base_vx_mps, cmd.base_vy_mps, cmd.base_yaw_rate_radps]
    a[ACTION_BASE_HEIGHT] = cmd.base_height_m
    a[4:6] = [cmd.torso_roll_rad, cmd.torso_pitch_rad]
    a[ACTION_BODY_TARGET] = list(cmd.body_target_rad)
    a[ACTION_BODY_VELOCITY] = list(cmd.body_velocity_radps)
    a[ACTION_HANDS] = list(cmd.hand_target_rad)
    return a


class ReplayPolicy(Policy):
    def __init__(self, path, robot):
        self.actions = {}
        topic = f"/robot/{int(robot)}/state"
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, _, _, state in reader.iter_decoded_messages(topics=[topic]):
                if state.HasField("applied_command"):
                    self.actions[state.tick] = action78(state.applied_command)
        self.last = None

    def act(self, obs):
        a = self.actions.get(obs.target_tick)
        if a is not None:
            self.last = a
        return self.last if self.last is not None else obs.hold()
