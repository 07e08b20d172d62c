"""``pepperjax calibration``: fit the stem posterior's discrepancy on training scenes, report on
held-out ones.

cfg -> :mod:`pepperjax.posterior.calibration` -> files. Training and held-out greenhouse scenes
(simulated once per seed into ``cache_dir``, or given as folders) go through the pipeline (rigid
and affine CPD) and the Laplace model posterior; the per-fruit table is cached as parquet (keyed
by the dataset and the settings), so a refit costs seconds. Writes into the Hydra run directory:
``coverage.md`` / ``coverage.csv`` (held-out coverage per CPD method and scenario), ``touch.csv``,
``touch_curves.csv`` and ``touch_tradeoff.png`` (share sent vs misses caught for each ranking),
``terms.yaml`` (the fitted discrepancy, touch-check rule and thresholds per CPD method, keyed by
the rig profile ``calibration.rig``, in the form of ``configs/posterior/*.yaml``),
``reliability.png`` and ``cases.parquet``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import pandas as pd

log = logging.getLogger("pepperjax.calibration")

__all__ = ["run"]


def _table(path: Path, name: str, cfg: Any, c: Any, method: Any, cache: Path) -> pd.DataFrame:
    from pepperjax import io
    from pepperjax.config import to_plain
    from pepperjax.posterior import FEATURES, ModelOptions, StemPrior, calibration

    sections = {k: to_plain(cfg[k]) for k in ("vision", "cloud", "model", "cpd")}
    for k, off in (("coarse_stride", 1), ("coarse_iter", 0)):  # exact EM: keys of before
        if sections["cpd"].get(k) == off:
            sections["cpd"].pop(k)
    glare = _pipeline_config(cfg).vision.hotspot_max_area  # as resolved for the rig
    if glare is None or not math.isfinite(glare):  # every glare region filled: keys of before
        sections["vision"].pop("hotspot_max_area", None)
    else:
        sections["vision"]["hotspot_max_area"] = glare
    key = json.dumps(
        sections
        | {"path": str(path), "methods": list(c.cpd_methods), "posterior": repr(method),
           "options": to_plain(c.options), "prior": to_plain(c.prior),
           "features": list(FEATURES)}
        | ({} if str(c.get("rig", "ideal")) == "ideal" else {"rig": str(c.rig)}),
        sort_keys=True, default=str,
    )  # fmt: skip
    out = cache / f"table-{name}-{hashlib.sha1(key.encode()).hexdigest()[:10]}.parquet"
    if out.exists():
        return pd.read_parquet(out)
    t0 = time.perf_counter()
    ds = io.open_dataset(path)
    pcfg = _pipeline_config(cfg)
    cases = calibration.collect_cases((ds.get(i) for i in ds.ids), pcfg, dataset=name,
                                      methods=tuple(c.cpd_methods))  # fmt: skip
    table = calibration.posterior_table(
        cases, method=method, options=ModelOptions(**to_plain(c.options)),
        prior=StemPrior(**to_plain(c.prior)), model=pcfg.model,
    )  # fmt: skip
    cache.mkdir(parents=True, exist_ok=True)
    table.to_parquet(out)
    log.info("%s: %d rows in %.0f s", name, len(table), time.perf_counter() - t0)
    return table


def _pipeline_config(cfg: Any) -> Any:
    """The estimator's settings for the scenes of ``calibration.rig``: as ``pepperjax estimate
    rig=<that profile>`` builds them (the profile's registration row when ``vision.centre_row_px``
    is unset), so that the fitted terms see the estimates they will be used on."""
    from pepperjax.config import pipeline_config, to_plain

    plain = to_plain(cfg)
    rig = str(plain["calibration"].get("rig", "ideal"))
    return pipeline_config(plain if rig == "ideal" else plain | {"rig": {"name": rig}})


def _datasets(split: Any, cache: Path, rig: str = "ideal") -> list[tuple[str, Path]]:
    from pepperjax.sim import scenes

    if split.get("paths"):
        return [(Path(str(p)).name, Path(str(p))) for p in split.paths]
    out = []
    tag = "" if rig == "ideal" else f"-{rig}"
    for seed in split.seeds:
        d = cache / f"greenhouse-seed{int(seed)}-n{int(split.n_fruits)}{tag}"
        if not (d / ".complete").exists():
            log.info("simulating greenhouse seed %d (rig %s) into %s", seed, rig, d)
            scenes.greenhouse(d, seed=int(seed), n_fruits=int(split.n_fruits), progress=False,
                              rig=None if rig == "ideal" else rig)  # fmt: skip
            (d / ".complete").write_text("done\n")
        out.append((d.name, d))
    return out


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax calibration``."""
    import yaml

    from pepperjax.config import to_plain
    from pepperjax.posterior import Emcee, Laplace, calibration

    c = cfg.calibration
    cache = Path(str(c.cache_dir)).expanduser()
    rig = str(c.get("rig", "ideal"))
    lap = Laplace(**to_plain(c.laplace))
    tables = {}
    for split in ("train", "test"):
        given = c[split].get("paths") or c[split].get("seeds")
        if (split == "test" and c.get("cv_only")) or (c.get("tables_only") and not given):
            continue
        parts = [_table(p, n, cfg, c, lap, cache) for n, p in _datasets(c[split], cache, rig)]
        tables[split] = pd.concat(parts, ignore_index=True)
    if c.get("tables_only"):  # fill the per-fruit cache (one split may be empty), no fit
        rows = {k: len(v) for k, v in tables.items()}
        print(f"tables cached in {cache}: {rows}")
        return {"rows": rows}
    touch = to_plain(c.touch)
    caught = touch.get("caught")
    study = dict(
        features=tuple(c.features), ridge=float(c.ridge), level=float(c.level),
        cost_miss=float(c.costs.miss), cost_check=float(c.costs.check),
        radius=float(c.capture_radius_mm), n_groups=int(c.n_groups), touch_rule=str(touch["rule"]),
        miss_features=tuple(touch.get("features") or c.features), miss_c=float(touch["c"]),
        tails=str(c.get("tails", "t")), miss_caught=None if caught is None else float(caught),
    )  # fmt: skip
    if c.get("cv"):
        _cross_validate(tables["train"], to_plain(c.cv), study)
        if c.get("cv_only"):
            return {"cv": str(Path.cwd() / "cv.csv")}
    res = calibration.run_study(tables["train"], tables["test"], **study)
    here = Path.cwd()
    res.coverage.to_csv(here / "coverage.csv", index=False)
    res.touch.to_csv(here / "touch.csv", index=False)
    res.curves.to_csv(here / "touch_curves.csv", index=False)
    report = [
        f"rig: {rig}; train: {sorted(set(tables['train']['dataset']))} "
        f"({len(tables['train'])} rows); "
        f"held out: {sorted(set(tables['test']['dataset']))} ({len(tables['test'])} rows)",
        "", "## coverage (held out)", calibration.markdown(res.coverage),
        "", "## touch check (held out)", calibration.markdown(res.touch),
    ]  # fmt: skip
    if int(c.n_emcee) > 0:  # emcee on a spread of held-out fruits, under the Laplace-fitted terms
        sub = calibration.spread(tables["test"], int(c.n_emcee))
        cases = [x for n, p in _datasets(c.test, cache, rig)
                 for x in _cases_of(p, n, cfg, c, sub)]  # fmt: skip
        em = calibration.posterior_table(cases, method=Emcee(**to_plain(c.emcee)))
        em.to_parquet(here / "emcee_cases.parquet")
        ev = calibration.evaluate(em, {m: t["scale_model"] for m, t in res.terms.items()})
        tab = calibration.coverage_table(ev).assign(posterior="emcee")
        tab["median_seconds"] = em.groupby("cpd_method")["seconds"].median().to_numpy()
        report += [
            "",
            "## emcee (held-out subset, Laplace-fitted terms)",
            calibration.markdown(tab),
        ]
    (here / "coverage.md").write_text("\n".join(report) + "\n")
    pd.concat([tables["train"].assign(split="train"), res.evaluated["scale_model"].assign(
        split="test")], ignore_index=True).drop(columns=[f"cov_{q:.2f}" for q in
        calibration.LEVELS_CURVE]).to_parquet(here / "cases.parquet")  # fmt: skip
    fig = calibration.reliability_figure(res.evaluated["scale_model"], here / "reliability.png",
                                         title=f"held-out scenes, rig {rig}")  # fmt: skip
    ops = res.touch[(res.touch["kind"] == "scale_model") & (res.touch["scenario"] == "all")]
    calibration.touch_tradeoff_figure(res.curves, ops, here / "touch_tradeoff.png",
                                      title=f"held out, rig {rig}")  # fmt: skip
    terms = {
        "rig": rig,
        "discrepancy": {m: t["scale_model"].to_config() for m, t in res.terms.items()},
        "threshold_by_method": res.thresholds,
        "touch_rule": {m: r.to_config() for m, r in res.rules.items()},
    }
    (here / "terms.yaml").write_text(yaml.safe_dump(terms, sort_keys=False))
    print("\n".join(report))
    print(f"figure: {fig}\nterms: {here / 'terms.yaml'}")
    return {"coverage": res.coverage.to_dict("records"), "thresholds": res.thresholds}


_CV_KEYS = {"features": "features", "touch_features": "miss_features", "caught": "miss_caught",
            "n_groups": "n_groups", "tails": "tails", "touch_rule": "touch_rule"}  # fmt: skip


def _cross_validate(train: pd.DataFrame, cv: dict, study: dict) -> pd.DataFrame:
    """``calibration.cv``: leave one training dataset out per candidate (name -> settings that
    replace the study's: features, touch_features, caught, n_groups, tails, touch_rule); writes
    cv.csv and cv.md (the ``all`` rows and the per-scenario 90 % coverage)."""
    from pepperjax import ConfigError
    from pepperjax.posterior import calibration

    cands = {}
    for name, kw in cv.items():
        unknown = sorted(set(kw or {}) - set(_CV_KEYS))
        if unknown:
            raise ConfigError(f"calibration.cv.{name}.{unknown[0]}", kw[unknown[0]],
                              f"unknown; one of {sorted(_CV_KEYS)}")  # fmt: skip
        items = (kw or {}).items()
        cands[str(name)] = {_CV_KEYS[k]: tuple(v) if isinstance(v, list) else v for k, v in items}
    t0 = time.perf_counter()
    res = calibration.cross_validate(train, cands, **study)
    res.to_csv(Path.cwd() / "cv.csv", index=False)
    allr = res[res["scenario"] == "all"].drop(columns=["scenario"])
    per = res[res["scenario"] != "all"].pivot_table(
        index=["candidate", "cpd_method"], columns="scenario", values="coverage_90"
    ).add_prefix("coverage_90 ").reset_index()  # fmt: skip
    text = [f"leave-one-dataset-out over {sorted(set(train['dataset']))} ({len(train)} rows), "
            f"{time.perf_counter() - t0:.0f} s", "", "## all", calibration.markdown(allr), "",
            "## 90 % coverage by scenario", calibration.markdown(per)]  # fmt: skip
    (Path.cwd() / "cv.md").write_text("\n".join(text) + "\n")
    print("\n".join(text))
    return res


def _cases_of(path: Path, name: str, cfg: Any, c: Any, sub: pd.DataFrame) -> list:
    from pepperjax import io
    from pepperjax.posterior import calibration

    ids = sorted(set(sub.loc[sub["dataset"] == name, "id"]))
    if not ids:
        return []
    ds = io.open_dataset(path)
    pcfg = _pipeline_config(cfg)
    cases = calibration.collect_cases((ds.get(i) for i in ids), pcfg, dataset=name,
                                      methods=tuple(c.cpd_methods))  # fmt: skip
    keep = set(zip(sub["id"], sub["cpd_method"], strict=True))
    return [x for x in cases if (x.id, x.estimate.method) in keep]
