"""Configs of the command line as library objects: the typed schema and the one conversion point.

* :mod:`pepperjax.config.schema`: Hydra structured configs (dataclasses) mirroring the library's
  parameter objects; :func:`register` stores them in Hydra's ConfigStore.
* :func:`to_plain`: a composed ``DictConfig`` -> a plain ``dict`` (interpolations resolved).
* :func:`pipeline_config`, :func:`fruit_model`, :func:`cpd_strategies`, :func:`vision_params`,
  :func:`methods_of`, :func:`posterior_settings`, :func:`dataset_path`: plain mappings -> library
  objects, ranges checked with a :class:`pepperjax.ConfigError` naming the key.
* :func:`open_measurements`, :func:`run_estimates`: a configured dataset run.
* :func:`simulate_settings`, :func:`acquire_settings`, :func:`piezo_spec`: the data sources'
  checked arguments.
* :mod:`pepperjax.config.usage`: one-line errors and ``--help`` for the command line.
* :func:`config_dir`, :func:`compose`, :func:`configured_dataset`: the shipped config tree, a
  config composed from it as an app would, and that config's dataset (for scripts, benchmarks,
  notebooks).

This is the one part of pepperjax that knows Hydra (imported when a function needs it); the rest
of the library takes parameter objects.
"""

from ._convert import (
    cpd_strategies,
    dataset_path,
    fruit_model,
    instantiate,
    methods_of,
    pipeline_config,
    posterior_settings,
    to_plain,
    vision_params,
)
from ._run import open_measurements, run_estimates
from ._scenarios import acquire_settings, piezo_spec, simulate_settings
from ._tree import compose, config_dir, configured_dataset
from .schema import register

__all__ = [
    "acquire_settings",
    "compose",
    "config_dir",
    "configured_dataset",
    "cpd_strategies",
    "dataset_path",
    "fruit_model",
    "instantiate",
    "methods_of",
    "open_measurements",
    "piezo_spec",
    "pipeline_config",
    "posterior_settings",
    "register",
    "run_estimates",
    "simulate_settings",
    "to_plain",
    "vision_params",
]
