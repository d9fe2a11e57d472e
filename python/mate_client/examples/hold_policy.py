"""Holds the robot where it stands, answering with chunks of `steps` ticks (a policy that
exercises the action-chunk path).

    mate-policy examples/hold_policy.py:HoldPolicy 8 --robot 1 --session demo --connect tcp/127.0.0.1:7447
"""

import numpy as np

from mate_client import Policy


class HoldPolicy(Policy):
    def __init__(self, steps="1"):
        self.steps = int(steps)

    def act(self, obs):
        return np.tile(obs.hold(), (self.steps, 1))
