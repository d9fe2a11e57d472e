"""A LeRobot policy (`PreTrainedPolicy.select_action`, e.g. ACT or Diffusion Policy trained by
`lerobot-train` on a `mate export` dataset) served to a robot.

    pip install 'mate-client[lerobot]'
    mate-policy examples/lerobot_policy.py:LeRobotPolicy outputs/train/act/checkpoints/last/pretrained_model \
        --robot 1 --session demo --connect tcp/127.0.0.1:7447

It runs the checkpoint as `lerobot-eval` does: the saved pre-processor (batching, device,
normalization by the dataset's statistics) before `select_action`, the saved post-processor
(unnormalization) after it. LeRobot's policies keep their own action queue (they execute a chunk
step by step), so each call answers one action.

The observation keys are the export's: `observation.state` (46-D), and for a policy trained on
images every `observation.images.<camera>_left` / `_right` feature it declares, cut from the
observation's side-by-side stereo frame (left and right half) and resized to the feature's shape.
The mesh serves one camera (`mate eval` without `--no-image`), so the camera name of the training
export does not matter, only the eye. An observation without a frame (the first ticks of an
episode, before the renderer's first frame) gets the last frame seen, black before any.
"""

import sys

import numpy as np

from mate_client import Policy


class LeRobotPolicy(Policy):
    def __init__(self, path, device="cpu"):
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        config = PreTrainedConfig.from_pretrained(path)
        config.device = device
        self.torch = torch
        self.policy = get_policy_class(config.type).from_pretrained(path, config=config)
        self.policy.to(device).eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config,
            pretrained_path=path,
            preprocessor_overrides={"device_processor": {"device": device}},
        )
        # (key, eye, height, width) of every image input.
        self.images = [
            (key, "right" if key.endswith("_right") else "left", f.shape[1], f.shape[2])
            for key, f in config.input_features.items()
            if key.startswith("observation.image")
        ]
        self.instruction = ""
        # The image inputs of the last observation that had a frame, and how many had none.
        self.last_images = {}
        self.missing_frames = 0

    def reset(self, instruction):
        self.policy.reset()
        self.instruction = instruction
        self.last_images = {}

    def inputs(self, obs):
        """The observation as LeRobot's batch of one (before the pre-processor)."""
        torch = self.torch
        batch = {
            "observation.state": torch.from_numpy(obs.state).float().unsqueeze(0),
            "task": [self.instruction],
        }
        if not self.images:
            return batch
        if obs.image is None:
            # No frame yet (the renderer's first frame of an episode comes after its first
            # ticks) or none at all (`--no-image`): the last frame seen, black before any.
            self.missing_frames += 1
            if self.missing_frames == 1:
                print(
                    "lerobot_policy: an observation without a camera frame "
                    f"({'the last frame is reused' if self.last_images else 'black until the first'};"
                    " a policy trained on images needs `mate eval` without --no-image)",
                    file=sys.stderr,
                )
            for key, _eye, height, width in self.images:
                batch[key] = self.last_images.get(key, torch.zeros(1, 3, height, width))
            return batch
        from PIL import Image as PilImage

        frame = obs.image.decode()
        if frame.ndim == 2:
            frame = np.repeat(frame[:, :, None], 3, axis=2)
        half = frame.shape[1] // 2
        eyes = {"left": frame[:, :half], "right": frame[:, half:]}
        for key, eye, height, width in self.images:
            resized = PilImage.fromarray(eyes[eye]).resize((width, height), PilImage.BILINEAR)
            rgb = np.asarray(resized, np.float32) / 255.0
            batch[key] = torch.from_numpy(rgb).permute(2, 0, 1).unsqueeze(0)
            self.last_images[key] = batch[key]
        return batch

    def act(self, obs):
        torch = self.torch
        batch = self.preprocessor(self.inputs(obs))
        with torch.inference_mode():
            action = self.policy.select_action(batch)
        action = self.postprocessor(action)
        return action.squeeze(0).cpu().numpy()
