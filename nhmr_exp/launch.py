"""Launching a run or a sweep from the command line: the overrides and Hydra flags parsed, the
config composed once with Hydra's Compose API and checked (values, paths, the code that the
``hydra`` node names, the launcher), the output folder prepared and locked, the progress of a
sweep watched, and the ``@hydra.main`` function of :mod:`nhmr_exp.app` called with ``sys.argv``
set as a console script would.  Bad input is one line ``error: ...`` and exit 2.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import secrets
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import cast

import typer

from nhmr_exp.hydra_errors import compose_error_line, describe_compose_error
from nhmr_exp.paths import CONF_DIR


def groups() -> dict[str, list[str]]:
    """Config groups of ``conf/`` and their options (file stems), for help and completion."""
    out: dict[str, list[str]] = {}
    for d in sorted(p for p in CONF_DIR.iterdir() if p.is_dir() and p.name != "hydra"):
        out[d.name] = sorted(f.stem for f in d.glob("*.yaml"))
    return out


def groups_help() -> str:
    lines = ["Config groups (group=option):"]
    lines += [f"{g}: {', '.join(opts)}" for g, opts in groups().items()]
    lines.append("Launchers: hydra/launcher=basic|joblib|submitit_local|slurm|ray_local|ray")
    return "\n\n".join(lines)


HYDRA_FLAGS_WITH_VALUE = {
    "--cfg",
    "-c",
    "--package",
    "-p",
    "--config-path",
    "-cp",
    "--config-name",
    "-cn",
    "--config-dir",
    "-cd",
    "--experimental-rerun",
}
#: flags whose value is optional (Hydra's --info [all|config|...])
INFO_VALUES = {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"}
HYDRA_FLAGS_OPTIONAL_VALUE = {"--info": INFO_VALUES, "-i": INFO_VALUES}
#: flags that only print something: nothing is checked or run
INFO_FLAGS = {"--cfg", "-c", "--info", "-i", "--help", "-h", "--hydra-help", "--version", "--shell-completion", "-sc"}
#: keys whose values must stay inside the folder the user named
PATH_KEYS = ("hydra.sweep.subdir", "hydra.job.name", "hydra.run.dir")
#: launcher parameters that must be positive when set (submitit, slurm, ray)
POSITIVE_LAUNCHER_KEYS = ("timeout_min", "cpus_per_task", "tasks_per_node", "nodes", "mem_gb", "array_parallelism")
STATUSES_FINAL = ("completed", "diverged", "failed", "interrupted")


def err(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def stamp() -> str:
    """A folder name that cannot collide when two runs start in the same second."""
    return time.strftime("%Y-%m-%d_%H-%M-%S") + f"_{os.getpid()}-{secrets.token_hex(2)}"


# ---------------------------------------------------------------------------
# arguments
# ---------------------------------------------------------------------------


def _split(args: list[str]) -> tuple[list[str], list[str]]:
    """Separate Hydra flags (with their values) from overrides."""
    flags, overrides = [], []
    i = 0
    while i < len(args):
        a = args[i]
        i += 1
        name = a.split("=", 1)[0]
        if a in HYDRA_FLAGS_WITH_VALUE:
            flags.append(a)
            if i < len(args):
                flags.append(args[i])
                i += 1
        elif a in HYDRA_FLAGS_OPTIONAL_VALUE:
            flags.append(a)
            if i < len(args) and args[i] in HYDRA_FLAGS_OPTIONAL_VALUE[a]:
                flags.append(args[i])
                i += 1
        elif name in HYDRA_FLAGS_WITH_VALUE or a.startswith("-"):
            flags.append(a)
        else:
            overrides.append(a)
    return flags, overrides


def _flag(flags: list[str], *names: str) -> str | None:
    """The value of a Hydra flag (``--config-dir D`` or ``--config-dir=D``), or None."""
    for i, f in enumerate(flags):
        key, eq, val = f.partition("=")
        if key in names:
            if eq:
                return val
            return flags[i + 1] if i + 1 < len(flags) else ""
    return None


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def has_override(overrides: list[str], key: str) -> bool:
    return any(_key(o) == key for o in overrides)


def _is_group(key: str) -> bool:
    key = key.lstrip("+~").split("@")[0]
    return key.startswith("hydra/") or (CONF_DIR / key).is_dir()


def _parse(overrides: list[str]):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create().parse_overrides(list(overrides))


def _axes(overrides: list[str]):
    """First value of every override, the group axes (index, other values), the value axes
    (key, every value) and whether every sweep axis could be enumerated (interval()/tag() and
    glob() sweeps cannot be here)."""
    first: list[str | None] = []
    group_axes: list[tuple[int, list[str]]] = []
    value_axes: list[tuple[str, list[str]]] = []
    enumerable = True
    for i, ov in enumerate(_parse(overrides)):
        if not ov.is_sweep_override():
            first.append(ov.input_line)
            continue
        key = ov.get_key_element()
        try:
            values = [f"{key}={v}" for v in ov.sweep_string_iterator()]
        except Exception:  # noqa: BLE001 - interval() for optuna, glob() needs the config loader
            enumerable = False
            first.append(None)
            continue
        first.append(values[0])
        if _is_group(key):
            group_axes.append((i, values[1:]))
        elif not key.startswith(("hydra.", "+", "~")):
            value_axes.append((key, values))
    return first, group_axes, value_axes, enumerable


def _n_jobs(overrides: list[str]) -> int:
    """Number of jobs of a basic sweep over ``overrides`` (-1 if it cannot be enumerated)."""
    n = 1
    for ov in _parse(overrides):
        if ov.is_sweep_override():
            try:
                n *= len(list(ov.sweep_string_iterator()))
            except Exception:  # noqa: BLE001
                return -1
    return n


def _check_sweep_syntax(overrides: list[str]) -> None:
    """interval()/tag() sweeps need an optimising sweeper: one line instead of Hydra's error."""
    for o in overrides:
        if any(f"{fn}(" in o.split("=", 1)[-1] for fn in ("interval", "tag")):
            err(
                f"{o}: interval()/tag() sweeps need an optimising sweeper "
                "plugin, which the project does not use; the basic sweeper takes lists, range() and choice(); "
                "to tune gains with Optuna: nhmr-exp fair"
            )


def _check_paths(hydra_node) -> None:
    """Refuse ``..`` (and absolute sub-folders) that would write outside the folder the user named."""
    from omegaconf import OmegaConf

    raw = cast(dict, OmegaConf.to_container(hydra_node, resolve=False))  # hydra_node: a DictConfig
    values = {
        "hydra.sweep.subdir": str(raw["sweep"]["subdir"]),
        "hydra.job.name": str(raw["job"]["name"]),
        "hydra.run.dir": str(raw["run"]["dir"]),
    }
    for key in ("hydra.sweep.subdir", "hydra.run.dir"):
        if not values[key].strip() or Path(values[key]) == Path("."):
            what = "each job of a sweep needs its own folder" if "subdir" in key else "a run needs its own folder"
            err(f"{key}={values[key]!r}: must name a folder ({what}; the default is kept if you leave it out)")
    sub = values["hydra.sweep.subdir"]
    if Path(sub).is_absolute() or ".." in Path(sub).parts:
        err(f"hydra.sweep.subdir={sub}: must stay inside hydra.sweep.dir (a relative path without '..')")
    name = values["hydra.job.name"]
    if "/" in name or "\\" in name or name in ("", ".", ".."):
        err(f"hydra.job.name={name}: must be a plain name (no '/', not '..'); it names files in the job folder")
    parts = Path(values["hydra.run.dir"]).parts
    inner = parts[next((i for i, p in enumerate(parts) if p != ".."), len(parts)) :]
    if ".." in inner:
        err(
            f"hydra.run.dir={values['hydra.run.dir']}: '..' after the start of the path leaves the folder it "
            "names; write the folder without '..' (leading '../' is fine)"
        )


#: packages whose classes Hydra's own nodes (launcher, sweeper, callbacks) may name beside the
#: trusted modules: Hydra itself (its basic launcher and sweeper, its callbacks) and the namespace
#: package of its installed plugins (joblib, submitit, Ray launchers)
HYDRA_MODULES = ("hydra", "hydra_plugins")


def _check_hydra_code(hydra_node) -> None:
    """Nothing in the ``hydra`` node may name code outside Hydra's plugins and the trusted modules:
    ``_target_`` of the launcher, sweeper and callbacks, and logging's ``()`` factories (checked
    as strings, before Hydra imports or calls anything)."""
    from omegaconf import OmegaConf

    from nhmr_exp.experiment import ConfigError
    from nhmr_exp.experiment.checks import check_trusted, check_trusted_targets

    raw = cast(dict, OmegaConf.to_container(hydra_node, resolve=False))
    try:
        for key in ("launcher", "sweeper", "callbacks"):
            check_trusted_targets(raw.get(key) or {}, f"hydra.{key}", also=HYDRA_MODULES)

        def factories(node, key: str) -> None:
            if isinstance(node, dict):
                for k, v in node.items():
                    if k == "()":
                        check_trusted(key, v, field="()")
                    else:
                        factories(v, f"{key}.{k}")

        for key in ("job_logging", "hydra_logging"):
            factories(raw.get(key) or {}, f"hydra.{key}")
    except ConfigError as exc:
        err(str(exc))


def _check_launcher(hydra_node) -> None:
    """Launcher parameters Hydra would only reject (over many lines) once the sweep starts."""
    launcher = hydra_node.launcher
    target = str(launcher.get("_target_", ""))
    if "n_jobs" in launcher and launcher.n_jobs is not None:
        n = launcher.n_jobs
        if not isinstance(n, int) or n == 0:
            hint = " (-1: one job per CPU)" if "joblib" in target.lower() else ""
            err(f"hydra.launcher.n_jobs={n}: must be a nonzero integer{hint}")
    for key in POSITIVE_LAUNCHER_KEYS:
        if key in launcher and launcher[key] is not None:
            v = launcher[key]
            if not isinstance(v, (int, float)) or isinstance(v, bool) or v <= 0:
                err(f"hydra.launcher.{key}={v}: must be a number > 0")


def _check_value_axes(cfg, value_axes: list[tuple[str, list[str]]]) -> None:
    """Every value of every value axis (``seed=0,abc``) applied to the composed config as Hydra
    applies an override (``OmegaConf.update(..., merge=True)``): a value the schema rejects stops
    the sweep with one line (Hydra would abort the sweep on it)."""
    from omegaconf import OmegaConf

    for key, values in value_axes:
        if OmegaConf.select(cfg, key, default=None) is None:
            continue  # a new key or a null node: left to Hydra
        scratch = copy.deepcopy(cfg)  # keeps the typed schema nodes (masked_copy would not)
        for ov in _parse(values):
            try:
                OmegaConf.update(scratch, key, ov.value(), merge=True)
            except Exception as exc:  # noqa: BLE001 - OmegaConf's validation errors
                err(f"{ov.input_line}: {compose_error_line(exc)}")


def _primary_config_dir(flags: list[str]) -> Path:
    """The primary config folder the job will compose from: the project's ``conf/``, or
    ``--config-path`` as Hydra reads it (absolute, or relative to the ``@hydra.main`` module), so
    that the checks below see what the job will see."""
    cp = _flag(flags, "--config-path", "-cp")
    if cp is None:
        return CONF_DIR
    from nhmr_exp import app

    path = Path(cp) if Path(cp).is_absolute() else Path(app.__file__).parent / cp
    if not path.is_dir():
        err(f"--config-path={cp}: no such folder ({path})")
    return path.resolve()


def _validate(flags: list[str], overrides: list[str], *, multirun: bool):
    """Compose and build the job configs before Hydra starts (Compose API, public).

    A single run: its config.  A sweep: the first value of every axis, plus one combination per
    other value of each *config-group* axis (``controller=a,b,c``); every value of a value axis
    is type-checked on the composed config.  A config that cannot be composed stops the command
    (exit 2); a sweep's job whose values are invalid is reported and recorded as failed by its
    job while the others run, unless every job is invalid.

    Returns
    -------
    tuple of (DictConfig, int)
        The first job's config with its ``hydra`` node (output folders, launcher), and the
        number of jobs (-1 if the sweep cannot be enumerated here).
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from nhmr_exp import schema
    from nhmr_exp.experiment import ConfigError, NeedsHydraConfig, build

    schema.register()
    config_name = _flag(flags, "--config-name", "-cn") or "config"
    primary = _primary_config_dir(flags)
    extra: list[str] = []
    config_dir = _flag(flags, "--config-dir", "-cd")
    if config_dir is not None:
        if not Path(config_dir).is_dir():
            err(f"--config-dir={config_dir}: no such folder")
        if not has_override(overrides, "hydra.searchpath"):
            extra = [f"hydra.searchpath=[file://{Path(config_dir).resolve()}]"]
    errors: list[str] = []
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(primary), version_base="1.3"):

            def composed(combo: list[str], label: str = "", hydra_node: bool = False):
                try:
                    return compose(config_name=config_name, overrides=combo + extra, return_hydra_config=hydra_node)
                except Exception as exc:  # noqa: BLE001 - Hydra's and OmegaConf's errors: one line
                    if config_name != "config" and "primary config" in str(exc).lower():
                        avail = ", ".join(sorted(p.stem for p in primary.glob("*.yaml")))
                        err(f"--config-name={config_name}: no such config (available in {primary}: {avail})")
                    err(label + describe_compose_error(exc, combo))

            if multirun:
                try:
                    first, _, _, _ = _axes(overrides)
                except Exception as exc:  # noqa: BLE001 - the override parser's error
                    err(f"cannot parse overrides: {compose_error_line(exc)}")
                base = composed([o for o in first if o is not None], hydra_node=True)
                grid = dict(base.hydra.sweeper.get("params") or {})
                grid_overrides = [f"{k}={v}" for k, v in grid.items() if not has_override(overrides, str(k))]
                every = overrides + grid_overrides
                if str(base.hydra.sweeper.get("_target_", "")).endswith("BasicSweeper"):
                    _check_sweep_syntax(every)
                first, group_axes, value_axes, enumerable = _axes(every)
                combos = [[o for o in first if o is not None]]
                for i, values in group_axes:
                    for v in values:
                        combo = list(first)
                        combo[i] = v
                        combos.append([o for o in combo if o is not None])
                complete = enumerable and len(combos) == _n_jobs(every)
                head = base
                head_combo = [o for o in _axes(overrides)[0] if o is not None]
            else:
                head = composed(overrides, hydra_node=True)
                combos, complete, value_axes, head_combo = [list(overrides)], True, [], list(overrides)
            _check_paths(head.hydra)
            _check_hydra_code(head.hydra)
            _check_launcher(head.hydra)
            for combo in combos:
                label = f"{' '.join(combo) or '(defaults)'}: " if multirun else ""
                # the head's composition serves its own combination (one composition less)
                cfg = head if combo == head_combo else composed(combo, label)
                if combo is combos[0]:
                    _check_value_axes(cfg, value_axes)
                try:
                    build(cfg)
                except NeedsHydraConfig:  # ${hydra:...} resolves in the job, which checks it then
                    pass
                except ConfigError as exc:
                    errors.append(f"{label}{exc}")
                except Exception:  # noqa: BLE001 - not checkable before Hydra runs (e.g. ${hydra:...});
                    pass  # the job builds again and reports it
    finally:
        GlobalHydra.instance().clear()
    if errors and (not multirun or (complete and len(errors) == len(combos))):
        err(errors[0])
    for e in errors:
        typer.echo(f"warning: invalid job, it will be recorded as failed: {e}", err=True)
    return head, (_n_jobs(every) if multirun else 1)


def _job_folders(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.is_dir() and ((p / "metrics.json").exists() or (p / ".hydra").is_dir())]


#: the lock file a sweep holds in its folder while it runs
LOCK_NAME = ".nhmr-exp.lock"


def _quoted(path: Path | str) -> str:
    """A path as one quoted value of Hydra's override grammar (``,``, ``=``, spaces, quotes and
    any character stay part of the path, not of the syntax)."""
    text = str(path).replace("\\", "\\\\").replace("'", "\\'")
    return f"'{text}'"


@contextlib.contextmanager
def _locked(out: Path, key: str):
    """Hold an exclusive lock on the output folder while the command writes into it: a second
    command into the same folder stops at once with one line (an advisory ``flock`` on
    ``out/.nhmr-exp.lock``, released by the kernel whatever way this process ends)."""
    import fcntl

    try:
        out.mkdir(parents=True, exist_ok=True)
        fh = open(out / LOCK_NAME, "a+")  # noqa: SIM115 - held for the whole block
    except OSError as exc:
        err(f"{key}={out}: cannot write there ({exc.strerror or type(exc).__name__})")
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            err(
                f"{key}={out}: another nhmr-exp command is writing into it ({holder}); wait for it or use another folder"
            )
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        fh.flush()
        yield


def _prepare_folder(out: Path, *, key: str, multirun: bool, resume: bool) -> None:
    """Refuse a sweep folder that already holds jobs (unless resuming), create the folder and
    check that it can be written, before Hydra starts."""
    if multirun and not resume and out.is_dir() and ((out / "multirun.yaml").exists() or _job_folders(out)):
        err(f"{key}={out}: it exists and holds job folders; use --resume {out} to finish that sweep, or another folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        err(f"{key}={out}: cannot write there ({exc.strerror or type(exc).__name__})")


# ---------------------------------------------------------------------------
# progress of a sweep
# ---------------------------------------------------------------------------


def statuses(sweep_dir: Path) -> dict[str, int]:
    """Statuses of the job records (``*/metrics.json``) under a sweep folder."""
    counts: dict[str, int] = {}
    if not Path(sweep_dir).is_dir():
        return counts
    for p in sorted(Path(sweep_dir).glob("**/metrics.json")):
        if "report" in p.relative_to(sweep_dir).parts:
            continue
        try:
            status = json.loads(p.read_text()).get("status", "failed")
        except (OSError, ValueError):
            status = "running"  # being replaced (atomic rename) or cut short: look again later
        counts[status] = counts.get(status, 0) + 1
    return counts


def _fmt_s(s: float) -> str:
    s = max(0.0, s)
    return f"{s:.0f} s" if s < 120 else f"{s // 60:.0f} min {s % 60:02.0f} s"


class SweepProgress(threading.Thread):
    """Watch a sweep folder's ``*/metrics.json`` statuses while Hydra runs the sweep, and print
    ``k/N done, F failed, D diverged, elapsed, ETA`` to ``stream``: one line updated in place when
    it is a terminal (every ``tty_period_s``), plain lines otherwise (at most every ``period_s``,
    only when something changed).  Works with every launcher (it only reads files)."""

    def __init__(
        self, sweep_dir: Path, total: int, *, stream=None, period_s: float = 10.0, tty_period_s: float = 1.0
    ) -> None:
        super().__init__(name="nhmr-sweep-progress", daemon=True)
        self.sweep_dir, self.total = Path(sweep_dir), total
        self.stream = stream if stream is not None else sys.stderr
        tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.tty = bool(tty)
        self.period_s = tty_period_s if self.tty else period_s
        self._halt = threading.Event()
        self._t0 = time.monotonic()
        self._done0 = sum(statuses(self.sweep_dir).get(s, 0) for s in STATUSES_FINAL)
        self._last = ""

    def line(self) -> str:
        counts = statuses(self.sweep_dir)
        done = sum(counts.get(s, 0) for s in STATUSES_FINAL)
        elapsed = time.monotonic() - self._t0
        total = f"/{self.total}" if self.total > 0 else ""
        text = (
            f"progress: {done}{total} done, {counts.get('failed', 0)} failed, "
            f"{counts.get('diverged', 0)} diverged, elapsed {_fmt_s(elapsed)}"
        )
        new = done - self._done0
        if self.total > 0 and 0 < new and done < self.total:
            text += f", ETA {_fmt_s(elapsed / new * (self.total - done))}"
        return text

    def run(self) -> None:
        while not self._halt.wait(self.period_s):
            self._show()

    def _show(self) -> None:
        text = self.line()
        try:
            if self.tty:
                self.stream.write("\r\x1b[2K" + text)
                self.stream.flush()
            elif text.split(", elapsed")[0] != self._last.split(", elapsed")[0]:
                self.stream.write(text + "\n")
                self.stream.flush()
        except (OSError, ValueError):  # the stream was closed
            return
        self._last = text

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=5)
        self._show()  # the final count
        if self.tty and self._last:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass


# ---------------------------------------------------------------------------
# running Hydra
# ---------------------------------------------------------------------------


def _joblib_worker_overrides(hydra_node, overrides: list[str]) -> list[str]:
    """For Hydra's joblib launcher: every loky worker arms the parent watchdog of
    :mod:`nhmr_exp.app` as it starts (loky's ``initializer``; the launcher passes its config keys
    on to ``joblib.Parallel``, whose extra keyword arguments go to the backend).

    Armed at start, not only by a job: a worker that never got a job (its launcher killed before
    it sent one) would otherwise wait for a launcher that no longer answers, joblib's idle
    timeout (300 s) and loky's exit handshake (30 s) later.  Armed, it ends within about a second
    of its launcher; a worker inside a job stops that job at its next block boundary (recorded
    ``interrupted``) and then ends.  The override is added unless the user set
    ``hydra.launcher.initializer``; other launchers: nothing to add."""
    launcher = hydra_node.launcher if hydra_node is not None else None
    if launcher is None or "joblib" not in str(launcher.get("_target_", "")):
        return []
    if has_override(overrides, "hydra.launcher.initializer"):
        return []
    from nhmr_exp.app import start_parent_watchdog as watchdog

    path = f"{watchdog.__module__}.{watchdog.__qualname__}"
    return [f"++hydra.launcher.initializer={{_target_:hydra.utils.get_method,path:{path}}}"]


def _sigterm_as_interrupt():
    """SIGTERM stops the command as Ctrl-C does (the documented exit 130, not the default 143):
    in the main thread, where SIGTERM still has its default action, it raises KeyboardInterrupt
    (a job's own handler takes over while it runs). Returns the handler to restore, or None."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return None
    return signal.signal(signal.SIGTERM, handler)


def _call_hydra(argv: list[str], *, debug: bool, env: dict[str, str]) -> None:
    """Call :func:`nhmr_exp.app.main` (``@hydra.main``) with ``sys.argv = ["nhmr-exp", *argv]``.

    ``HYDRA_FULL_ERROR=1`` makes Hydra raise instead of printing its multi-line report; the
    error is then one line (exit 1; exit 2 for a config that does not exist), or the traceback
    with ``--debug``.
    """
    from hydra.errors import MissingConfigException

    from nhmr_exp import app as task_app

    env = dict(env, HYDRA_FULL_ERROR="1")
    saved_env = {k: os.environ.get(k) for k in env}
    saved_argv = sys.argv
    os.environ.update(env)
    sys.argv = ["nhmr-exp", *argv]
    saved_term = _sigterm_as_interrupt()
    try:
        task_app.main()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if code:
            raise typer.Exit(code) from None
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        raise typer.Exit(130) from None
    except Exception as exc:
        if debug:
            raise
        line = compose_error_line(exc).replace(", set env var HYDRA_FULL_ERROR=1 to see chained exception", "")
        if not isinstance(exc, MissingConfigException):
            line = f"{type(exc).__name__}: {line}"
        err(f"{line}  (details: --debug)", 2 if isinstance(exc, MissingConfigException) else 1)
    finally:
        if saved_term is not None:
            signal.signal(signal.SIGTERM, saved_term)
        sys.argv = saved_argv
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def launch(
    args: list[str], *, multirun: bool, debug: bool, default_dir: str, resume: Path | None = None
) -> Path | None:
    """Check, then run Hydra. Returns the run or sweep folder (None for --cfg/--info/--help)."""
    flags, overrides = _split(list(args))
    if debug:
        os.environ["NHMR_DEBUG"] = "1"
    env: dict[str, str] = {}
    from nhmr_exp.app import LAUNCHER_HOST_ENV, LAUNCHER_PID_ENV, RESUME_ENV

    if resume is not None:
        if not resume.is_dir() or (not (resume / "multirun.yaml").is_file() and not _job_folders(resume)):
            err(f"--resume {resume}: not a sweep folder (no multirun.yaml or job folders)")
        if has_override(overrides, "hydra.sweep.dir"):
            err("--resume DIR sets hydra.sweep.dir itself; do not pass both")
        overrides = _resume_overrides(resume, overrides)
        overrides = overrides + [f"hydra.sweep.dir={_quoted(resume)}", f"+hydra.job.env_set.{RESUME_ENV}=1"]
    if any(f.split("=", 1)[0] in INFO_FLAGS for f in flags):  # --cfg, --info, --help: Hydra prints
        _call_hydra((["--multirun"] if multirun else []) + overrides + flags, debug=debug, env=env)
        return None
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    if not has_override(overrides, key):
        overrides = overrides + [f"{key}={Path('runs') / default_dir / stamp()}"]
    head, n_jobs = _validate(flags, overrides, multirun=multirun)
    hydra_node = head.hydra
    out = Path(str(head.hydra.sweep.dir if multirun else head.hydra.run.dir))
    with _locked(out, key) if multirun else contextlib.nullcontext():
        _prepare_folder(out, key=key, multirun=multirun, resume=resume is not None)
        if multirun:  # absolute (a launcher's workers may start elsewhere), quoted for Hydra's parser
            overrides = [o for o in overrides if _key(o) != key] + [f"{key}={_quoted(out.resolve())}"]
        env[LAUNCHER_PID_ENV] = str(os.getpid())
        env[LAUNCHER_HOST_ENV] = socket.gethostname()
        overrides = overrides + _joblib_worker_overrides(hydra_node, overrides)
        argv = (["--multirun"] if multirun else []) + overrides + flags
        progress = SweepProgress(out, n_jobs) if multirun and _progress_enabled() else None
        if progress is not None:
            progress.start()
        try:
            _call_hydra(argv, debug=debug, env=env)
        finally:
            if progress is not None:
                progress.stop()
    return out


def _resume_overrides(resume: Path, overrides: list[str]) -> list[str]:
    """The overrides a resumed sweep runs with: the saved ones (``multirun.yaml``) when none are
    given, and a one-line refusal when those given differ from them (a resumed sweep must finish
    the sweep it was, not run another config into its folder)."""
    from omegaconf import OmegaConf

    saved_file = resume / "multirun.yaml"
    if not saved_file.is_file():
        return overrides  # job folders without Hydra's record: the jobs' own configs decide
    try:
        saved = [str(o) for o in OmegaConf.load(saved_file).hydra.overrides.task]
    except Exception:  # noqa: BLE001 - a damaged or foreign file
        err(f"--resume {resume}: multirun.yaml cannot be read")
    given = [o for o in overrides if not _key(o).lstrip("+~").startswith("hydra")]
    if not given:
        return saved + overrides
    if sorted(given) != sorted(saved):
        err(
            f"--resume {resume}: the sweep was started with `{' '.join(saved) or '(no overrides)'}`, "
            f"not `{' '.join(given)}`; resume it with the same overrides, or none to reuse them"
        )
    return overrides


def _progress_enabled() -> bool:
    return os.environ.get("NHMR_PROGRESS", "1") not in ("0", "")
