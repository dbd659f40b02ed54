"""Sweeps: train + evaluate jobs over envs × algorithms × seeds, each result one leaderboard row.

A :class:`Job` is one training run (env ID, algorithm, seed, budget, config file, env kwargs,
hyperparameter overrides) followed by the env's evaluation protocol. :func:`run_job` does both in
the calling process and returns the row; :func:`run_sweep` runs the jobs that are not done yet —
one after the other in this process (``backend="serial"``), or as Ray tasks (``backend="ray"``:
a local Ray started with ``num_cpus`` CPUs, or the cluster at ``address``, e.g.
``ray://head:10001``) — and writes each row into the leaderboard store as it arrives. Only the
driver writes (the workers return rows), so the store has one writer however many tasks run, and
every row is one SQLite transaction.

Resuming: a job is *done* when the store holds a row whose config carries its key
(:meth:`Job.key`, ``config["sweep_job"]``); :func:`run_sweep` skips those. A job's run folder
is ``<log_dir>/<env>__<algo>__<seed>__<key>``: a job stopped mid-training (a chunk's time limit,
a killed worker) continues from its newest checkpoint when the sweep is run again, and a run
that finished training but was not recorded is evaluated without training again.

Ray workers are separate processes and Gymnasium's registry is per process: each task imports
``cj_envs`` (which registers its IDs) before making an env, and a local Ray is started with
:func:`register_envs` as the workers' setup hook, so that anything a worker runs sees the IDs.
A cluster's workers need cj_envs installed (or a ``runtime_env`` that ships it).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import socket
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["Job", "jobs_for", "run_job", "run_sweep", "done_keys", "register_envs", "SweepReport"]

BACKENDS = ("ray", "serial")


def register_envs() -> None:
    """Register cj_envs' IDs in this process (the Ray workers' setup hook)."""
    import cj_envs  # noqa: F401  (importing registers the IDs)


@dataclasses.dataclass(frozen=True)
class Job:
    """One train + evaluate job. ``n_timesteps`` None: the config's budget; ``conf_file`` None:
    ``configs/<algo>.yml``; ``env_kwargs`` go to training and (less ``randomization``) to the
    evaluation; ``hyperparams`` override config entries; ``eval_freq`` (env steps) writes the
    run's learning curve (``evaluations.jsonl``, ``eval_episodes`` episodes a point);
    ``n_episodes`` None: the final evaluation runs the env's protocol, else that many of its episodes."""

    env_id: str
    algo: str
    seed: int
    n_timesteps: int | None = None
    conf_file: str | None = None
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    hyperparams: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    eval_freq: int | None = None
    eval_episodes: int = 10
    n_episodes: int | None = None
    notes: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ValueError(f"Job: env_id must be a non-empty string, got {self.env_id!r}")
        if not isinstance(self.algo, str) or not self.algo:
            raise ValueError(f"Job: algo must be a non-empty string, got {self.algo!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"Job: seed must be an int, got {self.seed!r}")
        if self.n_timesteps is not None and (isinstance(self.n_timesteps, bool) or not isinstance(
                self.n_timesteps, int) or self.n_timesteps < 1):
            raise ValueError(f"Job: n_timesteps must be an int >= 1 or None, got {self.n_timesteps!r}")
        if self.n_episodes is not None and (isinstance(self.n_episodes, bool) or not isinstance(
                self.n_episodes, int) or self.n_episodes < 1):
            raise ValueError(f"Job: n_episodes must be an int >= 1 or None, got {self.n_episodes!r}")
        for name in ("env_kwargs", "hyperparams"):
            if not isinstance(getattr(self, name), Mapping):
                raise ValueError(f"Job: {name} must be a mapping, got {getattr(self, name)!r}")

    def key(self) -> str:
        """A short hash of what the job computes (not of its notes or its learning-curve spacing)."""
        blob = json.dumps({"env_id": self.env_id, "algo": self.algo, "seed": self.seed,
                           "n_timesteps": self.n_timesteps, "conf_file": self.conf_file,
                           "env_kwargs": dict(self.env_kwargs), "hyperparams": dict(self.hyperparams),
                           **({"n_episodes": self.n_episodes} if self.n_episodes is not None else {})},
                          sort_keys=True, default=str)
        return hashlib.sha1(blob.encode()).hexdigest()[:10]

    def run_name(self) -> str:
        return f"{self.env_id.replace('/', '_')}__{self.algo}__{self.seed}__{self.key()}"


def jobs_for(envs: Iterable[str], algos: Iterable[str], seeds: Iterable[int], **common: Any) -> list[Job]:
    """Every (env, algo, seed) combination as a :class:`Job` with the ``common`` fields."""
    return [Job(env_id=e, algo=a, seed=int(s), **common) for e in envs for a in algos for s in seeds]


def done_keys(store: Any) -> set[str]:
    """The job keys recorded in a leaderboard (a :class:`~cj_envs.leaderboard.Leaderboard`)."""
    return {str(r["config"]["sweep_job"]) for r in store.rows() if isinstance(r.get("config"), dict)
            and r["config"].get("sweep_job")}


def run_job(job: Job, log_dir: str | Path = "runs/sweep", *, num_threads: int | None = 1) -> dict[str, Any]:
    """Train (or continue) and evaluate ``job`` here; returns the keyword arguments of
    :meth:`cj_envs.leaderboard.Leaderboard.add` for its row (nothing is written to a store).

    The row's config is the run's, plus ``sweep_job`` (the key) and ``train_wall_s`` (s); its
    notes say the budget: steps trained and wall time, and the host."""
    register_envs()
    from cj_envs.evaluation import evaluate
    from cj_envs.training import load_agent, open_run, train, train_time

    run_dir = Path(log_dir) / job.run_name()
    if not (run_dir / "model.zip").is_file():
        common = {"num_threads": num_threads, "eval_freq": job.eval_freq, "eval_episodes": job.eval_episodes}
        if (run_dir / "config.yml").is_file():
            from cj_envs.training import _run_normalizes, find_resume_point, load_run_config

            if find_resume_point(run_dir, normalize=_run_normalizes(load_run_config(run_dir))) is not None:
                train(resume=run_dir, **common)
            else:  # killed before its first checkpoint: start it again in the same folder
                import shutil

                shutil.rmtree(run_dir)
        if not (run_dir / "model.zip").is_file():
            train(job.algo, job.env_id, seed=job.seed, n_timesteps=job.n_timesteps, conf_file=job.conf_file,
                  env_kwargs=dict(job.env_kwargs), hyperparams=dict(job.hyperparams) or None,
                  log_dir=Path(log_dir), run_name=job.run_name(), **common)
    run = open_run(run_dir)
    agent = load_agent(run)
    eval_kwargs = {k: v for k, v in run.env_kwargs.items() if k != "randomization"}
    result = evaluate(run.env_id, agent, n_episodes=job.n_episodes, env_kwargs=eval_kwargs)
    spent = train_time(run_dir) or {"num_timesteps": run.num_timesteps, "wall_s": float("nan")}
    summary = result.summary
    n = int(summary.pop("n_episodes"))
    rand = run.env_kwargs.get("randomization") or "nominal"
    wall = spent["wall_s"]
    budget = f"budget {run.num_timesteps} steps, {wall / 60:.1f} min wall (1 torch thread, {socket.gethostname()})"
    return {
        "env_id": run.env_id, "agent": agent.name, "algo": run.algo, "train_seed": run.seed,
        "n_timesteps": run.num_timesteps, "train_randomization": rand if isinstance(rand, str) else "custom",
        "eval_domain": "nominal", "metrics": summary, "n_episodes": n,
        "config": {**run.config, "sweep_job": job.key(), "train_wall_s": wall},
        "model_path": str(run.model_path), "notes": " ".join(x for x in (budget, job.notes) if x),
    }


@dataclasses.dataclass
class SweepReport:
    """What :func:`run_sweep` did: row ids written, jobs skipped as done, jobs that failed (with the error)."""

    written: list[int] = dataclasses.field(default_factory=list)
    skipped: list[Job] = dataclasses.field(default_factory=list)
    failed: list[tuple[Job, str]] = dataclasses.field(default_factory=list)


def run_sweep(
    jobs: Sequence[Job],
    store: Any,
    *,
    log_dir: str | Path = "runs/sweep",
    backend: str = "ray",
    address: str | None = None,
    num_cpus: int | None = 2,
    num_threads: int | None = 1,
    on_row: Callable[[Job, int], None] | None = None,
    runner: Callable[..., dict[str, Any]] = run_job,
) -> SweepReport:
    """Run the jobs whose key is not in ``store`` yet and write their rows as they finish.

    ``backend``: ``"ray"`` (Ray tasks of one CPU each; ``address`` None starts a local Ray with
    ``num_cpus`` CPUs, else joins that cluster) or ``"serial"`` (in this process). A job that
    fails is reported (its error as one line) and the others go on. ``on_row(job, row_id)`` is
    called after each row is stored; ``runner`` is :func:`run_job` (replaceable in tests).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "serial" and address is not None:
        raise ValueError("address is a Ray cluster's: it needs backend='ray'")
    if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
        raise ValueError(f"num_cpus must be an int >= 1 or None, got {num_cpus!r}")
    keys = [j.key() for j in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError("the sweep lists a job twice (same env, algo, seed, budget, config and kwargs)")
    done = done_keys(store)
    report = SweepReport(skipped=[j for j in jobs if j.key() in done])
    pending = [j for j in jobs if j.key() not in done]
    if not pending:
        return report

    def record(job: Job, row: dict[str, Any]) -> None:
        row_id = store.add(**row)
        report.written.append(row_id)
        if on_row is not None:
            on_row(job, row_id)

    if backend == "serial":
        for job in pending:
            try:
                row = runner(job, log_dir, num_threads=num_threads)
            except Exception as exc:  # one failed job must not lose the others
                report.failed.append((job, _one_line(exc)))
                continue
            record(job, row)
        return report

    try:
        import ray
    except ImportError as exc:
        raise ImportError("backend='ray' needs Ray: pip install 'cj_envs[ray]' (or use backend='serial')") from exc
    started = not ray.is_initialized()
    if started:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
                     runtime_env={"worker_process_setup_hook": "cj_envs.sweep.register_envs"})
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_job)
        log_dir = str(Path(log_dir).resolve()) if address is None else str(log_dir)
        futures = {task.remote(runner, job, log_dir, num_threads): job for job in pending}
        while futures:
            ready, _ = ray.wait(list(futures), num_returns=1)
            job = futures.pop(ready[0])
            try:
                row = ray.get(ready[0])
            except Exception as exc:
                report.failed.append((job, _one_line(getattr(exc, "cause", None) or exc)))
                continue
            record(job, row)
    finally:
        if started:
            ray.shutdown()
    return report


def _ray_job(runner: Callable[..., dict[str, Any]], job: Job, log_dir: str, num_threads: int | None) -> dict[str, Any]:
    register_envs()  # the worker's own Gymnasium registry
    return runner(job, log_dir, num_threads=num_threads)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__

