"""MJCF generators: pure functions from a model's params dataclass to a MuJoCo XML string.

One module per system (``helical`` so far). Nothing here imports mujoco or gymnasium: a
generator returns text, so the XML can be inspected, diffed and tested without the engine; the
MuJoCo backends in :mod:`cj_envs.backends` compile it.
"""
