"""A dataset exported by `mate export` (LeRobot v2.1 or v3.0 layout) as numpy arrays: per frame
the policy's input features and the action, and action chunks for training.

The feature vector is the one `MlpPolicy` builds at evaluation time from the same sources:

    state (46) | partner.object_positions | partner.articulation_positions | partner.base_pose (7) | time (1)

`time` is the frame's `timestamp` (s since the episode's start); at evaluation it is the
observation's tick times the tick period, so a dataset must be exported at the tick rate (the
`mate export` default) for the two to agree.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STATE = "observation.state"
ACTION = "action"
OBJECTS = "partner.object_positions"
ARTICULATIONS = "partner.articulation_positions"
PARTNER_POSE = "partner.base_pose"
PARTNER_POSE_DIM = 7


def feature_vector(
    state: np.ndarray,
    objects: np.ndarray,
    articulations: np.ndarray,
    partner_pose: np.ndarray,
    time_secs: np.ndarray,
) -> np.ndarray:
    """Rows of features from rows of their parts (all 2-D, one row per frame; time (n, 1))."""
    return np.concatenate(
        [state, objects, articulations, partner_pose, time_secs], axis=1
    ).astype(np.float32)


@dataclass
class Frames:
    """Every frame of a dataset, in `index` order."""

    index: np.ndarray
    """LeRobot's global frame index (int64)."""
    episode: np.ndarray
    """`episode_index` per frame."""
    features: np.ndarray
    """(n, feature_dim) float32."""
    action: np.ndarray
    """(n, 78) float32."""
    stage: np.ndarray
    """`stage_index` per frame (the world's stage, for diagnostics)."""
    last_row: np.ndarray
    """Per frame, the row of its episode's last frame (chunks stop there)."""
    widths: dict
    """Widths of the scene parts: {"objects": w, "articulations": w}."""
    fps: float

    def rows_of(self, indices) -> np.ndarray:
        """Rows of global frame indices (as the EAIS plan names frames)."""
        indices = np.asarray(indices, np.int64)
        rows = np.searchsorted(self.index, indices)
        if np.any(rows >= len(self.index)) or np.any(self.index[rows] != indices):
            raise ValueError("an index of the plan is not a frame of the dataset")
        return rows

    def chunks(self, rows: np.ndarray, horizon: int) -> np.ndarray:
        """(len(rows), horizon, 78): the actions of each row and the `horizon - 1` after it; past
        its episode's last frame a chunk repeats that frame's action."""
        steps = rows[:, None] + np.arange(horizon)[None, :]
        steps = np.minimum(steps, self.last_row[rows][:, None])
        return self.action[steps]


def _vectors(table, name: str, rows: int) -> np.ndarray:
    """A fixed-size-list column as (rows, width) float32; width 0 when the column is absent."""
    if name not in table.column_names:
        return np.zeros((rows, 0), np.float32)
    column = table.column(name).combine_chunks()
    values = column.flatten().to_numpy(zero_copy_only=False).astype(np.float32)
    return values.reshape(rows, -1) if rows else values.reshape(0, 0)


def _scalars(table, name: str) -> np.ndarray:
    return table.column(name).to_numpy()


def load(root: str | Path, episodes=None) -> Frames:
    """All frames of the dataset at `root` (or of some `episode_index` values)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root}/data holds no parquet file")
    table = pa.concat_tables([pq.read_table(f) for f in files], promote_options="default")
    if episodes is not None:
        import pyarrow.compute as pc

        table = table.filter(pc.is_in(table.column("episode_index"), pa.array(list(episodes))))
    table = table.sort_by("index")
    n = table.num_rows
    state = _vectors(table, STATE, n)
    action = _vectors(table, ACTION, n)
    objects = _vectors(table, OBJECTS, n)
    articulations = _vectors(table, ARTICULATIONS, n)
    pose = _vectors(table, PARTNER_POSE, n)
    if pose.shape[1] == 0:
        pose = np.zeros((n, PARTNER_POSE_DIM), np.float32)
    time_secs = _scalars(table, "timestamp").astype(np.float32).reshape(n, 1)
    episode = _scalars(table, "episode_index").astype(np.int64)
    last_row = np.zeros(n, np.int64)
    if n:
        # Rows are in index order, so an episode's frames are one run of rows.
        ends = np.flatnonzero(np.diff(episode) != 0)
        ends = np.append(ends, n - 1)
        starts = np.insert(ends[:-1] + 1, 0, 0)
        for s, e in zip(starts, ends):
            last_row[s : e + 1] = e
    stage = (
        _scalars(table, "stage_index").astype(np.int64)
        if "stage_index" in table.column_names
        else np.zeros(n, np.int64)
    )
    return Frames(
        index=_scalars(table, "index").astype(np.int64),
        episode=episode,
        features=feature_vector(state, objects, articulations, pose, time_secs),
        action=action,
        stage=stage,
        last_row=last_row,
        widths={"objects": objects.shape[1], "articulations": articulations.shape[1]},
        fps=float(info.get("fps", 50)),
    )
