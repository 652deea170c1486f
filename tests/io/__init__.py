"""Helpers shared by the run-record tests."""

import pathlib

LOCK_PY = pathlib.Path(__file__).resolve().parents[2] / "hrljax" / "io" / "lock.py"
HOLD = ("import importlib.util as u, sys, time; spec = u.spec_from_file_location('lock', sys.argv[2]); "
        "lock = u.module_from_spec(spec); spec.loader.exec_module(lock); lock.RunLock(sys.argv[1]); "
        "print('held', flush=True); time.sleep(600)")
"""Holds a run's lock in another process (the lock module loaded alone: no JAX import)."""
