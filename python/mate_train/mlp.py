"""A multilayer perceptron in numpy: ReLU hidden layers, a linear output, mean squared error,
Adam; with the normalization of its inputs and outputs, saved together in one `.npz`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


class Mlp:
    """`sizes` = [input, hidden..., output]."""

    def __init__(self, sizes, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.sizes = list(sizes)
        self.weights = [
            (rng.standard_normal((a, b)) * np.sqrt(2.0 / a)).astype(np.float32)
            for a, b in zip(sizes[:-1], sizes[1:])
        ]
        self.biases = [np.zeros(b, np.float32) for b in sizes[1:]]
        # The last layer starts small, so the first predictions are near the mean action.
        self.weights[-1] *= 0.1
        self._m = [np.zeros_like(p) for p in self.params()]
        self._v = [np.zeros_like(p) for p in self.params()]
        self._t = 0

    def params(self):
        return [*self.weights, *self.biases]

    def forward(self, x: np.ndarray) -> np.ndarray:
        h = x
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w + b
            if i < len(self.weights) - 1:
                h = np.maximum(h, 0.0)
        return h

    def loss_and_grads(self, x: np.ndarray, y: np.ndarray):
        """Mean squared error over every output of the batch, and its gradients."""
        activations = [x]
        h = x
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w + b
            if i < len(self.weights) - 1:
                h = np.maximum(h, 0.0)
            activations.append(h)
        err = activations[-1] - y
        loss = float(np.mean(err * err))
        delta = (2.0 / err.size) * err
        gw = [None] * len(self.weights)
        gb = [None] * len(self.biases)
        for i in reversed(range(len(self.weights))):
            gw[i] = activations[i].T @ delta
            gb[i] = delta.sum(axis=0)
            if i > 0:
                delta = (delta @ self.weights[i].T) * (activations[i] > 0)
        return loss, [*gw, *gb]

    def adam_step(self, grads, lr: float, beta1=0.9, beta2=0.999, eps=1e-8, weight_decay=0.0):
        self._t += 1
        c1 = 1.0 - beta1**self._t
        c2 = 1.0 - beta2**self._t
        for p, g, m, v in zip(self.params(), grads, self._m, self._v):
            if weight_decay and p.ndim == 2:
                g = g + weight_decay * p
            m *= beta1
            m += (1.0 - beta1) * g
            v *= beta2
            v += (1.0 - beta2) * (g * g)
            p -= (lr * (m / c1) / (np.sqrt(v / c2) + eps)).astype(np.float32)


class Model:
    """An `Mlp` with its normalization and what the policy needs to build its input."""

    def __init__(self, mlp: Mlp, x_mean, x_std, y_mean, y_std, y_min, y_max, meta: dict):
        self.mlp = mlp
        self.x_mean, self.x_std = x_mean, x_std
        self.y_mean, self.y_std = y_mean, y_std
        self.y_min, self.y_max = y_min, y_max
        self.meta = meta

    @property
    def horizon(self) -> int:
        return int(self.meta["horizon"])

    def predict(self, features: np.ndarray) -> np.ndarray:
        """(n, features) → (n, horizon, 78) actions, clipped to the range seen in training."""
        x = (features - self.x_mean) / self.x_std
        y = self.mlp.forward(x.astype(np.float32)) * self.y_std + self.y_mean
        y = np.clip(y, self.y_min, self.y_max)
        return y.reshape(len(features), self.horizon, -1).astype(np.float32)

    def save(self, path: str | Path) -> None:
        arrays = {f"w{i}": w for i, w in enumerate(self.mlp.weights)}
        arrays.update({f"b{i}": b for i, b in enumerate(self.mlp.biases)})
        np.savez(
            path,
            x_mean=self.x_mean,
            x_std=self.x_std,
            y_mean=self.y_mean,
            y_std=self.y_std,
            y_min=self.y_min,
            y_max=self.y_max,
            meta=np.array(json.dumps({**self.meta, "sizes": self.mlp.sizes})),
            **arrays,
        )

    @staticmethod
    def load(path: str | Path) -> "Model":
        z = np.load(path)
        meta = json.loads(str(z["meta"]))
        mlp = Mlp(meta["sizes"])
        mlp.weights = [z[f"w{i}"] for i in range(len(mlp.weights))]
        mlp.biases = [z[f"b{i}"] for i in range(len(mlp.biases))]
        return Model(
            mlp, z["x_mean"], z["x_std"], z["y_mean"], z["y_std"], z["y_min"], z["y_max"], meta
        )
