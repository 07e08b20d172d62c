"""Package layout that pyproject.toml cannot express alone: the library ``pepperjax`` (found
automatically, so new subpackages ship without an edit here) and the Hydra apps, installed as
``pepperjax_apps`` from the top-level ``experiments/`` folder, with the top-level ``configs/`` tree
shipped inside them as ``pepperjax_apps/configs`` (package data, see pyproject.toml). Data-only
folders (``pepperjax/data``, the config groups) are listed as namespace packages so that setuptools
ships them without a warning per folder."""

from setuptools import find_namespace_packages, setup

_SKIP = ["*__pycache__*"]

setup(
    packages=[
        *find_namespace_packages(include=["pepperjax", "pepperjax.*"], exclude=_SKIP),
        "pepperjax_apps",
        "pepperjax_apps.configs",
        *(
            f"pepperjax_apps.configs.{p}"
            for p in find_namespace_packages(where="configs", exclude=_SKIP)
        ),
    ],
    package_dir={
        "pepperjax_apps": "experiments",
        "pepperjax_apps.configs": "configs",
    },
)
