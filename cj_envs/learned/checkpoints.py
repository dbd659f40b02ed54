"""Checkpoints of the learned estimators: the network's weights with everything needed to use it
safely — the input/output normalisation, the system and its structure (numbers of disks,
shafts, wires, beams…), the names and training ranges of the inputs, the dataset's hash, the
seed, the package and torch versions and the test errors measured by ``cj-envs fit``.

A checkpoint is a ``torch.save`` of plain types and tensors, loaded with ``weights_only=True``.
:func:`load_checkpoint` checks that it is one, of the expected system, and (given params) of the
same structure: anything else is a :class:`CheckpointError` (a ``ValueError``) saying what differs.
The checkpoints shipped with the package live in ``cj_envs/data/learned/<system>.pt``
(:func:`shipped_checkpoint`).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["FORMAT", "CheckpointError", "save_checkpoint", "load_checkpoint", "shipped_checkpoint"]

#: the checkpoint layout's version
FORMAT = "cj_envs.learned/1"
_REQUIRED = ("format", "system", "kind", "arch", "state_dict", "feature_names", "output_names", "fields",
             "in_mean", "in_std", "out_mean", "out_std", "structure", "ranges", "dataset_hash",
             "package_version", "seed")


class CheckpointError(ValueError):
    """A checkpoint that is not one, or is one of another system or structure."""


def save_checkpoint(ckpt: dict[str, Any], path: str | os.PathLike) -> Path:
    """Write ``ckpt`` (the dict :func:`cj_envs.learned.training.fit` builds) to ``path``."""
    import torch

    missing = [k for k in _REQUIRED if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint dict lacks {missing}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)
    return path


def shipped_checkpoint(system: str) -> Path:
    """Path of the checkpoint of ``system`` shipped in the package data; CheckpointError if none."""
    ref = resources.files("cj_envs") / "data" / "learned" / f"{system}.pt"
    path = Path(str(ref))
    if not path.is_file():
        raise CheckpointError(f"no shipped learned checkpoint for system {system!r} (looked for {path}); "
                              f"train one with `cj-envs fit --system {system}` and pass it as "
                              f"backend_kwargs={{'checkpoint': PATH}}")
    return path


def load_checkpoint(path: str | os.PathLike | None = None, *, system: str | None = None,
                    params: Any = None) -> dict[str, Any]:
    """The checkpoint at ``path`` (default: the shipped one of ``system``), checked: its format,
    its system (when ``system`` is given) and its structure against ``params`` (when given)."""
    import torch

    from cj_envs.learned.systems import get_system, structure_of

    if path is None:
        if system is None:
            raise ValueError("load_checkpoint needs a path or a system")
        path = shipped_checkpoint(system)
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several kinds for a file that is not a checkpoint
        raise CheckpointError(f"{str(path)!r} is not a cj_envs learned checkpoint: {exc}") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        got = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(f"{str(path)!r} is not a cj_envs learned checkpoint of format {FORMAT!r} (got {got!r})")
    missing = [k for k in _REQUIRED if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {str(path)!r} lacks {missing}")
    if system is not None and ckpt["system"] != system:
        raise CheckpointError(f"checkpoint {str(path)!r} is of system {ckpt['system']!r}, not {system!r}: "
                              f"a learned estimator only stands in for the system it was trained on")
    if params is not None:
        spec = get_system(ckpt["system"])
        have = structure_of(spec, params)
        diff = {k: (ckpt["structure"].get(k), v) for k, v in have.items() if ckpt["structure"].get(k) != v}
        if diff:
            text = "; ".join(f"{k}: checkpoint {a!r}, params {b!r}" for k, (a, b) in diff.items())
            raise CheckpointError(f"checkpoint {str(path)!r} was trained on another {ckpt['system']} shape ({text}); "
                                  f"train one for these params with `cj-envs fit`")
        fields = tuple(spec.fields(params))
        if tuple(ckpt["fields"]) != fields:
            raise CheckpointError(f"checkpoint {str(path)!r} takes params fields {ckpt['fields']}, the system now "
                                  f"randomizes {list(fields)}")
    ckpt["path"] = str(path)
    return ckpt
