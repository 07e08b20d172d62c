"""Benchmark the twin's dataset generation against a peer timed in the same process.

The peer is the same generator with every ray marched (``Scene.raycast(block=0)``: one call of
all rays, no packing of the rays that may hit). Rounds alternate between the two, on the same
angle-test measurements (``n_jobs=1``), and the files each writes are compared byte by byte
(the packing must not change a bit). Printed: CPU seconds per measurement (this process, all
threads), the ratio, and whether the outputs are identical.

    .venv/bin/python experiments/benchmark_twin.py --fruits 1 --angles -30 0 30 --rounds 3
"""

from __future__ import annotations

import argparse
import hashlib
import os
import tempfile
import time
from pathlib import Path

from pepperjax.sim import world
from pepperjax.sim.scenes import angle_test


def _digests(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.glob("*.mcap"))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fruits", type=int, default=1)
    ap.add_argument("--angles", type=float, nargs="+", default=[-30.0, 0.0, 30.0])
    ap.add_argument("--rig", default="thesis")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    packed = world.Scene.raycast

    def every_ray(self, origins, dirs, **kw):
        return packed(self, origins, dirs, **{**kw, "block": 0})

    kw = dict(n_fruits=args.fruits, angles_deg=args.angles, rig=args.rig, n_jobs=1,
              progress=False)  # fmt: skip
    cpu = {"packed": 0.0, "every ray": 0.0}
    same = True
    n = 0
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds + 1):  # round 0 compiles both
            order = ("packed", "every ray") if r % 2 else ("every ray", "packed")
            out = {}
            for name in order:
                world.Scene.raycast = packed if name == "packed" else every_ray
                d = Path(tmp) / f"{name.replace(' ', '_')}-{r}"
                c0 = time.process_time()
                res = angle_test(d, **kw)
                if r:
                    cpu[name] += time.process_time() - c0
                n = res["n_written"]
                out[name] = _digests(d)
            world.Scene.raycast = packed
            same &= out["packed"] == out["every ray"]
    per = {k: v / (args.rounds * n) for k, v in cpu.items()}
    print(f"# angle test, {n} measurements x {args.rounds} rounds, rig={args.rig}, n_jobs=1, "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"packed (default): {per['packed']:.3f} CPU s / measurement")
    print(f"every ray marched: {per['every ray']:.3f} CPU s / measurement")
    print(f"packed / every ray: {per['packed'] / per['every ray']:.2f} (CPU time, same process); "
          f"files byte-identical: {same}")


if __name__ == "__main__":
    main()
