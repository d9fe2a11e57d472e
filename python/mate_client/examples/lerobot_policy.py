"""A LeRobot policy (`PreTrainedPolicy.select_action`, e.g. ACT or Diffusion Policy trained on a
`mate export` dataset) served to a robot. LeRobot's policies keep their own action queue (they
execute a chunk step by step), so each call answers one action.

    pip install 'mate-client[lerobot]'
    mate-policy examples/lerobot_policy.py:LeRobotPolicy outputs/train/act/checkpoints/last/pretrained_model \
        --robot 1 --session demo --connect tcp/127.0.0.1:7447

The observation keys are the export's (`observation.state`, and `observation.images.head` when
the policy was trained on images).
"""

import numpy as np

from mate_client import Policy


class LeRobotPolicy(Policy):
    def __init__(self, path, device="cpu"):
        import torch
        from lerobot.policies.factory import get_policy_class
        from lerobot.configs.policies import PreTrainedConfig

        config = PreTrainedConfig.from_pretrained(path)
        self.torch = torch
        self.policy = get_policy_class(config.type).from_pretrained(path)
        self.policy.to(device).eval()
        self.device = device
        self.wants_image = any(k.startswith("observation.image") for k in config.input_features)

    def reset(self, instruction):
        self.policy.reset()
        self.instruction = instruction

    def act(self, obs):
        torch = self.torch
        batch = {
            "observation.state": torch.from_numpy(obs.state).float().unsqueeze(0).to(self.device),
            "task": [self.instruction],
        }
        if self.wants_image and obs.image is not None:
            rgb = obs.image.decode().astype(np.float32) / 255.0
            batch["observation.images.head"] = (
                torch.from_numpy(rgb).permute(2, 0, 1).unsqueeze(0).to(self.device)
            )
        with torch.no_grad():
            action = self.policy.select_action(batch)
        return action.squeeze(0).cpu().numpy()
