"""Benchmark pepperjax.cpd.register against peers timed in the same run (thesis §3.3.4: CPD at
50x50 and 100x100).

30 EM iterations (``tol=0`` so all run), rigid and affine, on a half truncated cone grid (thesis
model: r 15/20 mm, length 80 mm) registered onto the same grid at a known pose ~400 mm from the
rig with 2 mm noise. Each (grid, method) runs in its own subprocess, which times, in rounds
interleaved so that a change of the machine's load hits every entry alike:

* ``ours`` variants: :func:`pepperjax.cpd.register` (forward ``while_loop`` path, as the
  pipeline runs it) exact (``ours``) and with the truncated E-step (``ours-trunc``), and the
  coarse-to-fine option (``c2f``: 15 iterations on every 2nd point, then 15 on all; approximate,
  its difference from exact EM is the ``|dR|base`` column);
* ``baseline``: the frozen copy of the CPD code in ``pepperjax.cpd._baseline`` (the previous
  release, same inputs, same options);
* ``floor``: the arithmetic limit, ``30 M N`` pairs x ``FLOPS_PER_PAIR`` at the FLOP rate of a
  large float32 matmul timed in the same process (``2 n^3 / t``);
* peers: pycpd (float64, the dense N x M matrix; 50x50 only unless ``--pycpd-100``) and probreg
  (``registration_cpd``, when installed: ``pip install -e .[bench]``).

Printed: medians after a warm-up (compile time apart), ratios ours / baseline, ours / floor and
pycpd / ours from the same process, the fit error against the truth, the largest difference of
``R``, ``s``, ``t`` from the baseline, and the compiled program's temporary buffer size (XLA
``memory_analysis``: the blocked E-step's working set, independent of N x M).

``--counts``: instead, the compile cost of many targets of one length with different valid
counts (the pipeline's case: a gridded target, masked), in the pipeline's ``while_loop`` path
(``tol=1e-5``): the first calls (compile included) and warm calls of ours and the baseline,
alternating, and how many programs each compiled.

Usage::

    nice -n 5 .venv/bin/python experiments/benchmark_cpd.py               # w = 0, 50 and 100
    nice -n 5 .venv/bin/python experiments/benchmark_cpd.py --w 0.1       # the pipeline's w
    nice -n 5 .venv/bin/python experiments/benchmark_cpd.py --pycpd-100   # pycpd at 100 (minutes)
    nice -n 5 .venv/bin/python experiments/benchmark_cpd.py --counts --sizes 50 --w 0.1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

N_ITER = 30
NOISE_MM = 2.0
# FLOPs of one (target, model) pair per EM iteration at the floor: the exponent as 4 FMAs (8),
# a vectorized exp (~8: range reduction + degree-5 polynomial), and the accumulation of P1, PX
# (4 FMAs, 8). Loads, the row sum and the M-step are not counted: a lower bound on the time.
FLOPS_PER_PAIR = 24
MATMUL_N = 1024

# name -> keyword options of ours (``register``, or ``register_coarse_to_fine`` when the options
# name a ``stride``); the baseline runs with no extra option
C2F = {"stride": 2, "coarse_iter": 15}
VARIANTS: dict[str, dict] = {
    "ours": {},
    "ours-trunc": {"estep": "truncated"},
    "c2f": C2F,
    "c2f+trunc": {**C2F, "estep": "truncated"},
}


def cone_grid(n: int, r_bottom=15.0, r_top=20.0, length=80.0):
    """Visible half (x <= 0) of the truncated cone as an n x n height field + validity mask."""
    y, z = np.meshgrid(np.linspace(-r_top, r_top, n), np.linspace(0.0, length, n))
    r = r_bottom + (r_top - r_bottom) * z / length
    mask = np.abs(y) <= r
    x = -np.sqrt(np.clip(r**2 - y**2, 0.0, None))
    return np.stack([x, y, z], -1).reshape(-1, 3), mask.reshape(-1)


def problem(n: int, seed: int = 0):
    """(X, Y, mask, R, s, t): target = posed model + noise (X ~ s R Y + t)."""
    from scipy.spatial.transform import Rotation

    Y, mask = cone_grid(n)
    R = Rotation.from_euler("xyz", [10.0, -15.0, 20.0], degrees=True).as_matrix()
    s, t = 1.1, np.array([400.0, 30.0, 300.0])
    rng = np.random.default_rng(seed)
    X = s * Y @ R.T + t + rng.normal(scale=NOISE_MM, size=Y.shape)
    return X, Y, mask, R, s, t


def _rot_err_deg(Rr, R) -> float:
    from scipy.spatial.transform import Rotation

    return float(np.degrees(Rotation.from_matrix(np.asarray(Rr, float) @ R.T).magnitude()))


def _polar(B):
    U, _, Vt = np.linalg.svd(B)
    return U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))]) @ Vt, float(
        np.cbrt(abs(np.linalg.det(B))))


def _jax_runner(register, method, X, Y, mask, w, opts):
    import jax

    if "stride" in opts:
        from pepperjax.cpd import register_coarse_to_fine as register

    Xf, Yf = X.astype(np.float32), Y.astype(np.float32)

    def once():
        res = register(Xf, Yf, method, w=w, max_iter=N_ITER, tol=0.0, x_mask=mask, y_mask=mask,
                       differentiable=False, **opts)
        jax.block_until_ready(res)
        return res

    return once


def _temp_bytes(module, method, X, Y, mask, w, opts) -> float:
    """Temporary buffers of the compiled registration (XLA memory analysis), bytes."""
    R = module._register
    est = opts.get("estep", "dense")
    extra = {k: v for k, v in opts.items() if k != "estep"}
    args = R._validate(X.astype(np.float32), Y.astype(np.float32), method, w, N_ITER, 0.0, None,
                       mask, mask, None, True, False, batched=False, estep=est, **extra)
    Xc, Yc, xm, ym, w_, tol, s2, o = args
    try:  # ours keeps the target's length in the while-loop path (the run's program)
        Xc, xm = R._compact(Xc, xm, keep_length=not o.differentiable and o.estep == "dense")
    except TypeError:  # the baseline drops masked points by buckets
        Xc, xm = R._compact(Xc, xm)
    Yc, ym = R._compact(Yc, ym)
    try:
        comp = R._register_jit.lower(Xc, Yc, xm, ym, w_, tol, s2, o).compile()
        return float(comp.compiled.memory_analysis().temp_size_in_bytes)
    except Exception:  # an API change of jax / equinox: report nothing rather than fail
        return float("nan")


def _matmul_runner():
    import jax
    import jax.numpy as jnp

    a = jax.random.normal(jax.random.key(0), (MATMUL_N, MATMUL_N), jnp.float32)
    b = jax.random.normal(jax.random.key(1), (MATMUL_N, MATMUL_N), jnp.float32)
    f = jax.jit(lambda a, b: a @ b)

    def once():
        return jax.block_until_ready(f(a, b))

    return once


def _pycpd_runner(method, X, Y, mask, w):
    from pycpd import AffineRegistration, RigidRegistration

    cls = RigidRegistration if method == "rigid" else AffineRegistration
    Xv, Yv = X[mask], Y[mask]

    def once():
        reg = cls(X=Xv, Y=Yv, w=w, max_iterations=N_ITER, tolerance=0.0)
        reg.register()
        if method == "rigid":
            return reg.R.T, float(reg.s), reg.t.ravel()
        R, s = _polar(reg.B.T)
        return R, s, reg.t.ravel()

    return once


def _probreg_runner(method, X, Y, mask, w):
    try:
        from probreg import cpd
    except Exception:
        return None
    Xv, Yv = X[mask], Y[mask]

    def once():
        # probreg registers source (moving) onto target; maxiter with tol=0 runs all 30
        res = cpd.registration_cpd(Yv, Xv, tf_type_name=method, w=w, maxiter=N_ITER, tol=0.0)
        tf = res.transformation
        if method == "rigid":
            return np.asarray(tf.rot), float(tf.scale), np.asarray(tf.t)
        R, s = _polar(np.asarray(tf.b))
        return R, s, np.asarray(tf.t)

    return once


def _time(fn):
    """(wall s, CPU s of this process, result). CPU time is the robust measure on a shared
    machine: it does not count the time other processes hold the cores."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return (time.perf_counter() - t0, time.process_time() - c0), out


def run_case(method: str, n: int, repeats: int, w: float, peers: bool) -> dict:
    """All entries of one (method, grid) in this process, in interleaved rounds."""
    import pepperjax.cpd as ours
    import pepperjax.cpd._baseline as baseline

    X, Y, mask, R, _s, t = problem(n)
    npts = int(mask.sum())
    runners = {name: _jax_runner(ours.register, method, X, Y, mask, w, o)
               for name, o in VARIANTS.items()}
    runners["baseline"] = _jax_runner(baseline.register, method, X, Y, mask, w, {})
    runners["matmul"] = _matmul_runner()
    first, times, fits = {}, {k: [] for k in runners}, {}
    for k, fn in runners.items():  # warm-up: compile
        first[k], fits[k] = _time(fn)
    for _ in range(repeats):
        for k, fn in runners.items():
            dt, fits[k] = _time(fn)
            times[k].append(dt)
    peer_runners = {}
    if peers:
        peer_runners["pycpd"] = _pycpd_runner(method, X, Y, mask, w)
        pr = _probreg_runner(method, X, Y, mask, w)
        if pr is not None:
            peer_runners["probreg"] = pr
    for k, fn in peer_runners.items():
        times[k] = []
        for _ in range(max(1, repeats // 3)):
            dt, fits[k] = _time(fn)
            times[k].append(dt)
            # one of ours right after each peer run: the ratio sees the same load
            dt, _ = _time(runners["ours"])
            times.setdefault(f"ours@{k}", []).append(dt)
    med = {k: float(np.median([x[0] for x in v])) for k, v in times.items()}
    cpu = {k: float(np.median([x[1] for x in v])) for k, v in times.items()}
    rate = 2.0 * MATMUL_N**3 / med["matmul"]
    rate_cpu = 2.0 * MATMUL_N**3 / cpu["matmul"]  # FLOPs per CPU second (all threads)
    out: dict = {"method": method, "n": n, "points": npts, "load": os.getloadavg()[0],
                 "gflops": rate / 1e9,
                 "floor_s": N_ITER * npts * npts * FLOPS_PER_PAIR / rate,
                 "floor_cpu_s": N_ITER * npts * npts * FLOPS_PER_PAIR / rate_cpu, "entries": {}}
    base = fits["baseline"]
    for k in list(runners) + list(peer_runners):
        if k == "matmul":
            continue
        e: dict = {"run_s": med[k], "cpu_s": cpu[k]}
        if k in runners:
            res = fits[k]
            e["compile_s"] = first[k][0] - med[k]
            e["n_iter"] = int(res.n_iter)
            Rr, sr, tr = np.asarray(res.R), float(res.s), np.asarray(res.t)
            e["dR_base"] = float(np.max(np.abs(Rr - np.asarray(base.R))))
            e["ds_base"] = abs(sr - float(base.s))
            e["dt_base_mm"] = float(np.max(np.abs(tr - np.asarray(base.t))))
            mod = baseline if k == "baseline" else ours
            opts = {} if k == "baseline" else VARIANTS[k]
            # coarse-to-fine: the fine stage's program (the larger of its two)
            opts = {o: v for o, v in opts.items() if o not in C2F}
            e["temp_mb"] = _temp_bytes(mod, method, X, Y, mask, w, opts) / 2**20
        else:
            Rr, sr, tr = fits[k]
            e["ours_same_load_s"] = med[f"ours@{k}"]
            e["ours_same_load_cpu_s"] = cpu[f"ours@{k}"]
        e["rot_err_deg"] = _rot_err_deg(Rr, R)
        e["t_err_mm"] = float(np.linalg.norm(np.asarray(tr) - t))
        out["entries"][k] = e
    return out


COUNT_KEEP = (1.0, 0.85, 0.7, 0.55, 0.4)  # shares of the valid target points kept (--counts)


def counts_case(method: str, n: int, w: float) -> dict:
    """Ours and the baseline on targets of one length with several valid counts, alternating
    (a fresh process): first calls (compile included), then warm calls; programs compiled."""
    import jax

    import pepperjax.cpd as ours
    import pepperjax.cpd._baseline as baseline
    from pepperjax.cpd import _register

    X, Y, mask, *_ = problem(n)
    Xf, Yf = X.astype(np.float32), Y.astype(np.float32)
    drop = np.random.default_rng(1).random(mask.shape)
    cache = {"ours": _register._register_jit._cached,
             "baseline": baseline._register._register_jit._cached}
    mods = {"ours": ours, "baseline": baseline}
    before = {k: c._cache_size() for k, c in cache.items()}
    first = {k: [] for k in mods}
    warm = {k: [] for k in mods}
    valid = []
    for phase in (first, warm):
        for keep in COUNT_KEEP:
            xm = mask & (drop < keep)
            if phase is first:
                valid.append(int(xm.sum()))
            for k, mod in mods.items():
                def once(mod=mod, xm=xm):
                    return jax.block_until_ready(mod.register(
                        Xf, Yf, method, w=w, max_iter=N_ITER, tol=1e-5, x_mask=xm, y_mask=mask))
                phase[k].append(_time(once)[0][1])
    return {"method": method, "n": n, "valid": valid, "load": os.getloadavg()[0],
            "programs": {k: c._cache_size() - before[k] for k, c in cache.items()},
            "first_cpu_s": {k: float(sum(v)) for k, v in first.items()},
            "warm_cpu_s": {k: float(sum(v)) for k, v in warm.items()}}


def print_counts(results: list[dict]) -> None:
    print(f"{'grid':>7} {'method':>7} {'valid counts':>28} | {'programs':>13} "
          f"{'first calls CPU s':>21} {'warm CPU s':>15} (ours / baseline)")
    for r in results:
        p, f, wm = r["programs"], r["first_cpu_s"], r["warm_cpu_s"]
        print(f"{r['n']:>3}x{r['n']:<3} {r['method']:>7} {r['valid']!s:>28} | "
              f"{p['ours']:>5} / {p['baseline']:<5} "
              f"{f['ours']:6.2f} / {f['baseline']:6.2f} {f['ours'] / f['baseline']:5.2f} "
              f"{wm['ours']:5.2f} / {wm['baseline']:5.2f} {wm['ours'] / wm['baseline']:4.2f} "
              f"(load {r['load']:.1f})")
    print("first calls: the sum over the valid counts of each first call (compile and run), "
          "CPU s of the process; warm: a second call of each; programs: registration programs "
          "compiled")


def spawn(method: str, n: int, repeats: int, w: float, peers: bool,
          counts: bool = False) -> dict:
    cmd = [sys.executable, "-m", "experiments.benchmark_cpd", "--case", method, str(n),
           "--repeats", str(repeats), "--w", str(w)] + (["--peers"] if peers else [])
    cmd += ["--counts"] if counts else []
    env = dict(os.environ, JAX_PLATFORMS=os.environ.get("JAX_PLATFORMS", "cpu"))
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False, cwd=root)
    if proc.returncode != 0:
        raise RuntimeError(f"case {method} {n} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def print_table(results: list[dict]) -> None:
    hdr = (f"{'grid':>7} {'method':>7} {'pts':>5} {'entry':>11} | {'run s':>7} {'CPU s':>7} "
           f"{'compile':>7} "
           f"{'tmp MB':>6} {'rot°':>5} {'t mm':>5} {'|dR|base':>8} {'|dt|base':>8} | "
           f"{'/base':>5} {'/floor':>6} {'peer/us':>7} (CPU time ratios)")
    print(hdr)
    print("-" * len(hdr))
    for r in results:
        ents = r["entries"]
        ob = ents["ours"]["cpu_s"]
        for k, e in ents.items():
            grid = f"{r['n']:>3}x{r['n']:<3}"
            line = (f"{grid} {r['method']:>7} {r['points']:>5} {k:>11} | {e['run_s']:7.3f} "
                    f"{e['cpu_s']:7.3f} ")
            if "compile_s" in e:
                line += (f"{e['compile_s']:7.2f} {e['temp_mb']:6.2f} {e['rot_err_deg']:5.2f} "
                         f"{e['t_err_mm']:5.2f} {e['dR_base']:8.1e} {e['dt_base_mm']:8.1e} | "
                         f"{e['cpu_s'] / ents['baseline']['cpu_s']:5.2f} "
                         f"{e['cpu_s'] / r['floor_cpu_s']:6.1f} {'-':>7}")
            else:
                line += (f"{'-':>7} {'-':>6} {e['rot_err_deg']:5.2f} {e['t_err_mm']:5.2f} "
                         f"{'-':>8} {'-':>8} | {'-':>5} {'-':>6} "
                         f"{e['cpu_s'] / e['ours_same_load_cpu_s']:7.1f}")
            print(line)
        print(f"{'':>7} {'':>7} {'':>5} {'floor':>11} | {r['floor_s']:7.3f} "
              f"{r['floor_cpu_s']:7.3f}   ({r['gflops']:.0f} GFLOP/s wall by a {MATMUL_N}^2 "
              f"matmul in the same process, {FLOPS_PER_PAIR} FLOPs/pair; ours = "
              f"{ob / r['floor_cpu_s']:.1f} x floor in CPU time; load {r['load']:.1f})")
    print("run s, CPU s: medians after warm-up (wall; CPU time of the process, all threads); "
          "/base, /floor, peer/us: CPU-time ratios in the same process (peer/us: peer / ours "
          "timed right after it);\n|dR|base, |dt|base: largest difference "
          "from the frozen baseline (R entries, t in mm); 30 EM iterations, float32 (ours), "
          "float64 (peers)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs=2, metavar=("METHOD", "N"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--peers", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--pycpd-100", action="store_true", help="also run the peers at 100x100")
    ap.add_argument("--no-peers", action="store_true", help="skip pycpd / probreg")
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 100])
    ap.add_argument("--methods", nargs="+", default=["rigid", "affine"])
    ap.add_argument("--w", type=float, default=0.0,
                    help="outlier weight for all (0: the target's setting; 0.1: the pipeline's)")
    ap.add_argument("--json", help="also write the results here")
    ap.add_argument("--counts", action="store_true",
                    help="compile cost over valid counts of one target length (see above)")
    args = ap.parse_args()
    if args.case:
        method, n = args.case
        if args.counts:
            print(json.dumps(counts_case(method, int(n), args.w)))
            return
        print(json.dumps(run_case(method, int(n), args.repeats, args.w, args.peers)))
        return
    print(f"# cpu count {os.cpu_count()}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, "
          f"load {os.getloadavg()[0]:.1f}, w {args.w}, repeats {args.repeats}")
    results = []
    for n in args.sizes:
        for method in args.methods:
            peers = not args.no_peers and (n <= 50 or args.pycpd_100) and not args.counts
            results.append(spawn(method, n, args.repeats, args.w, peers, args.counts))
            print(f"# done {method} {n}x{n} (load {os.getloadavg()[0]:.1f})", flush=True)
    (print_counts if args.counts else print_table)(results)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
