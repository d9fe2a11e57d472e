"""The `Policy` a user implements and the `Observation` it is given."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from mate_client import layout


@dataclass
class Image:
    """The robot's egocentric camera frame (side-by-side stereo for `head_stereo`)."""

    tick: int
    camera: str
    format: str  # "jpeg", "png" or "mono8"
    width: int
    height: int
    data: bytes

    def decode(self) -> np.ndarray:
        """The frame as an H x W x 3 uint8 array (needs Pillow for JPEG and PNG)."""
        if self.format == "mono8":
            return np.frombuffer(self.data, np.uint8).reshape(self.height, self.width)
        import io

        from PIL import Image as PilImage  # optional dependency

        return np.asarray(PilImage.open(io.BytesIO(self.data)).convert("RGB"))


@dataclass
class Observation:
    """What the gateway tells the policy for one tick."""

    episode_id: str
    robot: int
    tick: int
    """The tick whose state this is."""
    target_tick: int
    """The tick the answer is for (the first step of a chunk)."""
    instruction: str
    role: str
    task: str
    state: np.ndarray
    """46 float32 values (layout.STATE_*)."""
    image: Optional[Image]
    seq: int
    """The observation's number in its episode; answers quote it."""

    def hold(self) -> np.ndarray:
        """The 78-D action that holds the robot where it is: zero base velocity, the standing
        pelvis height, every joint target at its current position."""
        action = np.zeros(layout.ACTION_DIM, np.float32)
        action[layout.ACTION_BASE_HEIGHT] = layout.STANDING_BASE_HEIGHT_M
        action[layout.ACTION_BODY_TARGET] = self.state[layout.STATE_BODY]
        action[layout.ACTION_HANDS] = self.state[layout.STATE_HANDS]
        return action


class Policy:
    """Subclass and implement `act`; `reset` is called at the start of every episode."""

    def reset(self, instruction: str) -> None:
        """A new episode begins; `instruction` is the robot's task instruction."""

    def act(self, obs: Observation) -> np.ndarray:
        """One 78-D action for `obs.target_tick`, or a (T, 78) chunk for T ticks from it."""
        raise NotImplementedError
