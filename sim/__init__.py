"""Simulated sessions and closed-loop evaluation; ``touchwild.sim.make(task, seed=...)`` is the env."""


def __getattr__(name: str):
    if name == "make":  # lazy: importing touchwild.sim must not import mujoco
        from touchwild.sim.env import make

        return make
    raise AttributeError(f"module 'touchwild.sim' has no attribute {name!r}")
