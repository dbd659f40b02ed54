"""Learned shape estimators standing in for the analytic models (issue 12; docs/LEARNED.md).

* :mod:`cj_envs.learned.systems` — what each system's estimator learns and how samples are drawn
  (``SYSTEMS``: hybrid_arm, notched_tube, helical, helical_series; :func:`get_system`);
* :mod:`cj_envs.learned.datasets` — .npz shards split by seed, resumable (``generate_dataset``,
  ``load_split``, ``dataset_hash``; ``cj-envs dataset``);
* :mod:`cj_envs.learned.models`, :mod:`cj_envs.learned.training` — the networks and ``fit``
  (``cj-envs fit``), :mod:`cj_envs.learned.checkpoints` — ``save_checkpoint``, ``load_checkpoint``,
  ``CheckpointError``, ``shipped_checkpoint``;
* :mod:`cj_envs.learned.inference` — :class:`~cj_envs.learned.inference.Estimator` (torch or numpy);
* :mod:`cj_envs.learned.arm` — the hybrid arm's outputs as frames;
* :mod:`cj_envs.learned.perception` — the hybrid arm's shape from tensions and noisy markers.

``backend="learned"`` (:mod:`cj_envs.backends.learned`) serves the envs. Nothing here imports
torch until a network is built or loaded (the ``learn`` extra).
"""
