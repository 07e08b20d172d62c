"""Hydra apps on a command line: one-line errors, guarded tasks, ``--help`` from a config tree.

The ``pepperjax`` dispatcher (``pepperjax_apps.cli``) runs each app through :class:`GuardedTask`
and prints what :func:`explain` and :func:`help_text` say; nothing here knows the commands.

Every expected failure ends in one line on stderr naming what is wrong and what to do, with exit
status 2 for a usage error (a bad path, override, option or value) and 1 for a failure (bad data,
a run that failed); the same line, with the full traceback, goes to the run's log. Tracebacks
reach the terminal only with ``--debug`` (or ``hydra.verbose=...``).
"""

from __future__ import annotations

import json
import logging
import sys
import textwrap
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from pepperjax import ConfigError, DataError, InputError

__all__ = [
    "EXIT_FAILURE",
    "EXIT_USAGE",
    "FAILED_RUN",
    "GuardedTask",
    "SweepFailures",
    "choices",
    "explain",
    "help_text",
    "pop_debug",
    "print_error",
    "sweep_failures",
]

EXIT_USAGE = 2
EXIT_FAILURE = 1
FAILED_RUN = "failed.json"
"""Written into the run directory of a run that failed: ``{"error", "kind", "overrides"}``."""

log = logging.getLogger("pepperjax")


def pop_debug(args: list[str]) -> tuple[list[str], bool]:
    """Remove ``--debug`` from ``args``; debug is also on with a ``hydra.verbose=`` override."""
    debug = "--debug" in args
    rest = [a for a in args if a != "--debug"]
    debug = debug or any(a.startswith("hydra.verbose=") for a in rest)
    return rest, debug


def _hydra_usage_errors() -> tuple[type[BaseException], ...]:
    try:
        from hydra.errors import (
            ConfigCompositionException,
            MissingConfigException,
            OverrideParseException,
        )
        from omegaconf.errors import OmegaConfBaseException
    except ImportError:  # pragma: no cover
        return ()
    return (
        ConfigCompositionException,
        MissingConfigException,
        OverrideParseException,
        OmegaConfBaseException,
    )


def _one_line(text: object) -> str:
    lines = [s.strip() for s in str(text).splitlines() if s.strip()]
    return "; ".join(lines[:3]) if lines else ""


def _first_line(text: object) -> str:
    lines = [s.strip() for s in str(text).splitlines() if s.strip()]
    return lines[0] if lines else ""


def explain(exc: BaseException, prog: str) -> tuple[int, str]:
    """``(exit status, one-line message)`` for an exception raised by a command."""
    hint = f"see '{prog} --help'"
    if isinstance(exc, ConfigError | InputError):
        return EXIT_USAGE, f"{prog}: {exc}; {hint}"
    if isinstance(exc, _hydra_usage_errors()):
        text = _first_line(exc).rstrip(".")
        cause = _first_line(exc.__cause__) if exc.__cause__ is not None else ""
        if cause and cause not in text:
            text = f"{text}: {cause}"
        return EXIT_USAGE, f"{prog}: bad override: {text}; {hint}"
    if isinstance(exc, DataError):
        return EXIT_FAILURE, f"{prog}: {_one_line(exc)}; check the dataset (or pass another)"
    if isinstance(exc, FileNotFoundError | NotADirectoryError | PermissionError):
        return EXIT_USAGE, f"{prog}: {_one_line(exc)}; check the path"
    text = _one_line(exc) or type(exc).__name__
    return (
        EXIT_FAILURE,
        f"{prog}: failed: {type(exc).__name__}: {text}; "
        "rerun with --debug for the traceback",
    )


def _to_log_files(level: int, msg: str, exc: BaseException | None) -> bool:
    """Write a record (with its traceback) to the root logger's file handlers only (the run's
    log), not to the console. Returns whether there was a log file."""
    rec = logging.LogRecord("pepperjax", level, __file__, 0, msg, None,
                            (type(exc), exc, exc.__traceback__) if exc is not None else None)
    done = False
    for h in logging.getLogger().handlers:
        if isinstance(h, logging.FileHandler):
            h.handle(rec)
            done = True
    return done


class _NoTraceback(logging.Formatter):
    """A console formatter that leaves out tracebacks (they go to the log file only)."""

    def __init__(self, inner: logging.Formatter | None):
        super().__init__()
        self.inner = inner or logging.Formatter()

    def format(self, record: logging.LogRecord) -> str:
        saved = record.exc_info, record.exc_text, record.stack_info
        record.exc_info = record.exc_text = record.stack_info = None
        try:
            return self.inner.format(record)
        finally:
            record.exc_info, record.exc_text, record.stack_info = saved


def _quiet_console() -> None:
    for h in logging.getLogger().handlers:
        if isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler):
            if not isinstance(h.formatter, _NoTraceback):
                h.setFormatter(_NoTraceback(h.formatter))


class GuardedTask:
    """A Hydra task that never lets an exception out to Hydra.

    The exception's one-line explanation (:func:`explain`) and traceback go to the run's log and
    to ``failed.json`` in the run directory (so that ``pepperjax report`` lists failed runs of a
    sweep); the explanation is kept in :attr:`failures` for the dispatcher to print and to set
    the exit status. The other runs of a sweep go on. With ``debug`` the traceback is printed too.
    """

    def __init__(self, run: Callable[..., Any], prog: str, debug: bool = False):
        self.run = run
        self.prog = prog
        self.debug = debug
        self.failures: list[tuple[int, str]] = []

    def __call__(self, cfg: Any) -> Any:
        for noisy in ("jax", "absl", "matplotlib", "PIL"):  # Hydra sets the root logger to INFO
            logging.getLogger(noisy).setLevel(logging.WARNING)
        if not self.debug:
            _quiet_console()
        try:
            return self.run(cfg)
        except Exception as exc:
            code, msg = explain(exc, self.prog)
            self.failures.append((code, msg))
            _to_log_files(logging.ERROR, msg, exc)
            if self.debug:
                traceback.print_exception(exc, file=sys.stderr)
            try:
                from hydra.core.hydra_config import HydraConfig

                hc = HydraConfig.get()
                out = Path(hc.runtime.output_dir)
                overrides = list(hc.overrides.task)
            except Exception:  # not under Hydra
                return None
            (out / FAILED_RUN).write_text(
                json.dumps(
                    {
                        "error": msg,
                        "kind": "usage" if code == EXIT_USAGE else "failure",
                        "overrides": overrides,
                        "traceback": traceback.format_exception(exc),
                    },
                    indent=2,
                )
            )
            return None


_SWEEP_FAILURES: list[tuple[int, str]] = []


class SweepFailures:
    """Hydra callback (``hydra.callbacks``): at the end of a multirun, in the launching process,
    collect the ``failed.json`` of its runs (the launcher may have run them in other processes)."""

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        _SWEEP_FAILURES.clear()

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        root = Path(str(config.hydra.sweep.dir))
        for path in sorted(root.rglob(FAILED_RUN)):
            try:
                data = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError):
                data = {}
            code = EXIT_USAGE if data.get("kind") == "usage" else EXIT_FAILURE
            run = path.parent.relative_to(root)
            _SWEEP_FAILURES.append((code, f"run {run}: {data.get('error', 'failed')}"))

    # the other callback hooks: nothing to do
    def on_run_start(self, config: Any, **kwargs: Any) -> None: ...
    def on_run_end(self, config: Any, **kwargs: Any) -> None: ...
    def on_job_start(self, config: Any, **kwargs: Any) -> None: ...
    def on_job_end(self, config: Any, job_return: Any, **kwargs: Any) -> None: ...


def sweep_failures() -> list[tuple[int, str]]:
    """What :class:`SweepFailures` collected at the end of the last multirun."""
    return list(_SWEEP_FAILURES)


# ----------------------------------------------------------------------------------------------
# --help

def choices(config_dir: Path, group: str) -> list[str]:
    """The options of a config group: the YAML file names in ``config_dir/group``."""
    d = config_dir / group
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def _load(config_dir: Path, config_name: str) -> dict:
    try:
        doc = yaml.safe_load((config_dir / f"{config_name}.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _parents(config_dir: Path, doc: dict) -> list[str]:
    """Primary configs a defaults list extends (plain names, e.g. ``- estimate``)."""
    return [
        item
        for item in doc.get("defaults", []) or []
        if isinstance(item, str) and item != "_self_" and (config_dir / f"{item}.yaml").is_file()
    ]


def _defaults(config_dir: Path, config_name: str, _seen: tuple = ()) -> list[tuple[str, str]]:
    """``(group, default option)`` of a primary config's defaults list, with those of the
    primary configs it extends (its own choices win)."""
    doc = _load(config_dir, config_name)
    out: dict[str, str] = {}
    for item in doc.get("defaults", []) or []:
        if isinstance(item, str) and item in _parents(config_dir, doc) and item not in _seen:
            out.update(_defaults(config_dir, item, (*_seen, config_name)))
        elif isinstance(item, dict):
            for k, v in item.items():
                group = str(k).split("@")[0].lstrip("+").removeprefix("override ").strip()
                if group.startswith("hydra/") or group == "_self_":
                    continue
                out[group] = str(v)
    return list(out.items())


def _top_keys(config_dir: Path, config_name: str, _seen: tuple = ()) -> list[str]:
    """A primary config's own settings (not config groups), with those of the configs it
    extends."""
    doc = _load(config_dir, config_name)
    keys: list[str] = []
    for parent in _parents(config_dir, doc):
        if parent not in _seen:
            keys += _top_keys(config_dir, parent, (*_seen, config_name))
    groups = {g for g, _ in _defaults(config_dir, config_name)}
    for k in doc:
        k = str(k)
        if k in ("defaults", "hydra") or k.startswith("_") or k in groups or k in keys:
            continue
        keys.append(k)
    return keys


def help_text(name: str, cmd: Any, config_dir: Path, example: str | None = None) -> str:
    """``pepperjax NAME --help``: what the command does, the choices of its WORD, the config
    groups it composes (with their options), its own settings and an example.

    ``cmd`` has the fields of the dispatcher's ``Command``: ``help``, ``config_name`` (the primary
    config in ``config_dir``) and ``word_group`` (the group its first word selects, or None).
    """
    word = f" <{cmd.word_group}>" if cmd.word_group else ""
    lines = [f"pepperjax {name}: {cmd.help}", "",
             f"usage: pepperjax {name}{word} [key=value ...] [--debug]"]
    if cmd.word_group:
        words = choices(config_dir, cmd.word_group)
        lines += ["", f"{cmd.word_group} (the first word), one of:"]
        lines += [f"  {c}" for c in words] or ["  (none found)"]
    groups = [(g, d) for g, d in _defaults(config_dir, cmd.config_name) if g != cmd.word_group]
    if groups:
        lines += ["", "config groups (choose with group=option; set a key with group.key=value):"]
        for g, d in groups:
            opts = ", ".join(choices(config_dir, g)) or d
            lines.append(f"  {g:<12} default {d:<12} options: {opts}")
            keys = _top_keys(config_dir / g, d)
            if keys:
                lines.append(textwrap.fill(
                    "keys: " + ", ".join(f"{g}.{k}" for k in keys), width=100,
                    initial_indent=" " * 15, subsequent_indent=" " * 21,
                ))
    keys = _top_keys(config_dir, cmd.config_name)
    if keys:
        lines += ["", "settings: " + ", ".join(keys)]
    if example is None:
        first = choices(config_dir, cmd.word_group)[:1] if cmd.word_group else []
        example = " ".join(["pepperjax", name, *first])
    lines += [
        "",
        f"example: {example}",
        "",
        f"'pepperjax {name} --cfg job' prints the composed config; --debug shows tracebacks.",
    ]
    return "\n".join(lines)


def print_error(msg: str) -> None:
    """Print one error message to stderr."""
    print(msg, file=sys.stderr)
