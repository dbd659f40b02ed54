"""Inference of a learned estimator on the CPU: :class:`Estimator` wraps a checkpoint's network
with its normalisation and training ranges.

``engine="torch"`` runs the network with torch in inference mode on ``threads`` threads (1 by
default: the envs step in many processes); ``engine="numpy"`` runs the same weights as numpy
matrix products (float32), which costs less per call at small batches, where torch's per-op
overhead dominates (arm, one thread: 25 µs against 56 µs at batch 1; torch is twice as fast at
1024); ``engine="auto"`` (default) takes numpy up to :data:`AUTO_NUMPY_ROWS` rows, torch above.
All give the same outputs to float32 rounding.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from cj_envs.learned.checkpoints import load_checkpoint
from cj_envs.learned.systems import get_system

__all__ = ["Estimator", "ENGINES", "range_violations"]

ENGINES = ("auto", "torch", "numpy")
#: ``engine="auto"`` runs numpy for batches of at most this many rows, torch for larger ones
AUTO_NUMPY_ROWS = 64


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 + 0.5 * np.tanh(0.5 * x)  # no overflow for large |x|


def _silu(x: np.ndarray) -> np.ndarray:
    return x * _sigmoid(x)


def range_violations(values: np.ndarray, ranges: np.ndarray, names: Any,
                     tol: float = 1e-6) -> tuple[np.ndarray, list[str]]:
    """(B,) bools: rows of ``values`` (B, D) with an entry outside ``ranges`` (D, 2) by more than
    ``tol`` of the range's width; and the names of the columns that are."""
    slack = tol * np.maximum(ranges[:, 1] - ranges[:, 0], 1e-12)
    lo, hi = ranges[:, 0] - slack, ranges[:, 1] + slack
    inside = (values >= lo) & (values <= hi)  # NaN compares False: outside
    if inside.all():
        return np.zeros(values.shape[0], dtype=bool), []
    cols = [names[j] for j in np.flatnonzero(~inside.all(axis=0))]
    return ~inside.all(axis=-1), cols


class Estimator:
    """A checkpoint ready for inference (module docstring). ``checkpoint``: a path, or None for the
    one shipped for ``system``; ``params`` (optional) is checked against its structure."""

    def __init__(self, checkpoint: str | os.PathLike | None = None, *, system: str | None = None,
                 params: Any = None, engine: str = "auto", threads: int = 1) -> None:
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        ckpt = load_checkpoint(checkpoint, system=system, params=params)
        self.checkpoint = ckpt
        self.system = ckpt["system"]
        self.spec = get_system(self.system)
        self.kind = ckpt["kind"]
        self.engine = engine
        self.threads = threads
        f32 = np.float32
        self.in_mean, self.in_std = (np.asarray(ckpt[k], dtype=f32) for k in ("in_mean", "in_std"))
        self.out_mean, self.out_std = (np.asarray(ckpt[k], dtype=np.float64) for k in ("out_mean", "out_std"))
        self.actuation_range = np.asarray(ckpt["ranges"]["actuation"], dtype=float)
        self.params_range = np.asarray(ckpt["ranges"]["params"], dtype=float)
        self.fields = tuple(ckpt["fields"])
        self.metrics = dict(ckpt.get("metrics", {}))
        from cj_envs.learned.models import build_network

        n_in, n_out = len(ckpt["feature_names"]), len(ckpt["output_names"])
        self.n_out = n_out
        self.hidden = int(ckpt["arch"].get("hidden", 0))
        if engine != "numpy":
            import torch

            if torch.get_num_threads() != threads:
                torch.set_num_threads(threads)
            net = build_network(self.kind, n_in, n_out, ckpt["arch"])
            net.load_state_dict(ckpt["state_dict"])
            net.eval()
            self._net = net
            self._torch = torch
        if engine != "torch":
            self._w = {k: v.detach().cpu().numpy().astype(f32) for k, v in ckpt["state_dict"].items()}
            self._layers = self._mlp_layers("net." if self.kind == "mlp" else "head.net.")

    # --- numpy engine --------------------------------------------------------------------
    def _mlp_layers(self, prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
        idx = sorted({int(k[len(prefix):].split(".")[0]) for k in self._w if k.startswith(prefix)})
        return [(self._w[f"{prefix}{i}.weight"].T.copy(), self._w[f"{prefix}{i}.bias"]) for i in idx]

    def _np_mlp(self, x: np.ndarray) -> np.ndarray:
        layers = self._layers
        for W, b in layers[:-1]:
            x = _silu(x @ W + b)
        W, b = layers[-1]
        return x @ W + b

    def _np_gru(self, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = self._w
        z0 = _silu(x @ w["lift.0.weight"].T + w["lift.0.bias"])
        gi = z0 @ w["gru.weight_ih_l0"].T + w["gru.bias_ih_l0"]
        gh = h @ w["gru.weight_hh_l0"].T + w["gru.bias_hh_l0"]
        H = h.shape[-1]
        r = _sigmoid(gi[..., :H] + gh[..., :H])
        z = _sigmoid(gi[..., H:2 * H] + gh[..., H:2 * H])
        n = np.tanh(gi[..., 2 * H:] + r * gh[..., 2 * H:])
        h_new = (1.0 - z) * n + z * h
        return self._np_mlp(np.concatenate([h_new, x], axis=-1)), h_new

    def _torch_for(self, rows: int) -> bool:
        return self.engine == "torch" or (self.engine == "auto" and rows > AUTO_NUMPY_ROWS)

    # --- API -----------------------------------------------------------------------------
    def normalize(self, features: np.ndarray) -> np.ndarray:
        return ((np.asarray(features, dtype=np.float32) - self.in_mean) / self.in_std).astype(np.float32)

    def _denormalize(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(y, dtype=np.float64) * self.out_std + self.out_mean

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Outputs (B, O) float64 in physical units of feature rows (B, F) (a point estimator)."""
        if self.kind != "mlp":
            raise ValueError(f"the {self.system} estimator is recurrent: use step(features, state)")
        x = self.normalize(features)
        if self._torch_for(len(x)):
            with self._torch.inference_mode():
                y = self._net(self._torch.from_numpy(x)).numpy()
        else:
            y = self._np_mlp(x)
        return self._denormalize(y)

    def initial_state(self, batch: int) -> np.ndarray:
        """The recurrent state (B, H) of a path's start (at rest)."""
        return np.zeros((batch, self.hidden), dtype=np.float32)

    def step(self, features: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One step of a recurrent estimator: (outputs (B, O) float64, new state (B, H)) of
        feature rows (B, F) applied after ``state`` (B, H)."""
        if self.kind != "gru":
            raise ValueError(f"the {self.system} estimator is not recurrent: use predict(features)")
        x = self.normalize(features)
        h = np.asarray(state, dtype=np.float32)
        if self._torch_for(len(x)):
            torch = self._torch
            with torch.inference_mode():
                y, h_new = self._net(torch.from_numpy(x)[:, None], torch.from_numpy(h)[None])
            return self._denormalize(y[:, 0].numpy()), h_new[0].numpy()
        y, h_new = self._np_gru(x, h)
        return self._denormalize(y), h_new

    def sequence(self, features: np.ndarray) -> np.ndarray:
        """Outputs (B, T, O) of whole paths of feature rows (B, T, F) from rest."""
        if self.kind != "gru":
            raise ValueError(f"the {self.system} estimator is not recurrent: use predict(features)")
        x = self.normalize(features)
        if self._torch_for(len(x)):
            with self._torch.inference_mode():
                y, _ = self._net(self._torch.from_numpy(x))
            return self._denormalize(y.numpy())
        h = self.initial_state(x.shape[0])
        ys = []
        for t in range(x.shape[1]):
            y, h = self._np_gru(x[:, t], h)
            ys.append(y)
        return self._denormalize(np.stack(ys, axis=1))

    def out_of_range(self, actuation: np.ndarray, params_values: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """(B,) bools: which rows of actuations (B, A) / params values (B, P) leave the training
        ranges, and the names of what does."""
        a_out, a_names = range_violations(np.atleast_2d(actuation), self.actuation_range, self.spec.actuation_names)
        p_out, p_names = range_violations(np.atleast_2d(params_values), self.params_range, self.fields)
        return a_out | p_out, a_names + p_names
