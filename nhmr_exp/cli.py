"""The ``nhmr-exp`` command line (Typer).

``run`` and ``sweep`` hand their overrides to Hydra's own entry point with
the task of :mod:`nhmr_exp.app`, so launchers, sweepers, ``--cfg job`` and
every Hydra flag work as with ``@hydra.main``.  A bad value gives one line
that names the key, the value and what is allowed (exit code 2): the config
is composed once and checked before anything is written (:func:`_direct`; a
sweep's jobs are checked by the project's sweeper before the first one runs).
"""

from __future__ import annotations

import json
import os
import secrets
import time
from pathlib import Path
from typing import List, Optional

import typer

from nhmr_exp.hydra_errors import compose_error_line as _compose_error_line
from nhmr_exp.hydra_errors import describe_compose_error as _describe_compose_error

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="nhmr-exp: trajectory-tracking experiments for nonholonomic mobile robots "
    "(RBF-network fractional-order sliding mode control). Overrides are Hydra syntax: key=value, group=option.",
)

EXTRA = {"allow_extra_args": True, "ignore_unknown_options": True}
HYDRA_FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--config-path", "-cp",
                          "--config-name", "-cn", "--config-dir", "-cd", "--experimental-rerun"}
#: flags whose value is optional (Hydra's --info [all|config|...])
HYDRA_FLAGS_OPTIONAL_VALUE = {"--info": {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"},
                              "-i": {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"}}
#: flags that change which config is composed: pre-validation is left to Hydra then
CONFIG_SOURCE_FLAGS = {"--config-path", "-cp", "--config-name", "-cn", "--config-dir", "-cd"}
INFO_FLAGS = {"--cfg", "-c", "--info", "-i", "--help", "-h", "--hydra-help", "--version", "--shell-completion",
              "-sc"}
HYDRA_FLAGS = {"--resolve", "--help", "-h", "--hydra-help", "--version", "--shell-completion", "-sc",
               "--run", "-r", "--multirun", "-m"}


def _err(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def _stamp() -> str:
    """A folder name that cannot collide when two runs start in the same second."""
    return time.strftime("%Y-%m-%d_%H-%M-%S") + f"_{os.getpid()}-{secrets.token_hex(2)}"


def _split(args: List[str]) -> tuple[list[str], list[str]]:
    """Separate Hydra flags from overrides."""
    flags, overrides = [], []
    args = list(args)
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
        elif a in HYDRA_FLAGS or name in HYDRA_FLAGS_WITH_VALUE or a.startswith("--"):
            flags.append(a)
        else:
            overrides.append(a)
    return flags, overrides


def _has(overrides: List[str], key: str) -> bool:
    return any(o.split("=", 1)[0].lstrip("+~") == key for o in overrides)


def _is_group(key: str) -> bool:
    from nhmr_exp.paths import CONF_DIR

    key = key.lstrip("+~").split("@")[0]
    return key.startswith("hydra/") or (CONF_DIR / key).is_dir()


def _axes(overrides: List[str]) -> tuple[list[str], list[tuple[int, list[str]]], bool]:
    """First value of every override, the group axes (index, other values), and whether every
    sweep axis could be enumerated (interval()/tag()/glob() sweeps cannot be here)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    first: list[str] = []
    group_axes: list[tuple[int, list[str]]] = []
    enumerable = True
    for i, ov in enumerate(parsed):
        if ov.is_sweep_override():
            key = ov.get_key_element()
            try:
                values = [f"{key}={v}" for v in ov.sweep_string_iterator()]
            except Exception:  # e.g. interval() for optuna, glob() needs the config loader
                enumerable = False
                first.append(None)
                continue
            first.append(values[0])
            if _is_group(key):
                group_axes.append((i, values[1:]))
        else:
            first.append(ov.input_line)
    return first, group_axes, enumerable


def _expand(overrides: List[str]) -> tuple[list[list[str]], bool]:
    """Job configs to pre-validate for a sweep: the first value of every sweep axis, plus one
    combination per other value of each *group* axis (e.g. ``controller=a,b,c``).

    Composing a config costs ~0.1 s, so value axes (``gains.alpha=0.3,0.5``, ``seed=range(100)``)
    are not enumerated here: a bad value there fails its own job, which is recorded as failed
    while the others run.  Returns the combinations and whether they are all the sweep's jobs.
    """
    first, group_axes, enumerable = _axes(overrides)
    combos = [[o for o in first if o is not None]]
    for i, values in group_axes:
        for v in values:
            combo = list(first)
            combo[i] = v
            combos.append([o for o in combo if o is not None])
    return combos, enumerable and len(combos) == _n_jobs(overrides)


def _n_jobs(overrides: List[str]) -> int:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    n = 1
    for ov in OverridesParser.create().parse_overrides(overrides):
        if ov.is_sweep_override():
            try:
                n *= len(list(ov.sweep_string_iterator()))
            except Exception:
                return -1
    return n


def _validate(overrides: List[str], *, multirun: bool) -> None:
    """Compose and build the jobs' configs before Hydra starts.

    A bad value stops a single run with one line and exit 2.  In a sweep, a config that cannot
    be composed at all (unknown group option, key or type) stops the sweep with exit 2 (Hydra
    would abort it anyway); a job whose values are invalid is reported and recorded as failed
    while the others run, unless every job is invalid.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from nhmr_exp import schema
    from nhmr_exp.experiment import ConfigError, build
    from nhmr_exp.paths import CONF_DIR

    schema.register()
    errors: list[str] = []
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            if multirun:
                try:
                    first, _, _ = _axes(overrides)
                    base = compose(config_name="config", overrides=[o for o in first if o is not None],
                                   return_hydra_config=True)
                    grid = dict(base.hydra.sweeper.get("params") or {})
                    sweeper = str(base.hydra.sweeper.get("_target_", ""))
                except Exception as exc:
                    _err(_describe_compose_error(exc, overrides))
                if sweeper.endswith("BasicSweeper"):
                    _check_sweep_syntax(overrides, grid)
                # an experiment bundle's own grid counts like sweep overrides
                extra = [f"{k}={v}" for k, v in grid.items() if not _has(overrides, str(k))]
                try:
                    combos, complete = _expand(overrides + extra)
                except Exception as exc:
                    _err(f"cannot parse overrides: {_compose_error_line(exc)}")
            else:
                combos, complete = [overrides], True
            for combo in combos:
                label = f"{' '.join(combo) or '(defaults)'}: " if multirun else ""
                try:
                    cfg = compose(config_name="config", overrides=combo)
                except Exception as exc:
                    _err(label + _describe_compose_error(exc, combo))
                try:
                    build(cfg)
                except ConfigError as exc:
                    errors.append(f"{label}{exc}")
                except Exception:  # noqa: BLE001 - not checkable before Hydra runs (e.g. ${hydra:...});
                    pass           # the job builds again and reports it
    finally:
        GlobalHydra.instance().clear()
    if not errors:
        return
    if not multirun or (complete and len(errors) == len(combos)):
        _err(errors[0])
    for e in errors:
        typer.echo(f"warning: invalid job, it will be recorded as failed: {e}", err=True)


def _hydra(argv: List[str]) -> None:
    from hydra._internal.utils import _run_hydra, get_args_parser

    from nhmr_exp import app as task_app
    from nhmr_exp.paths import CONF_DIR

    parser = get_args_parser()
    args = parser.parse_args(argv)
    _run_hydra(args=args, args_parser=parser, task_function=task_app.task,
               config_path=str(CONF_DIR), config_name="config")


#: the sweeper that checks a sweep's jobs itself (hydra_plugins/nhmr_exp)
OUR_SWEEPER = "hydra_plugins.nhmr_exp.NhmrBasicSweeper"


def _direct_ok(overrides: List[str], flags: List[str]) -> bool:
    """Whether a command can go through :func:`_direct`: no Hydra flag, and no override of what
    decides the run mode or the config sources (Hydra's entry point handles those)."""
    if flags:
        return False
    keys = [o.split("=", 1)[0].lstrip("+~") for o in overrides]
    return not any(k == "hydra.mode" or k.startswith("hydra.searchpath") for k in keys)


def _check_sweep_syntax(overrides: List[str], grid: dict) -> None:
    """interval()/tag() sweeps need an optimising sweeper: one line instead of Hydra's error."""
    for o in overrides + [f"{k}={v}" for k, v in grid.items()]:
        if any(f"{fn}(" in o.split("=", 1)[-1] for fn in ("interval", "tag")):
            _err(f"{o}: interval()/tag() sweeps need an optimising sweeper "
                 "(e.g. hydra/sweeper=optuna); the basic sweeper takes lists, range() and choice()")


def _direct(overrides: List[str], *, multirun: bool, debug: bool) -> None:
    """Hydra's run or multirun of the task, with the config composed once.

    Hydra's entry point (``_run_hydra``) composes the config twice (to read ``hydra.mode``,
    then to run), and the CLI's check (:func:`_validate`) composed it a third time before
    Hydra started: ~0.1 s a composition, paid by every command. Here it is composed once, as
    ``Hydra.run`` / ``Hydra.multirun`` compose it (``hydra.mode=RUN|MULTIRUN`` appended as
    ``_run_app`` does when no config sets it, which none of ours does: tested), and the rest
    is those methods' own steps (callbacks, ``run_job`` or the sweeper).

    * A single run is checked on that config (``experiment.build``: one line, exit 2) before
      ``run_job`` creates its folder.
    * A sweep with the project's sweeper (:class:`hydra_plugins.nhmr_exp.NhmrBasicSweeper`
      with ``validate=all``, the default) has its jobs checked by the sweeper on the configs
      it composes anyway (:func:`nhmr_exp.sweeping.check_jobs`: the errors and warnings of
      :func:`_validate`); with any other sweeper :func:`_validate` runs first, as before.

    ``tests/test_sweeper.py`` checks that the jobs' ``.hydra/*.yaml`` equal those of Hydra's
    own entry point (``python -m nhmr_exp.app``).
    """
    from hydra._internal.callbacks import Callbacks
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import (create_automatic_config_search_path,
                                       detect_calling_file_or_module_from_task_function,
                                       detect_task_name, run_and_report)
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.plugins import Plugins
    from hydra.core.utils import run_job
    from hydra.types import HydraContext, RunMode
    from omegaconf import OmegaConf

    from nhmr_exp import app as task_app
    from nhmr_exp.paths import CONF_DIR
    from nhmr_exp.sweeping import SweepCheckError, build_error

    calling_file, calling_module = detect_calling_file_or_module_from_task_function(task_app.task)
    task_name = detect_task_name(calling_file, calling_module)
    search_path = create_automatic_config_search_path(calling_file, calling_module, str(CONF_DIR))
    mode = RunMode.MULTIRUN if multirun else RunMode.RUN
    argv = list(overrides) + [f"hydra.mode={mode.name}"]  # as _run_app does

    def reraise(exc: BaseException):
        raise exc

    def hydra_report(exc: Exception) -> None:  # Hydra's own report of an error, exit 1
        if debug:
            raise exc
        run_and_report(lambda: reraise(exc))

    GlobalHydra.instance().clear()
    hydra = Hydra.create_main_hydra2(task_name=task_name, config_search_path=search_path)
    try:
        try:
            cfg = hydra.compose_config(config_name="config", overrides=argv, with_log_configuration=True,
                                       run_mode=mode)
        except Exception as exc:  # bad input: one line, exit 2 (with --debug too, as _validate)
            _err(_describe_compose_error(exc, list(overrides)))
        if not multirun:
            error = build_error(cfg)  # run_job sets the same Hydra config again
            if error is not None:
                _err(error)
            # the rest of Hydra.run
            try:
                callbacks = Callbacks(cfg)
                callbacks.on_run_start(config=cfg, config_name="config")
                ret = run_job(hydra_context=HydraContext(config_loader=hydra.config_loader, callbacks=callbacks),
                              task_function=task_app.task, config=cfg, job_dir_key="hydra.run.dir",
                              job_subdir_key=None, configure_logging=True)
                callbacks.on_run_end(config=cfg, config_name="config", job_return=ret)
                _ = ret.return_value  # re-raises the job's exception
            except (typer.Exit, SystemExit):
                raise
            except Exception as exc:
                hydra_report(exc)
            return
        sweeper_cfg = cfg.hydra.sweeper
        ours = str(sweeper_cfg.get("_target_", "")) == OUR_SWEEPER and sweeper_cfg.get("validate") == "all"
        if ours:
            _check_sweep_syntax(list(overrides), dict(sweeper_cfg.get("params") or {}))
        else:  # _validate checks the syntax for any basic sweeper, then the jobs
            GlobalHydra.instance().clear()
            _validate(list(overrides), multirun=True)
            hydra = Hydra.create_main_hydra2(task_name=task_name, config_search_path=search_path)
        # the rest of Hydra.multirun
        try:
            callbacks = Callbacks(cfg)
            callbacks.on_multirun_start(config=cfg, config_name="config")
            sweeper = Plugins.instance().instantiate_sweeper(
                config=cfg, hydra_context=HydraContext(config_loader=hydra.config_loader, callbacks=callbacks),
                task_function=task_app.task)
            task_overrides = OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False)
            sweeper.sweep(arguments=task_overrides)
            callbacks.on_multirun_end(config=cfg, config_name="config")
        except SweepCheckError as exc:  # bad input: one line, exit 2
            _err(str(exc))
        except (typer.Exit, SystemExit):
            raise
        except Exception as exc:
            hydra_report(exc)
    finally:
        GlobalHydra.instance().clear()


def _sweep_summary(sweep_dir: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for p in sorted(Path(sweep_dir).glob("**/metrics.json")):
        if "report" in p.relative_to(sweep_dir).parts:
            continue
        try:
            status = json.loads(p.read_text()).get("status", "failed")
        except (OSError, ValueError):
            status = "failed"
        counts[status] = counts.get(status, 0) + 1
    return counts


def _launch(args: List[str], *, multirun: bool, debug: bool, default_dir: str,
            resume: Optional[Path] = None) -> Optional[Path]:
    flags, overrides = _split(args)
    if debug:
        os.environ["NHMR_DEBUG"] = "1"
    if resume is not None:
        if not (resume / "multirun.yaml").is_file() and not any(resume.glob("*/metrics.json")):
            _err(f"--resume {resume}: not a sweep folder (no multirun.yaml or job folders)")
        if _has(overrides, "hydra.sweep.dir"):
            _err("--resume DIR sets hydra.sweep.dir itself; do not pass both")
        overrides = overrides + [f"hydra.sweep.dir={resume}"]
        os.environ["NHMR_RESUME"] = "1"
    info_only = any(f.split("=", 1)[0] in INFO_FLAGS for f in flags)
    custom_source = any(f.split("=", 1)[0] in CONFIG_SOURCE_FLAGS for f in flags)
    direct = not info_only and not custom_source and _direct_ok(overrides, flags)
    if not info_only and not custom_source and not direct:
        _validate(overrides, multirun=multirun)
    out: Optional[Path] = None
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    if not _has(overrides, key) and not info_only:
        out = Path("runs") / default_dir / _stamp()
        overrides = overrides + [f"{key}={out}"]
    elif _has(overrides, key):
        out = Path(next(o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0].lstrip("+~") == key))
    # overrides before flags: an optional-valued flag (--info) must not swallow an override
    argv = (["--multirun"] if multirun else []) + overrides + flags
    try:
        if direct:
            _direct(overrides, multirun=multirun, debug=debug)
        else:
            _hydra(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if code:
            raise typer.Exit(code)
    finally:
        os.environ.pop("NHMR_RESUME", None)
    return out


@app.command(context_settings=EXTRA)
def run(
    ctx: typer.Context,
    multirun: bool = typer.Option(False, "--multirun", "-m", help="Hydra multirun: sweep comma-separated values."),
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks."),
) -> None:
    """One run (or a sweep with -m). Extra arguments are Hydra overrides and flags, e.g.
    `nhmr-exp run controller=smc_rbf sim.duration=5` or `nhmr-exp run --cfg job`."""
    out = _launch(list(ctx.args), multirun=multirun, debug=debug, default_dir="sweeps" if multirun else "single")
    if multirun and out is not None:
        _finish_sweep(out)
    elif out is not None:
        typer.echo(f"run folder: {out}", err=True)


@app.command(context_settings=EXTRA)
def sweep(
    ctx: typer.Context,
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks."),
    report: bool = typer.Option(True, "--report/--no-report", help="Build the report when the sweep ends."),
    resume: Optional[Path] = typer.Option(
        None, "--resume", help="Re-run a sweep into its folder DIR: jobs already completed with the same "
        "resolved config are skipped, the others run again. Pass the same overrides as the first time."),
    jobs: Optional[int] = typer.Option(
        None, "--jobs", "-j", min=1, help="Run N jobs at a time on this machine (the nhmr_pool launcher; "
        "same as hydra/launcher=nhmr_pool hydra.launcher.n_jobs=N)."),
) -> None:
    """A Hydra multirun (same as `run -m`), e.g. `nhmr-exp sweep -j 2 controller=smc_rbf,fosmc_rbf seed=0,1,2`."""
    args = list(ctx.args)
    if jobs is not None:
        if _has(args, "hydra/launcher") or _has(args, "hydra.launcher.n_jobs"):
            _err(f"--jobs {jobs}: pass either --jobs or hydra/launcher / hydra.launcher.n_jobs, not both")
        args += ["hydra/launcher=nhmr_pool", f"hydra.launcher.n_jobs={jobs}"]
    out = _launch(args, multirun=True, debug=debug, default_dir="sweeps", resume=resume)
    if out is not None:
        _finish_sweep(out, build=report)


def _finish_sweep(out: Path, *, build: bool = True) -> None:
    counts = _sweep_summary(out)
    if build and counts:
        _build_report(out, None)
    total = sum(counts.values())
    summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    typer.echo(f"sweep folder: {out}  ({total} jobs: {summary or 'none'})", err=True)
    if counts.get("failed", 0) or counts.get("interrupted", 0):
        raise typer.Exit(1)


def _build_report(sweep_dir: Path, out: Optional[Path]) -> Path:
    from nhmr_exp.report.tables import NotASweep, build_report

    try:
        return build_report(sweep_dir, out)
    except NotASweep as exc:
        _err(str(exc))
    except OSError as exc:
        _err(str(exc).splitlines()[0], 1)


@app.command()
def paper(
    out: Optional[Path] = typer.Option(None, "--out", help="Sweep folder (default runs/paper/<timestamp>)."),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Parallel jobs (the nhmr_pool launcher when > 1)."),
    overrides: Optional[List[str]] = typer.Argument(None, help="Extra Hydra overrides for every job."),
) -> None:
    """The main job: Table 1 and Figures 1-6 of the paper (three controller variants), then the report."""
    out = out or Path("runs") / "paper" / _stamp()
    extra = list(overrides or [])
    args = ["experiment=paper_table1", f"hydra.sweep.dir={out}"] + extra
    if jobs > 1:
        args += ["hydra/launcher=nhmr_pool", f"hydra.launcher.n_jobs={jobs}"]
    t0 = time.perf_counter()
    typer.echo(f"nhmr-exp paper: 3 runs (smc_rbf, fosmc_rbf_nochi, fosmc_rbf) into {out}", err=True)
    _launch(args, multirun=True, debug=False, default_dir="paper")
    counts = _sweep_summary(out)
    report_md = _build_report(out, None)
    table = Path(report_md).parent / "table1.md"
    if table.is_file():
        typer.echo(table.read_text())
    typer.echo(f"report:  {report_md}", err=True)
    typer.echo(f"tables:  {table.parent / 'table1.csv'}, {table}, {table.parent / 'table1.tex'}", err=True)
    typer.echo(f"figures: {table.parent}/fig*.png (and .pdf)", err=True)
    typer.echo(f"logs:    {out}/<job>/run.mcap, metrics.json", err=True)
    summary = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    typer.echo(f"done in {time.perf_counter() - t0:.1f} s ({summary})", err=True)
    if counts.get("failed", 0) or counts.get("interrupted", 0):
        raise typer.Exit(1)


@app.command()
def report(
    sweep_dir: Path = typer.Argument(..., help="A sweep folder (holds one sub-folder per job)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Report folder (default SWEEP_DIR/report)."),
) -> None:
    """(Re)build the report of a sweep from its job folders alone."""
    if not sweep_dir.exists():
        _err(f"{sweep_dir}: no such folder")
    path = _build_report(sweep_dir, out)
    typer.echo(f"report: {path}", err=True)


@app.command()
def inspect(
    file: Path = typer.Argument(..., help="A run.mcap file."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    config: bool = typer.Option(False, "--config", help="Also print the resolved config."),
) -> None:
    """Channels, message counts, time span and metadata of one MCAP log."""
    from nhmr_exp.recording import NotAnMcapFile, summarize

    if not file.exists():
        _err(f"{file}: no such file")
    if file.is_dir():
        _err(f"{file}: is a folder, expected an .mcap file")
    try:
        info = summarize(file)
    except NotAnMcapFile as exc:
        _err(str(exc))
    if as_json:
        typer.echo(json.dumps(info, indent=2, default=str))
        return
    state = "complete" if info["complete"] else f"INCOMPLETE ({info['note']})"
    typer.echo(f"{info['path']}: {state}")
    typer.echo(f"time span: {info['start_s']} .. {info['end_s']} s (simulation time)")
    typer.echo("channels:")
    for topic, ch in info["channels"].items():
        typer.echo(f"  {topic:14s} {ch['messages']:8d} messages  fields: {', '.join(ch['fields'])}")
    md = info.get("metadata", {})
    for name in ("run", "status", "provenance"):
        if name in md:
            typer.echo(f"{name}:")
            for k, v in md[name].items():
                typer.echo(f"  {k}: {v}")
    if config and "config" in md:
        typer.echo("config:")
        typer.echo(md["config"].get("yaml", ""))


@app.command()
def bench(
    quick: bool = typer.Option(False, "--quick", help="Fewer repetitions and a smaller sweep."),
    as_json: bool = typer.Option(False, "--json", help="Also print the figures as JSON."),
) -> None:
    """Benchmarks for this machine: simulation speed, horizons, kernels, MCAP, whole runs, sweeps."""
    from nhmr_exp.bench import run_benchmarks

    figures = run_benchmarks(quick=quick, out=typer.echo)
    if as_json:
        typer.echo(json.dumps(figures, indent=2))


def main() -> None:
    """Console-script entry point (``nhmr-exp``, ``python -m nhmr_exp.cli``)."""
    try:
        app()
    except SystemExit as exc:
        _exit(exc.code)
    _exit(0)


def _exit(code) -> None:
    """Leave the process with ``code`` after running every exit handler, but without the
    interpreter's teardown.

    By the time a command returns, every file it wrote is closed; what is left is freeing
    ~150 000 objects and numba's compiled code, ~0.3 s per command on the reference machine
    (docs/performance.md). Exit handlers (``atexit``: logging's flush and close, multiprocessing's
    clean-up of children, ``weakref.finalize``) still run, then stdout and stderr are flushed.
    Falls back to a normal exit when another thread is alive (the interpreter would join it) or
    when ``NHMR_FULL_EXIT=1``.
    """
    import atexit
    import sys
    import threading

    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message"): printed, status 1, as Python does
        print(code, file=sys.stderr)
        code = 1
    if os.environ.get("NHMR_FULL_EXIT", "") not in ("", "0") or threading.active_count() > 1:
        sys.exit(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        if stream is None:  # the descriptor was closed (`>&-`)
            continue
        try:
            stream.flush()
        except (OSError, ValueError):
            if stream is sys.stdout and code == 0:
                code = 120  # what Python exits with when stdout cannot be flushed at exit
    os._exit(code)


if __name__ == "__main__":
    main()
