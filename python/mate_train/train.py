"""Trains the state-based MLP policy on a dataset exported by `mate export`.

    python -m mate_train.train DATASET --sampling eais --out model.npz [--steps 3000]

A training sample is one window start of the dataset's plan (`meta/eais.json`, read by
`mate_sampler`): the start frame's features in, the actions of that frame and the `horizon - 1`
after it out. `--sampling eais` draws the starts of the EAIS plan (each start `multiplicity`
times per epoch), `--sampling uniform` those of the uniform plan (every eligible start once), in
the sampler's seeded per-epoch order; both runs take the same number of Adam steps on the same
batch size, so they differ only in which windows they see. Only the `train` split's episodes
are trained on; the loss on the `val` split (every frame once) is reported when it has any.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

# python/mate_sampler.py, beside this package (the folder that holds both is on the path).
import mate_sampler
from mate_train import data
from mate_train.mlp import Mlp, Model


def batches(sampler: "mate_sampler.EaisWindowSampler", batch: int):
    """Endless batches of window starts, epoch after epoch in the sampler's order."""
    epoch = 0
    while True:
        sampler.set_epoch(epoch)
        order = np.fromiter(iter(sampler), np.int64, count=len(sampler))
        for i in range(0, len(order) - batch + 1, batch):
            yield order[i : i + batch]
        if len(order) < batch:  # a tiny dataset: one short batch per epoch
            yield order
        epoch += 1


def train(
    root: str | Path,
    sampling: str,
    steps: int = 3000,
    batch: int = 256,
    horizon: int = 16,
    hidden: int = 256,
    layers: int = 2,
    lr: float = 1e-3,
    seed: int = 0,
    log=None,
) -> tuple[Model, dict]:
    started = time.monotonic()
    root = Path(root)
    plan = mate_sampler.load_plan(root)
    train_episodes = mate_sampler.split_episodes(root, "train")
    val_episodes = mate_sampler.split_episodes(root, "val")
    frames = data.load(root)
    if not train_episodes:
        train_episodes = sorted(set(frames.episode.tolist()))
    sampler = mate_sampler.EaisWindowSampler(plan, mode=sampling, episodes=train_episodes, seed=seed)
    if len(sampler) == 0:
        raise ValueError(f"the {sampling} plan of {root} has no window in the train split")
    in_train = np.isin(frames.episode, train_episodes)
    x_all = frames.features[in_train]
    a_all = frames.action[in_train]
    x_mean = x_all.mean(axis=0)
    x_std = np.maximum(x_all.std(axis=0), 1e-3)
    a_mean = a_all.mean(axis=0)
    a_std = np.maximum(a_all.std(axis=0), 1e-3)
    y_mean = np.tile(a_mean, horizon).astype(np.float32)
    y_std = np.tile(a_std, horizon).astype(np.float32)
    y_min = np.tile(a_all.min(axis=0), horizon).astype(np.float32)
    y_max = np.tile(a_all.max(axis=0), horizon).astype(np.float32)
    feature_dim = frames.features.shape[1]
    action_dim = frames.action.shape[1]
    mlp = Mlp([feature_dim, *([hidden] * layers), horizon * action_dim], seed=seed)

    def xy(rows):
        x = (frames.features[rows] - x_mean) / x_std
        y = (frames.chunks(rows, horizon).reshape(len(rows), -1) - y_mean) / y_std
        return x.astype(np.float32), y.astype(np.float32)

    losses = []
    stream = batches(sampler, batch)
    for step in range(steps):
        rows = frames.rows_of(next(stream))
        x, y = xy(rows)
        loss, grads = mlp.loss_and_grads(x, y)
        # Cosine decay to a tenth of the rate.
        rate = lr * (0.1 + 0.9 * 0.5 * (1.0 + np.cos(np.pi * step / max(steps, 1))))
        mlp.adam_step(grads, rate)
        losses.append(loss)
        if log and (step % 500 == 0 or step == steps - 1):
            log(f"{sampling} step {step}: loss {np.mean(losses[-100:]):.4f}")
    val_loss = None
    val_rows = np.flatnonzero(np.isin(frames.episode, val_episodes))
    if len(val_rows):
        x, y = xy(val_rows)
        err = mlp.forward(x) - y
        val_loss = float(np.mean(err * err))
    meta = {
        "sampling": sampling,
        "horizon": horizon,
        "fps": frames.fps,
        "widths": frames.widths,
        "feature_dim": feature_dim,
        "action_dim": action_dim,
        "dataset": str(root),
    }
    model = Model(mlp, x_mean, x_std, y_mean, y_std, y_min, y_max, meta)
    summary = {
        "sampling": sampling,
        "steps": steps,
        "batch": batch,
        "horizon": horizon,
        "hidden": [hidden] * layers,
        "windows_per_epoch": len(sampler),
        "train_episodes": len(train_episodes),
        "train_frames": int(in_train.sum()),
        "train_loss": float(np.mean(losses[-100:])),
        "val_loss": val_loss,
        "wall_secs": round(time.monotonic() - started, 2),
    }
    return model, summary


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mate_train.train", description=__doc__.split("\n")[0])
    p.add_argument("dataset", help="a dataset folder written by `mate export`")
    p.add_argument("--sampling", choices=["eais", "uniform"], default="eais")
    p.add_argument("--out", required=True, help="the model file to write (.npz)")
    p.add_argument("--steps", type=int, default=3000, help="Adam steps")
    p.add_argument("--batch", type=int, default=256, help="windows per step")
    p.add_argument("--horizon", type=int, default=16, help="actions per predicted chunk")
    p.add_argument("--hidden", type=int, default=256, help="units per hidden layer")
    p.add_argument("--layers", type=int, default=2, help="hidden layers")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam's initial learning rate")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    model, summary = train(
        a.dataset,
        a.sampling,
        steps=a.steps,
        batch=a.batch,
        horizon=a.horizon,
        hidden=a.hidden,
        layers=a.layers,
        lr=a.lr,
        seed=a.seed,
        log=lambda m: print(m, file=sys.stderr, flush=True),
    )
    model.save(a.out)
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
