"""Training of the learned estimators (``cj-envs fit``) and their test-split errors.

:func:`fit` trains the network of a system on a dataset folder (:mod:`cj_envs.learned.datasets`):
inputs and outputs standardised with the training split's statistics (one pooled scale for all
position outputs, so the loss weighs every millimetre alike), Adam with the learning rate
halved when the validation loss stalls, early stopping on the validation loss (the best epoch's
weights are kept), TensorBoard scalars (``train/loss``, ``val/loss``, ``lr``) when ``log_dir``
is given. From a fixed seed it is deterministic: ``torch.manual_seed``, one thread, a seeded
shuffle. The checkpoint holds what :mod:`cj_envs.learned.checkpoints` lists, with the errors
on the test split (:func:`test_errors`).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from cj_envs._version import __version__
from cj_envs.learned.checkpoints import FORMAT, save_checkpoint
from cj_envs.learned.datasets import dataset_hash, load_split, read_manifest
from cj_envs.learned.systems import SystemSpec, get_system, structure_of

__all__ = ["FitReport", "fit", "features_of", "test_errors", "DEFAULT_ARCH"]

#: default network of each kind
DEFAULT_ARCH = {"mlp": {"hidden": 256, "layers": 3}, "gru": {"hidden": 128, "layers": 2}}


class FitReport(dict):
    """What :func:`fit` did: ``checkpoint``, ``epochs``, ``best_epoch``, ``val_loss`` (first and
    best), ``seconds``, ``metrics`` (test errors) and ``stopped`` (why it stopped)."""


def features_of(spec: SystemSpec, data: dict[str, np.ndarray]) -> np.ndarray:
    """The network inputs of a loaded split (points (N, F), sequences (N, T, F))."""
    values = data["params"][:, None, :] if spec.kind == "sequences" else data["params"]
    return spec.features(data["actuation"], values).astype(np.float32)


def _stats(x: np.ndarray, pooled: list[tuple[int, int]] = ()) -> tuple[np.ndarray, np.ndarray]:
    flat = x.reshape(-1, x.shape[-1]).astype(np.float64)
    mean, std = flat.mean(axis=0), flat.std(axis=0)
    if pooled:
        cols = np.concatenate([np.arange(a, b) for a, b in pooled])
        std[cols] = np.sqrt(np.mean(flat[:, cols].var(axis=0)))
    std = np.where(std > 1e-9 * np.maximum(np.abs(mean), 1.0), std, 1.0)
    return mean, std


def _ranges(x: np.ndarray) -> list[list[float]]:
    flat = x.reshape(-1, x.shape[-1])
    return [[float(a), float(b)] for a, b in zip(flat.min(axis=0), flat.max(axis=0), strict=True)]


def fit(system: str, data: str | os.PathLike, out: str | os.PathLike, *, seed: int = 0, max_epochs: int = 300,
        patience: int = 20, batch_size: int | None = None, lr: float = 2e-3, arch: dict[str, Any] | None = None,
        log_dir: str | os.PathLike | None = None, max_minutes: float | None = None, threads: int = 1,
        verbose: bool = True) -> FitReport:
    """Train the estimator of ``system`` on the dataset folder ``data`` and write the checkpoint
    ``out`` (module docstring). ``max_minutes`` bounds the wall time (the best weights so far
    are kept); ``arch`` overrides :data:`DEFAULT_ARCH` (``hidden``, ``layers``)."""
    import torch

    from cj_envs.learned.models import build_network

    spec = get_system(system)
    manifest = read_manifest(data)
    if manifest["system"] != system:
        raise ValueError(f"dataset {str(data)!r} holds {manifest['system']!r} samples, not {system!r}")
    for name, v, lo in (("max_epochs", max_epochs, 1), ("patience", patience, 1), ("threads", threads, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
        raise ValueError(f"lr must be a finite number > 0, got {lr!r}")
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    kind = "gru" if spec.kind == "sequences" else "mlp"
    arch = {**DEFAULT_ARCH[kind], **(arch or {})}
    batch_size = batch_size or (32 if kind == "gru" else 512)
    train, val = load_split(data, "train", system), load_split(data, "val", system)
    x_tr, x_va = features_of(spec, train), features_of(spec, val)
    y_tr, y_va = train["outputs"], val["outputs"]
    in_mean, in_std = _stats(x_tr)
    out_mean, out_std = _stats(y_tr, list(spec.position_slices))

    def norm(x, m, s):
        return torch.from_numpy(((x - m) / s).astype(np.float32))

    Xtr, Ytr, Xva, Yva = norm(x_tr, in_mean, in_std), norm(y_tr, out_mean, out_std), norm(x_va, in_mean, in_std), \
        norm(y_va, out_mean, out_std)
    net = build_network(kind, Xtr.shape[-1], Ytr.shape[-1], arch)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=max(2, patience // 4))
    gen = torch.Generator().manual_seed(seed)
    writer = None
    if log_dir is not None:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(log_dir))

    def run(x):
        return net(x)[0] if kind == "gru" else net(x)

    def val_loss() -> float:
        net.eval()
        with torch.no_grad():
            losses = [torch.mean((run(Xva[i:i + 4096]) - Yva[i:i + 4096]) ** 2).item() * len(Xva[i:i + 4096])
                      for i in range(0, len(Xva), 4096)]
        net.train()
        return float(sum(losses) / len(Xva))

    first = best = val_loss()
    best_state = {k: v.clone() for k, v in net.state_dict().items()}
    best_epoch, bad, epoch, stopped = 0, 0, 0, "max_epochs"
    t0 = time.perf_counter()
    for epoch in range(1, max_epochs + 1):
        perm = torch.randperm(len(Xtr), generator=gen)
        total = 0.0
        for i in range(0, len(Xtr), batch_size):
            idx = perm[i:i + batch_size]
            loss = torch.mean((run(Xtr[idx]) - Ytr[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        v = val_loss()
        sched.step(v)
        if writer is not None:
            writer.add_scalar("train/loss", total / len(Xtr), epoch)
            writer.add_scalar("val/loss", v, epoch)
            writer.add_scalar("lr", opt.param_groups[0]["lr"], epoch)
        if verbose:
            print(f"epoch {epoch}: train {total / len(Xtr):.3e} val {v:.3e} lr {opt.param_groups[0]['lr']:.1e}",
                  flush=True)
        if v < best:
            best, best_epoch, bad = v, epoch, 0
            best_state = {k: t.clone() for k, t in net.state_dict().items()}
        else:
            bad += 1
        if bad >= patience:
            stopped = "early_stopping"
            break
        if max_minutes is not None and time.perf_counter() - t0 > 60.0 * max_minutes:
            stopped = "max_minutes"
            break
    if writer is not None:
        writer.close()
    net.load_state_dict(best_state)
    nominal = spec.nominal()
    ckpt: dict[str, Any] = {
        "format": FORMAT, "system": system, "kind": kind, "arch": arch,
        "state_dict": {k: v.clone() for k, v in net.state_dict().items()},
        "feature_names": list(spec.feature_names), "output_names": list(spec.output_names),
        "actuation_names": list(spec.actuation_names), "fields": list(manifest["fields"]),
        "in_mean": in_mean.tolist(), "in_std": in_std.tolist(), "out_mean": out_mean.tolist(),
        "out_std": out_std.tolist(), "structure": structure_of(spec, nominal),
        "ranges": {k: v.tolist() for k, v in spec.domain(nominal).items()},
        "data_ranges": {"actuation": _ranges(train["actuation"]), "params": _ranges(train["params"])},
        "dataset_hash": dataset_hash(data), "dataset_seed": int(manifest["seed"]),
        "train_samples": int(len(x_tr)), "package_version": __version__, "torch_version": str(torch.__version__),
        "seed": int(seed), "epochs": int(epoch), "best_epoch": int(best_epoch), "val_loss": float(best),
    }
    path = save_checkpoint(ckpt, out)
    metrics: dict[str, Any] = {}
    if (Path(data) / "test-00000.npz").exists():
        from cj_envs.learned.inference import Estimator

        metrics = test_errors(Estimator(path, system=system), load_split(data, "test", system))
        ckpt["metrics"] = metrics
        save_checkpoint(ckpt, out)
    return FitReport(checkpoint=str(path), epochs=epoch, best_epoch=best_epoch, first_val_loss=first,
                     val_loss=best, seconds=time.perf_counter() - t0, metrics=metrics, stopped=stopped)


def _summary(err: np.ndarray, length: float) -> dict[str, float]:
    return {"mean_mm": float(err.mean()), "p95_mm": float(np.percentile(err, 95)), "max_mm": float(err.max()),
            "mean_pct": float(100 * err.mean() / length), "p95_pct": float(100 * np.percentile(err, 95) / length)}


def test_errors(estimator: Any, data: dict[str, np.ndarray]) -> dict[str, Any]:
    """Position errors (mm and % of the manipulator's length) of ``estimator`` on a loaded split:
    ``tip`` (the hybrid arm's jaw tip, through the rigid wrist; the tube's tip) and ``points``
    (every output point: disks, backbone), each with ``mean_mm``, ``p95_mm``, ``max_mm``,
    ``mean_pct``, ``p95_pct``; the tube also by branch (``tip_loading``, ``tip_unloading``: a
    step whose total pull fell)."""
    spec = estimator.spec
    length = spec.length_of(spec.nominal())
    x = features_of(spec, data)
    y = data["outputs"]
    if spec.kind == "sequences":
        pred = np.concatenate([estimator.sequence(x[i:i + 256]) for i in range(0, len(x), 256)])
    else:
        pred = np.concatenate([estimator.predict(x[i:i + 8192]) for i in range(0, len(x), 8192)])
    pts = [np.linalg.norm(pred[..., a:b] - y[..., a:b], axis=-1) for a, b in spec.position_slices]
    out: dict[str, Any] = {"length_mm": length, "samples": int(np.prod(y.shape[:-1])),
                           "points": _summary(np.stack(pts, -1), length)}
    if spec.name == "hybrid_arm":
        from cj_envs.learned.arm import tip_frames

        tips_true = tip_frames(y, data["actuation"], spec.nominal())[:, :3, 3]
        tips_pred = tip_frames(pred, data["actuation"], spec.nominal())[:, :3, 3]
        out["tip"] = _summary(np.linalg.norm(tips_pred - tips_true, axis=-1), length)
    else:
        a, b = spec.tip_slice
        tip = np.linalg.norm(pred[..., a:b] - y[..., a:b], axis=-1)
        out["tip"] = _summary(tip, length)
    if spec.kind == "sequences":
        pull = data["actuation"].sum(axis=-1)
        unloading = np.zeros(pull.shape, dtype=bool)
        unloading[:, 1:] = pull[:, 1:] < pull[:, :-1] - 1e-9
        out["tip_loading"] = _summary(tip[~unloading], length)
        out["tip_unloading"] = _summary(tip[unloading], length)
    return out
