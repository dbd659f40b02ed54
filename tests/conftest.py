"""Test-session settings: headless matplotlib, one thread per worker (the suite runs with
``-n 2`` on 2-core machines; torch's default of one thread per core oversubscribes them), SB3's
default log folders in one temporary folder."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
# SB3 models learned without a logger folder make an (empty) tempdir/SB3-<time> folder each: keep
# this worker's in one folder, removed at exit
if "SB3_LOGDIR" not in os.environ:
    os.environ["SB3_LOGDIR"] = tempfile.mkdtemp(prefix="cj_envs-tests-sb3-")
    atexit.register(shutil.rmtree, os.environ["SB3_LOGDIR"], ignore_errors=True)
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is the `learn`/`train` extra
    pass
