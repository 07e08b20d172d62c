"""Shared test set-up: CPU JAX, deterministic hypothesis profile, headless matplotlib."""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
# Compiled programs are shared between the xdist workers and the apps' subprocesses (and kept for
# the next run). Every program, however quick to compile: the second worker and each subprocess
# then skip the small ones too (9 of the slowest files, 2 workers, cold cache, two pairs against a
# 0.5 s threshold: -4.0 % and -3.7 % CPU, about the spread of two equal runs: docs/speed.md).
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR",
    os.path.join(os.path.expanduser("~"), ".cache", "pepperjax", "jax-tests"),
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

# jaxtyping's import hook (pyproject's --jaxtyping-packages) points the bytecode cache at its own
# file names while it runs a pepperjax module, so a third-party module first imported from inside
# one is compiled from source (and with PYTHONDONTWRITEBYTECODE, in every test process: ~1400
# modules, ~5.3 CPU s of collection). Imported first, they load from their .pyc files: in each
# process that collects tests (not in xdist's controller, which only schedules them).
_THIRD_PARTY = (
    "jax", "jax.numpy", "jax.scipy.integrate", "jaxtyping", "equinox", "lineax", "optimistix",
    "numpy", "pandas", "scipy.ndimage", "scipy.optimize", "scipy.signal", "scipy.spatial",
    "scipy.spatial.transform", "scipy.special", "scipy.stats", "skimage.measure",
    "skimage.morphology", "matplotlib.pyplot", "cv2", "emcee", "yaml", "mcap.reader",
    "mcap_ros2.decoder", "mcap_ros2.writer",
)  # fmt: skip


def pytest_sessionstart(session):
    if session.config.pluginmanager.has_plugin("dsession"):
        return  # the xdist controller collects nothing
    import importlib

    for name in _THIRD_PARTY:
        importlib.import_module(name)


import hypothesis  # noqa: E402

hypothesis.settings.register_profile(
    "ci", max_examples=15, deadline=None, derandomize=True, print_blob=True
)
hypothesis.settings.register_profile("dev", max_examples=50, deadline=None)
hypothesis.settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# --- a tiny simulated angle test, generated once per test session (shared by xdist workers) ---

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

TINY_ANGLES = (0.0, 15.0)


def _shared_dir(tmp_path_factory: pytest.TempPathFactory, name: str) -> Path:
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # one directory for all workers of this pytest run
    return base / name


@pytest.fixture(scope="session")
def tiny_angle_test(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """1 lab fruit x alpha, beta in (0, 15) deg = 4 measurements at camera scale 0.25."""
    out = _shared_dir(tmp_path_factory, "tiny_angle_test")
    done = out / ".complete"
    lock = out.with_suffix(".lock")
    try:
        lock.mkdir(parents=True)  # atomic: the first worker generates, the others wait
    except FileExistsError:
        for _ in range(1200):
            if done.exists():
                return out
            time.sleep(0.25)
        raise TimeoutError(f"waiting for {done}") from None
    from pepperjax.sim import scenes

    scenes.angle_test(out, seed=0, n_fruits=1, angles_deg=TINY_ANGLES, n_jobs=1, progress=False)
    done.write_text("ok\n")
    return out
