"""The zero policy: every action is all zeros (the lower bound of `mate eval`).

    mate-policy examples/zero_policy.py:ZeroPolicy --robot 1 --session demo --connect tcp/127.0.0.1:7447
"""

import numpy as np

from mate_client import ACTION_DIM, Policy


class ZeroPolicy(Policy):
    def act(self, obs):
        return np.zeros(ACTION_DIM, np.float32)
