"""Shape perception of the hybrid arm: the motor tensions, the commanded wrist angles and 0–3
noisy marker positions (disk centres, as an optical tracker sees them) → the centre of every disk,
for an arm whose params (stiffness, friction, masses, payload: the ``wide`` preset) are unknown.

:func:`fit_perception` trains one MLP for a set of marker disks on a hybrid-arm dataset folder
(:mod:`cj_envs.learned.datasets`), with Gaussian marker noise of a random σ in [0, ``max_noise_mm``]
per sample; :func:`evaluate_perception` scores it on the test split at several noise levels.
Positions are relative to the base plate (the insertion is known to a tracker and is left out).
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from cj_envs.learned.datasets import load_split
from cj_envs.learned.systems import ARM_PER_DISK

__all__ = ["MARKER_SETS", "PerceptionModel", "fit_perception", "evaluate_perception"]

#: marker disks (1 = the first moving disk, 10 = the distal one) of 0–3 markers
MARKER_SETS: dict[int, tuple[int, ...]] = {0: (), 1: (10,), 2: (5, 10), 3: (3, 7, 10)}


def _disks(outputs: np.ndarray) -> np.ndarray:
    """(N, n, 3) disk centres (mm, base plate frame) of arm outputs (N, 9n)."""
    return outputs.reshape(len(outputs), -1, ARM_PER_DISK)[..., :3]


def _inputs(data: dict[str, np.ndarray], markers: tuple[int, ...], noise: np.ndarray) -> np.ndarray:
    act = data["actuation"]
    m = act.shape[1] - 2
    seen = _disks(data["outputs"])[:, [k - 1 for k in markers]]
    seen = seen + noise[:, None, None] * np.random.default_rng(1).standard_normal(seen.shape) if markers else seen
    roll = act[:, m + 1:m + 2]
    return np.concatenate([act[:, :m], act[:, m:m + 1], np.sin(roll), np.cos(roll),
                           seen.reshape(len(act), -1)], axis=-1).astype(np.float32)


class PerceptionModel:
    """A trained perception MLP with its normalisation (numpy in, numpy out)."""

    def __init__(self, net: Any, markers: tuple[int, ...], stats: dict[str, np.ndarray]) -> None:
        self.net, self.markers, self.stats = net, markers, stats

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Disk centres (N, n, 3) mm of input rows (N, F) (see :func:`_inputs`)."""
        import torch

        s = self.stats
        with torch.inference_mode():
            y = self.net(torch.from_numpy(((x - s["xm"]) / s["xs"]).astype(np.float32))).numpy()
        return (y * s["ys"] + s["ym"]).reshape(len(x), -1, 3)


def fit_perception(data_dir: str | os.PathLike, markers: tuple[int, ...], *, epochs: int = 60,
                   max_noise_mm: float = 2.0, seed: int = 0, hidden: int = 256, batch_size: int = 512,
                   lr: float = 2e-3, max_minutes: float | None = None) -> PerceptionModel:
    """Train the perception MLP for ``markers`` (module docstring); the best validation epoch's weights."""
    import torch

    from cj_envs.learned.models import MLP

    bad = [k for k in markers if not 1 <= int(k) <= 10]
    if bad:
        raise ValueError(f"markers must be disk numbers 1..10, got {markers!r}")
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    train, val = load_split(data_dir, "train", "hybrid_arm"), load_split(data_dir, "val", "hybrid_arm")
    y_tr = _disks(train["outputs"]).reshape(len(train["outputs"]), -1)
    y_va = _disks(val["outputs"]).reshape(len(val["outputs"]), -1)
    x_va = _inputs(val, markers, rng.uniform(0, max_noise_mm, len(y_va)))
    x0 = _inputs(train, markers, np.zeros(len(y_tr)))
    stats = {"xm": x0.mean(0), "xs": x0.std(0) + 1e-6, "ym": y_tr.mean(0),
             "ys": np.full(y_tr.shape[1], y_tr.std(0).mean())}
    net = MLP(x0.shape[1], y_tr.shape[1], hidden=hidden, layers=3)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    Y = torch.from_numpy(((y_tr - stats["ym"]) / stats["ys"]).astype(np.float32))
    Xva = torch.from_numpy(((x_va - stats["xm"]) / stats["xs"]).astype(np.float32))
    Yva = torch.from_numpy(((y_va - stats["ym"]) / stats["ys"]).astype(np.float32))
    m = len(markers)
    marker_cols = slice(x0.shape[1] - 3 * m, x0.shape[1])
    xs = torch.from_numpy(stats["xs"][marker_cols].astype(np.float32))
    X0 = torch.from_numpy(((x0 - stats["xm"]) / stats["xs"]).astype(np.float32))
    gen = torch.Generator().manual_seed(seed)
    best, best_state, t0 = np.inf, None, time.perf_counter()
    for _ in range(epochs):
        perm = torch.randperm(len(X0), generator=gen)
        for i in range(0, len(X0), batch_size):
            idx = perm[i:i + batch_size]
            x = X0[idx].clone()
            if m:  # fresh marker noise every batch, σ uniform in [0, max_noise_mm]
                sigma = torch.rand(len(idx), 1, generator=gen) * max_noise_mm
                x[:, marker_cols] += sigma * torch.randn(len(idx), 3 * m, generator=gen) / xs
            loss = torch.mean((net(x) - Y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
        with torch.no_grad():
            v = torch.mean((net(Xva) - Yva) ** 2).item()
        if v < best:
            best, best_state = v, {k: t.clone() for k, t in net.state_dict().items()}
        if max_minutes is not None and time.perf_counter() - t0 > 60 * max_minutes:
            break
    net.load_state_dict(best_state)
    net.eval()
    return PerceptionModel(net, tuple(markers), stats)


def evaluate_perception(data_dir: str | os.PathLike, *, marker_counts: tuple[int, ...] = (0, 1, 2, 3),
                        noises_mm: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0), epochs: int = 60,
                        seed: int = 0) -> dict[str, Any]:
    """Train one model per marker count and score it on the test split at each noise level:
    rows of ``markers``, ``noise_mm``, ``mean_mm`` / ``p95_mm`` (all disks), ``last_disk_mean_mm``."""
    test = load_split(data_dir, "test", "hybrid_arm")
    truth = _disks(test["outputs"])
    rows = []
    for k in marker_counts:
        markers = MARKER_SETS[k]
        model = fit_perception(data_dir, markers, epochs=epochs, seed=seed)
        for noise in (noises_mm if k else (0.0,)):
            err = np.linalg.norm(model.predict(_inputs(test, markers, np.full(len(truth), noise))) - truth, axis=-1)
            rows.append({"markers": list(markers), "noise_mm": float(noise), "mean_mm": float(err.mean()),
                         "p95_mm": float(np.percentile(err, 95)), "last_disk_mean_mm": float(err[:, -1].mean())})
    return {"rows": rows, "epochs": epochs, "samples_test": int(len(truth))}
