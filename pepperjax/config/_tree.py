"""Where the shipped Hydra config tree is, and composing a config from it outside an app."""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["compose", "config_dir", "configured_dataset"]


def config_dir() -> Path:
    """The Hydra config tree: ``$PEPPERJAX_CONFIG_DIR``, else the ``configs`` shipped inside the
    apps package ``pepperjax_apps`` (an installed wheel; located without importing it), else the
    source checkout's top-level ``configs/`` (an editable install)."""
    env = os.environ.get("PEPPERJAX_CONFIG_DIR")
    if env:
        return Path(env).resolve()
    spec = importlib.util.find_spec("pepperjax_apps")
    for loc in (spec.submodule_search_locations or []) if spec else []:
        shipped = Path(loc) / "configs"
        if shipped.is_dir():
            return shipped.resolve()
    return (Path(__file__).resolve().parents[2] / "configs").resolve()


def compose(config_name: str, overrides: Sequence[str] = ()) -> Any:
    """The ``DictConfig`` that ``pepperjax <config_name> <overrides...>`` would run with, for
    scripts, benchmarks and notebooks (the schemas registered, the tree of :func:`config_dir`).

    >>> cfg = compose("estimate", ["rig=thesis", "dataset.n_fruits=2"])
    >>> cfg.dataset.n_fruits, cfg.rig.name
    (2, 'thesis')
    """
    from hydra import compose as _compose
    from hydra import initialize_config_dir

    from .schema import register

    register()
    with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
        return _compose(config_name, overrides=list(overrides))


def configured_dataset(overrides: Sequence[str] = (), config_name: str = "estimate") -> Any:
    """The dataset ``pepperjax <config_name> <overrides...>`` would read, opened (a built-in set
    is generated once and cached under the same key as the app's)."""
    from ._convert import to_plain
    from ._run import open_measurements

    plain = to_plain(compose(config_name, overrides))
    return open_measurements(plain["dataset"], rig=plain.get("rig"))[0]
