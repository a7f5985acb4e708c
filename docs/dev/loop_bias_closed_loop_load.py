"""Closed loop on a load-pressure env: observer/fused rows with the observer reading the load pressure."""
import os, sys, runpy
os.environ.setdefault("MUJOCO_GL", "egl")
import policies.observer as ob
_orig = ob.ObserverSource.__post_init__
def _post(self):
    cfg = self.config if isinstance(self.config, ob.ObserverConfig) else ob.ObserverConfig(**(self.config or {}))
    from dataclasses import replace
    std = tuple(float(v) for v in os.environ["OBS_STD"].split(",")) if os.environ.get("OBS_STD") else None
    self.config = replace(cfg, pressure_model="load", std=std)  # std None: the load-mode default (LOAD_STD)
    _orig(self)
ob.ObserverSource.__post_init__ = _post
sys.argv = ["diag_cl.py"] + sys.argv[1:]
runpy.run_path("docs/dev/loop_bias_closed_loop.py", run_name="__main__")
