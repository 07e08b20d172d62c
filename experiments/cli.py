"""The ``pepperjax`` command line: a thin dispatcher onto the Hydra apps of this package.

``pepperjax COMMAND [WORD] [hydra overrides ...]``

Each Hydra command is a plain ``run(cfg)`` function of an app module here and a primary config in
the config tree (:func:`config_dir`); :data:`COMMANDS` pairs them. Commands that take a WORD
(``simulate angle_test``, ``piezo sweep``) turn it into a config-group override. ``report`` is not
a Hydra app: it reads a finished sweep directory.

Adding a command is one import and one entry in :data:`COMMANDS`, e.g.
``"budget": Command(budget.run, "budget", "power and cost budget of the rig")``.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pepperjax.config import config_dir
from pepperjax.config import usage as ux

from . import (
    acquire,
    budget,
    calibration,
    estimate,
    greenhouse,
    monorail,
    piezo,
    posterior,
    prototype1,
    report,
    simulate,
    tables,
)

__all__ = ["COMMANDS", "Command", "config_dir", "main"]


@dataclass(frozen=True)
class Command:
    run: Callable[..., Any]  # a Hydra task taking cfg, or a plain main(argv) if config_name is None
    config_name: str | None  # primary config in the config tree; None: not a Hydra app
    help: str
    word_group: str | None = None  # config group the WORD selects, e.g. "scenario"
    example: str | None = None  # the example of --help (None: the command and its first word)


COMMANDS: dict[str, Command] = {
    "estimate": Command(
        estimate.run, "estimate", "pose + cutting point per measurement",
        example="pepperjax estimate dataset.path=DIR cpd.method=both model.grid=50",
    ),
    "tables": Command(
        tables.run, "tables", "angle test: Tables 3-2/3-3 and figures",
        example="pepperjax tables dataset.path=DIR",
    ),
    "greenhouse": Command(
        greenhouse.run, "greenhouse", "greenhouse scores",
        example="pepperjax greenhouse dataset=greenhouse",
    ),
    "sweep": Command(
        estimate.run, "sweep", "Hydra multirun over parameters (-m)",
        example="pepperjax sweep dataset.path=DIR cpd.method=rigid,affine cloud.dbscan.eps=8,12",
    ),
    "report": Command(
        report.main, None, "one table over all runs of a sweep",
        example="pepperjax report multirun/2026-01-01_12-00-00 --metric mean_total_mm",
    ),
    "simulate": Command(
        simulate.run, "simulate", "write a simulated dataset", word_group="scenario",
        example="pepperjax simulate angle_test out_dir=data/angle_test seed=1",
    ),
    "posterior": Command(
        posterior.run, "posterior_app", "posterior of one measurement",
        example="pepperjax posterior dataset.path=DIR posterior=laplace",
    ),
    "calibration": Command(calibration.run, "calibration", "coverage study of the stem posterior"),
    "piezo": Command(
        piezo.run, "piezo", "piezo sweep | stability | detect", word_group="piezo_task"
    ),
    "acquire": Command(acquire.run, "acquire", "record a dataset on the rig or its twins"),
    "budget": Command(budget.run, "budget", "error budget of the angle test per error source"),
    "monorail": Command(monorail.run, "monorail", "chapter 5 harvester: tables, errata, sweeps"),
    "prototype1": Command(prototype1.run, "prototype1", "Prototype I: Table 3-1, DBSCAN timing"),
}


def _usage_lines() -> str:
    lines = ["usage: pepperjax COMMAND [WORD] [key=value ...]", "", "commands:"]
    for name, cmd in COMMANDS.items():
        word = f" <{cmd.word_group}>" if cmd.word_group else ""
        lines.append(f"  {name + word:<24} {cmd.help}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pepperjax`` console script.

    Returns the exit status: 0, 2 for a usage error (bad command, word, override, path or
    value), 1 for a failure (bad data, a failed run); each error is one line on stderr (and in
    the run's log), tracebacks only with ``--debug`` (see :mod:`pepperjax.config.usage`).
    """
    args, debug = ux.pop_debug(list(sys.argv[1:] if argv is None else argv))
    if not args or args[0] in {"-h", "--help", "help"}:
        print(_usage_text())
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        ux.print_error(f"pepperjax: unknown command {name!r}\n\n{_usage_text()}")
        return ux.EXIT_USAGE
    cmd = COMMANDS[name]
    prog = f"pepperjax {name}"
    if cmd.config_name is not None and any(a in {"-h", "--help"} for a in rest):
        print(ux.help_text(name, cmd, config_dir(), cmd.example))
        return 0
    try:
        if cmd.config_name is None:
            return int(cmd.run(rest) or 0)
        if cmd.word_group is not None:
            choices = ux.choices(config_dir(), cmd.word_group)
            if not rest or "=" in rest[0] or rest[0].startswith("-"):
                ux.print_error(
                    f"{prog}: name a {cmd.word_group} first, one of: {', '.join(choices)} "
                    f"(e.g. '{prog} {choices[0] if choices else '...'}'); see '{prog} --help'"
                )
                return ux.EXIT_USAGE
            if choices and rest[0] not in choices:
                ux.print_error(
                    f"{prog}: unknown {cmd.word_group} {rest[0]!r}; one of: {', '.join(choices)}"
                )
                return ux.EXIT_USAGE
            rest = [f"{cmd.word_group}={rest[0]}", *rest[1:]]
        if name == "sweep" and not any(a in {"-m", "--multirun"} for a in rest):
            rest = ["--multirun", *rest]
        return _run_hydra(cmd.run, cmd.config_name, name, rest, debug)
    except SystemExit as e:  # argparse of a plain command: it printed its message
        return e.code if isinstance(e.code, int) else ux.EXIT_USAGE
    except Exception as exc:
        if debug:
            raise
        code, msg = ux.explain(exc, prog)
        ux.print_error(msg)
        return code


def _usage_text() -> str:
    return _usage_lines() + "\n\n'pepperjax COMMAND --help' lists a command's choices and settings."


def _run_hydra(
    run: Callable[..., Any], config_name: str, name: str, overrides: list[str], debug: bool
) -> int:
    """Run a Hydra app; errors come back as exit statuses with one printed line each."""
    import hydra

    prog = f"pepperjax {name}"
    task = ux.GuardedTask(run, prog, debug)
    app = hydra.main(version_base="1.3", config_path=str(config_dir()), config_name=config_name)(
        task
    )
    if not any(o.startswith("hydra.job.name=") for o in overrides):
        overrides = [*overrides, f"hydra.job.name={name}"]  # the log is NAME.log, not cli.log
    multirun = any(o in {"-m", "--multirun"} for o in overrides)
    if multirun:  # failed runs are collected in this process, whatever the launcher
        overrides.append("+hydra.callbacks.pepperjax_failures._target_="
                         "pepperjax.config.usage.SweepFailures")
    saved, saved_env = sys.argv, os.environ.get("HYDRA_FULL_ERROR")
    sys.argv = [prog, *overrides]
    os.environ["HYDRA_FULL_ERROR"] = "1"  # composition errors raise here, not print + exit(1)
    try:
        app()
    finally:
        sys.argv = saved
        if saved_env is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_env
    failures = ux.sweep_failures() if multirun else task.failures
    if not failures:
        return 0
    if multirun:
        ux.print_error(
            f"{prog}: {len(failures)} run(s) of the sweep failed (each run folder with a "
            f"{ux.FAILED_RUN} says why; 'pepperjax report DIR' lists them):"
        )
    for _, msg in failures:
        ux.print_error(("  " if multirun else "") + msg)
    return max(code for code, _ in failures) if not multirun else ux.EXIT_FAILURE


if __name__ == "__main__":
    raise SystemExit(main())
