"""Reference sampler for datasets exported by `mate export`: draws training window starts by the
EAIS plan in the dataset's `meta/eais.json` (each start `index` appears `multiplicity` times per
epoch), or uniformly over the uniform plan's starts for the ablation.

    from mate_sampler import EaisWindowSampler
    sampler = EaisWindowSampler("path/to/dataset", mode="eais", seed=0)
    loader = torch.utils.data.DataLoader(lerobot_dataset, sampler=sampler, batch_size=32)

`meta/eais.json` lists, per exported episode, `windows` and `uniform_windows` as
`[index, multiplicity, weight]` with `index` a global dataset frame index (LeRobot's `index`
column), so the sampler's items index a `LeRobotDataset` directly. `episodes` restricts the draw
to some episode indices (e.g. the `train` split of `meta/info.json`, see `split_episodes`).
"""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Iterator, Sequence

try:  # The sampler is a torch Sampler where torch is installed; the plan logic needs no torch.
    from torch.utils.data import Sampler as _Base
except ImportError:  # pragma: no cover - exercised only without torch
    _Base = object


def load_plan(root: str | Path) -> dict:
    """The dataset's `meta/eais.json`."""
    return json.loads((Path(root) / "meta" / "eais.json").read_text())


def split_episodes(root: str | Path, split: str) -> list[int]:
    """Episode indices of `split` ("train", "val", "test") from `meta/info.json`'s `splits`:
    `"a:b"` as LeRobot writes it, or `"a:b,c:d"` once `mate export --append` has added episodes
    after others (an episode's split never changes, so a split may hold several ranges)."""
    info = json.loads((Path(root) / "meta" / "info.json").read_text())
    spec = info.get("splits", {}).get(split)
    if spec is None:
        return []
    out: list[int] = []
    for part in spec.split(","):
        start, end = (int(x) for x in part.split(":"))
        out.extend(range(start, end))
    return out


def plan_starts(plan: dict, mode: str = "eais", episodes: Sequence[int] | None = None) -> list[int]:
    """One epoch's window starts, each repeated by its multiplicity, in plan order."""
    if mode not in ("eais", "uniform"):
        raise ValueError(f"mode must be 'eais' or 'uniform', not {mode!r}")
    key = "windows" if mode == "eais" else "uniform_windows"
    wanted = None if episodes is None else set(episodes)
    starts: list[int] = []
    for entry in plan["episodes"]:
        if wanted is not None and entry["episode_index"] not in wanted:
            continue
        for index, multiplicity, _weight in entry[key]:
            starts.extend([int(index)] * int(multiplicity))
    return starts


class EaisWindowSampler(_Base):
    """Yields dataset indices of window starts: every start `multiplicity` times per epoch, in a
    seeded shuffled order that changes each epoch (call `set_epoch`, as with DistributedSampler)."""

    def __init__(
        self,
        root_or_plan: str | Path | dict,
        mode: str = "eais",
        episodes: Sequence[int] | None = None,
        seed: int = 0,
        shuffle: bool = True,
    ):
        plan = root_or_plan if isinstance(root_or_plan, dict) else load_plan(root_or_plan)
        self.starts = plan_starts(plan, mode, episodes)
        self.mode = mode
        self.seed = seed
        self.shuffle = shuffle
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.starts)

    def __iter__(self) -> Iterator[int]:
        order = list(self.starts)
        if self.shuffle:
            random.Random(self.seed * 1_000_003 + self.epoch).shuffle(order)
        return iter(order)
