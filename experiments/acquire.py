"""``pepperjax acquire``: record a dataset on the rig or its twins (``pepperjax.devices.acquire``).

The primary config is ``configs/acquire.yaml``; ``devices=twin`` (default) or ``devices=real``
picks ``configs/devices/<name>.yaml``. Every value is checked by
:func:`pepperjax.config.acquire_settings`; a wrong one raises :class:`pepperjax.ConfigError` naming
the key.
"""

from __future__ import annotations

from typing import Any

from pepperjax.config import acquire_settings, to_plain

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Acquire; prints and returns the summary (also ``out_dir/acquire.json``)."""
    from pepperjax.devices import acquire

    kw = acquire_settings(to_plain(cfg))
    summary = acquire(kw.pop("out_dir"), **kw)
    print(
        f"[pepperjax] acquire ({summary['devices']}): {summary['status']}, "
        f"{summary['n_complete']}/{summary['n_targets']} targets complete, "
        f"{summary['n_frames']} search frames in {summary['seconds']:.1f} s -> {summary['out_dir']}"
    )
    for e in summary["errors"]:
        print(f"[pepperjax]   {e}")
    return summary
