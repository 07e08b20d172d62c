"""The Hydra apps of pepperjax, installed as ``pepperjax_apps``: each ``cfg -> library call ->
write``; the ``pepperjax`` command line is :mod:`pepperjax_apps.cli`. The typed configs are
:mod:`pepperjax.config.schema`, registered in Hydra's ConfigStore when this package is imported.
No app imports another; the dispatcher imports them all."""

from pepperjax.config import register as _register

_register()
