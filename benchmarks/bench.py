"""Benchmarks (``nhmr-exp bench`` / ``make bench``): figures for this machine.

Every figure is a median over repeated runs, printed with the spread
(min-max).  Nothing here is a pass/fail test: targets are printed beside the
measurement so that a reader can judge.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np


def _median(fn: Callable[[], object], repeat: int) -> tuple[float, float, float]:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts), max(ts)


def _fmt(t: tuple[float, float, float], unit: str = "s") -> str:
    med, lo, hi = t
    if unit == "ms":
        return f"{med * 1e3:9.2f} ms  ({lo * 1e3:.2f}-{hi * 1e3:.2f})"
    return f"{med:9.3f} s   ({lo:.3f}-{hi:.3f})"


def _experiment(overrides):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from nhmr_exp import schema
    from nhmr_exp.experiment import build
    from nhmr_exp.paths import CONF_DIR

    schema.register()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    return build(cfg)


def _sim(exp):
    from nhmr_exp.model.simulate import simulate

    return simulate(robot=exp.robot, controller=exp.controller, trajectory=exp.trajectory,
                    disturbance=exp.disturbance, sim=exp.sim, initial=exp.initial,
                    measurement=exp.measurement, rng=np.random.default_rng(exp.seed))


def _cli(args, cwd) -> float:
    """Wall time of one ``nhmr-exp`` command in ``cwd``; its run or sweep folder is removed
    afterwards if it lies inside ``cwd`` (a full bench writes ~9 GB of logs otherwise, ~1 GB at
    a time this way)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "nhmr_exp.cli", *args], cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    root = Path(cwd).resolve()
    for a in args:
        key, _, value = a.partition("=")
        if key in ("hydra.run.dir", "hydra.sweep.dir") and value:
            folder = (root / value).resolve()
            if root in folder.parents:
                shutil.rmtree(folder, ignore_errors=True)
    if proc.returncode != 0:
        raise RuntimeError(f"nhmr-exp {' '.join(args)} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return elapsed


def run_benchmarks(*, quick: bool = False, out=print) -> dict:
    """Run every benchmark; print a line per figure; return the figures as a dict."""
    from nhmr_exp.experiment import CHANNELS, LAYOUTS
    from nhmr_exp.model.fractional import GLDerivative
    from nhmr_exp.recording import RunWriter

    rep = 3 if quick else 7
    res: dict = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
                 "quick": quick}
    out(f"nhmr-exp bench on {res['machine']}  (medians over {rep} runs, min-max in brackets)")

    # -- compile cost of the compiled loop -----------------------------------------------
    with tempfile.TemporaryDirectory(prefix="nhmr-numba-") as cold:
        t_cold = _subprocess_sim_time(dict(os.environ, NUMBA_CACHE_DIR=cold))
    t_warm = _subprocess_sim_time(dict(os.environ))
    res["first_run_compile_s"] = t_cold
    res["cached_run_s"] = t_warm
    out(f"compiled loop, first run in a fresh numba cache: {t_cold:7.2f} s ; with the cache: {t_warm:6.2f} s "
        "(one 20 s simulation in a new process, imports excluded)")

    # -- the default paper scenario -----------------------------------------------------------
    exp = _experiment([])
    n_steps = exp.sim.n_steps
    _sim(exp)  # warm up (compile / load cache)
    t_fast = _median(lambda: _sim(exp), rep)
    res["sim20_fast_s"] = t_fast[0]
    out(f"paper scenario 20 s, fosmc_rbf, fast loop      {_fmt(t_fast)}  = {t_fast[0] / n_steps * 1e6:.2f} us/step, "
        f"{exp.sim.duration / t_fast[0]:.0f}x real time   [target <= 0.1 s, <= 5 us/step]")
    exp_ref = _experiment(["sim.engine=reference"])
    t_ref = _median(lambda: _sim(exp_ref), 1 if quick else 3)
    res["sim20_reference_s"] = t_ref[0]
    out(f"paper scenario 20 s, fosmc_rbf, reference loop {_fmt(t_ref)}  = {t_ref[0] / n_steps * 1e6:.1f} us/step "
        f"(fast is {t_ref[0] / t_fast[0]:.0f}x faster)")

    # -- horizons ----------------------------------------------------------------------------
    for horizon in (60.0, 200.0):
        e = _experiment([f"sim.duration={horizon}"])
        _sim(e)
        t = _median(lambda: _sim(e), max(1, rep // 2))
        res[f"sim{int(horizon)}_fast_s"] = t[0]
        out(f"horizon {horizon:5.0f} s, fast loop                  {_fmt(t)}  = {t[0] / t_fast[0]:.1f}x the 20 s run "
            f"({horizon / 20:.0f}x the work){'   [target <= 15x]' if horizon == 200 else ''}")

    # -- fractional operator alone -------------------------------------------------------------
    out("fractional operator alone (one order, 2 components), per push:")
    rng = np.random.default_rng(0)
    for n in (20_001, 60_001, 200_001):
        f = np.cumsum(rng.standard_normal((n, 2)), axis=0) * 1e-3
        row = {}
        for method in ("direct", "fft"):
            if method == "direct" and n > 60_001 and quick:
                continue
            op = GLDerivative(order=2.5, dt=1e-3, n_max=n, definition="gl", method=method)
            t0 = time.perf_counter()
            for k in range(n):
                op.push(f[k])
            row[method] = time.perf_counter() - t0
        res[f"gl_push_{n}"] = row
        txt = "  ".join(f"{m}: {v:6.2f} s ({v / n * 1e6:5.1f} us/push)" for m, v in row.items())
        out(f"  history {n:7d} samples   {txt}")

    # -- RBF layer and plant step alone (Python reference implementations) ------------------

    ctl = exp.controller
    y = rng.standard_normal(ctl.rbf.n_in) * 0.1
    s = np.array([0.01, -0.02])

    def rbf_step():
        for _ in range(1000):
            xi = ctl.rbf.features(y)
            ctl.rbf.output(xi)
            ctl.rbf.update(xi, s, 1e-3)

    t = _median(rbf_step, rep)
    out(f"RBF layer (N={ctl.rbf.n_nodes}, {ctl.rbf.n_in} inputs): features+output+update, NumPy  "
        f"{t[0] / 1000 * 1e6:6.2f} us/call")
    res["rbf_us"] = t[0] / 1000 * 1e6
    p = exp.robot.params
    z = np.array([0.0, 0.0, 1.5, 0.0, 0.1, 0.05])
    tau = np.array([0.1, 0.2])
    td = np.array([1.0, 1.0, 0.5])

    def plant_step():
        for _ in range(1000):
            from nhmr_exp.model.simulate import _rk4

            _rk4(z, tau, p, "y_theta", td, 1e-3, 1)

    t = _median(plant_step, rep)
    out(f"plant RK4 step (4 rhs calls), Python                       {t[0] / 1000 * 1e6:6.2f} us/step")
    res["plant_us"] = t[0] / 1000 * 1e6

    # -- MCAP writing alone ---------------------------------------------------------------------
    result = _sim(exp)
    sig = result.signals
    n_msg = len(CHANNELS) * sig["time"].size

    sizes: dict[str, int] = {}
    # log=fast: CDR, one /step channel, uncompressed chunks (conf/log/fast.yaml)
    logs = {"json": ("json", "families", "zstd"), "cdr": ("cdr", "families", "zstd"), "fast": ("cdr", "step", "none")}

    def write_mcap(key="json"):
        encoding, layout, compression = logs[key]
        channels = LAYOUTS[layout]
        with tempfile.TemporaryDirectory() as d:
            with RunWriter(Path(d) / "run.mcap", channels=channels, encoding=encoding, compression=compression) as w:
                for k0 in range(0, sig["time"].size, 1000):
                    k1 = min(k0 + 1000, sig["time"].size)
                    w.write_block(sig["time"][k0:k1], {tp: {f: sig[f][k0:k1] for f in fl}
                                                      for tp, fl in channels.items()})
            sizes[key] = (Path(d) / "run.mcap").stat().st_size

    for key in logs:
        write_mcap(key)  # load (or compile) the encoder's numba cache outside the timing
    # each log interleaved with simulations: the ratio should not ride on the machine's drift
    t_w: dict[str, list[float]] = {key: [] for key in logs}
    t_s: dict[str, list[float]] = {key: [] for key in logs}
    for _ in range(max(5, rep)):
        for key in logs:
            t_s[key].append(_median(lambda: _sim(exp), 1)[0])
            t_w[key].append(_median(lambda: write_mcap(key), 1)[0])
    stats = {}
    for key in logs:
        w = t_w[key]
        stats[key] = ((statistics.median(w), min(w), max(w)),
                      statistics.median(x / y for x, y in zip(w, t_s[key])))
    res["mcap_msgs_per_s"] = n_msg / stats["json"][0][0]
    labels = {"json": f"default (JSON), {n_msg} messages ({len(CHANNELS)} channels x {sig['time'].size})",
              "cdr": "log.encoding=cdr (ROS 2 CDR, same channels)    ",
              "fast": "log=fast (CDR, one /step message a step, no compression)"}
    out("MCAP writing alone (each log interleaved with simulations; 'adds' = median of write / simulation time)")
    for key, label in labels.items():
        (t, ratio) = stats[key]
        prefix = "mcap" if key == "json" else f"mcap_{key}"
        res[f"{prefix}_write_s"], res[f"{prefix}_bytes"], res[f"mcap_{key}_ratio"] = t[0], sizes[key], ratio
        n = n_msg if key != "fast" else sig["time"].size
        out(f"  {label}  {_fmt(t)}  = {n / t[0]:,.0f} messages/s, {sizes[key] / 1e6:.1f} MB; "
            f"adds {ratio * 100:.0f} % [target <= 50 %]")

    # -- per-job pipeline work, in-process ---------------------------------------------------------
    res["per_job"] = _per_job(exp, t_fast[0], res["mcap_write_s"], max(3, rep // 2), out)

    # -- whole processes ---------------------------------------------------------------------------
    with tempfile.TemporaryDirectory() as d:
        quiet = ["hydra/hydra_logging=disabled", "hydra/job_logging=disabled"]
        _cli(["run", "hydra.run.dir=warm", *quiet], d)  # warm the numba cache and the file system
        runs: dict[str, list[float]] = {"on": [], "off": [], "cdr": [], "fast": []}
        for i in range(max(rep, 3)):  # interleaved: the machine's speed drifts
            for key, extra in (("on", []), ("off", ["log=off"]), ("cdr", ["log.encoding=cdr"]), ("fast", ["log=fast"])):
                runs[key].append(_cli(["run", *extra, f"hydra.run.dir={key}{i}", *quiet], d))
        t_on, t_off, t_cdr, t_fl = (statistics.median(runs[k]) for k in ("on", "off", "cdr", "fast"))
        res["process_log_on_s"], res["process_log_off_s"], res["process_log_cdr_s"] = t_on, t_off, t_cdr
        res["process_log_fast_s"] = t_fl
        out(f"whole `nhmr-exp run` process: MCAP full rate {t_on:6.2f} s, log.encoding=cdr {t_cdr:6.2f} s, "
            f"log=fast {t_fl:6.2f} s, log=off {t_off:6.2f} s (start-up, compose, simulate, metrics)")

        # -- sweep speed-up ------------------------------------------------------------------------
        # Interleaved repetitions (this machine's speed drifts by ~20 % over minutes), medians.
        n_jobs = 8 if quick else 24
        reps = 1 if quick else 3
        grid = ["controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf", f"seed=range(0,{n_jobs // 3})", *quiet]
        setups = {
            "Hydra's joblib launcher + basic sweeper": ["hydra/launcher=joblib", "hydra/sweeper=hydra_basic"],
            "nhmr_joblib launcher + nhmr sweeper": ["hydra/launcher=nhmr_joblib"],
            "nhmr_pool launcher + nhmr sweeper": ["hydra/launcher=nhmr_pool"],
            "nhmr_pool, log=fast": ["hydra/launcher=nhmr_pool", "log=fast"],
        }
        res["sweep"] = {"jobs": n_jobs, "repetitions": reps}
        times: dict = {}
        k = 0
        for _ in range(reps):
            for label, extra in setups.items():
                for workers in (1, 2):
                    k += 1
                    times.setdefault((label, workers), []).append(_cli(
                        ["sweep", "--no-report", *grid, *extra, f"hydra.launcher.n_jobs={workers}",
                         f"hydra.sweep.dir=sw{k}"], d))
            # one job, our setup, one worker: the sweep's fixed cost (start-up, checks, first-job warm-up)
            times.setdefault("one job", []).append(_cli(
                ["sweep", "--no-report", "seed=0", *quiet, "hydra/launcher=nhmr_pool",
                 "hydra.launcher.n_jobs=1", f"hydra.sweep.dir=one{k}"], d))
            # two jobs on two workers: the 2-worker fixed cost (the check runs beside numba's start)
            times.setdefault("two jobs", []).append(_cli(
                ["sweep", "--no-report", "seed=0,1", *quiet, "hydra/launcher=nhmr_pool",
                 "hydra.launcher.n_jobs=2", f"hydra.sweep.dir=two{k}"], d))
        for label in setups:
            t1 = statistics.median(times[(label, 1)])
            t2 = statistics.median(times[(label, 2)])
            res["sweep"][label] = {"1": t1, "2": t2, "speedup": t1 / t2}
            out(f"{n_jobs}-job sweep, MCAP full rate, {label:40s}: 1 worker {t1:6.2f} s, 2 workers {t2:6.2f} s, "
                f"speed-up {t1 / t2:.2f}x [target >= 1.7x]")
        ours = res["sweep"]["nhmr_pool launcher + nhmr sweeper"]
        fixed = statistics.median(times["one job"])
        per_job = max(ours["1"] - fixed, 0.0) / max(n_jobs - 1, 1)
        fixed2 = statistics.median(times["two jobs"])
        serial = (fixed + (n_jobs - 1) * per_job) / (fixed + (n_jobs - 1) * per_job / 2)
        model = (fixed + (n_jobs - 1) * per_job) / (fixed2 + (n_jobs - 2) * per_job / 2)
        res["sweep"].update(fixed_s=fixed, fixed_2_workers_s=fixed2, per_job_s=per_job,
                            amdahl_bound=serial, model_speedup=model)
        out(f"  fixed cost of a sweep (a 1-job sweep: process start, config checks, worker warm-up) {fixed:.2f} s; "
            f"each further job {per_job:.3f} s on 1 worker (of which {t_fast[0]:.3f} s simulation); "
            f"were that fixed cost serial on 2 workers too, they could give at most {serial:.2f}x on {n_jobs} jobs (Amdahl)")
        out(f"  on 2 workers, where the check runs beside numba's start: a 2-job sweep {fixed2:.2f} s, so that "
            f"model gives {model:.2f}x on {n_jobs} jobs")
        if not quick:  # a longer sweep: the fixed cost amortised
            n_big = 96
            big = ["controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf", f"seed=range(0,{n_big // 3})", *quiet,
                   "hydra/launcher=nhmr_pool"]
            pairs = []  # two interleaved repetitions: one pair alone has swung from 1.5x to 1.8x
            for r in range(2):
                pairs.append(tuple(_cli(["sweep", "--no-report", *big, f"hydra.launcher.n_jobs={w}",
                                         f"hydra.sweep.dir=big{r}_{w}"], d) for w in (1, 2)))
            t1 = statistics.median(p[0] for p in pairs)
            t2 = statistics.median(p[1] for p in pairs)
            res["sweep"]["big"] = {"jobs": n_big, "1": t1, "2": t2, "speedups": [a / b for a, b in pairs]}
            out(f"{n_big}-job sweep, MCAP full rate, nhmr_pool: 1 worker {t1:6.2f} s, 2 workers {t2:6.2f} s, "
                f"speed-up {t1 / t2:.2f}x (medians of 2 interleaved runs; per run "
                f"{', '.join(f'{a / b:.2f}x' for a, b in pairs)})")
    return res


def _per_job(exp, t_sim: float, t_mcap: float, rep: int, out) -> dict:
    """Median cost of each step of one sweep job, measured in this process."""
    import json as _json

    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra._internal.utils import create_config_search_path
    from hydra.types import RunMode

    from nhmr_exp import schema
    from nhmr_exp.experiment import build
    from nhmr_exp.model.metrics import compute_metrics
    from nhmr_exp.paths import CONF_DIR
    from nhmr_exp.sweeping import CachingConfigLoader

    schema.register()
    loader = ConfigLoaderImpl(config_search_path=create_config_search_path(str(CONF_DIR)))
    master = loader.load_configuration(config_name="config", overrides=["hydra.sweep.dir=bench"],
                                       run_mode=RunMode.MULTIRUN)
    caching = CachingConfigLoader.wrap(loader)
    seeds = iter(range(10**6))
    caching.load_sweep_config(master, ["controller=fosmc_rbf", "seed=0"])
    t_compose = _median(lambda: loader.load_sweep_config(master, ["controller=fosmc_rbf", f"seed={next(seeds)}"]), rep)[0]
    t_cached = _median(lambda: caching.load_sweep_config(master, ["controller=fosmc_rbf", f"seed={next(seeds)}"]), rep)[0]
    cfg = caching.load_sweep_config(master, ["controller=fosmc_rbf", "seed=0"])
    t_build = _median(lambda: build(cfg), rep)[0]
    result = _sim(exp)
    with tempfile.TemporaryDirectory() as d:
        def metrics():
            m = compute_metrics(result, steady_state_from=exp.steady_state_from)
            (Path(d) / "metrics.json").write_text(_json.dumps(m, indent=2))
        t_metrics = _median(metrics, rep)[0]
    res = {"compose_hydra_s": t_compose, "compose_cached_s": t_cached, "build_s": t_build,
           "simulate_s": t_sim, "mcap_s": t_mcap, "metrics_s": t_metrics}
    out(f"per-job work (in-process medians): compose {t_compose:.3f} s by Hydra / {t_cached:.3f} s from the cache, "
        f"build {t_build:.3f} s, simulate {t_sim:.3f} s, MCAP {t_mcap:.3f} s, metrics {t_metrics:.3f} s "
        f"(plus Hydra's run_job: .hydra/*.yaml, logging)")
    return res


def _subprocess_sim_time(env) -> float:
    code = (
        "import time, numpy as np\n"
        "from nhmr_exp.bench import _experiment, _sim\n"
        "e = _experiment([])\n"
        "t = time.perf_counter(); _sim(e); print(time.perf_counter() - t)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr.strip().splitlines()[-1:])
    return float(proc.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    figures = run_benchmarks(quick=quick)
    if "--json" in sys.argv:
        print(json.dumps(figures, indent=2))
