"""End-to-end: the CLI writes MCAP logs and metrics, sweeps, reports and inspects."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from nhmr_exp.recording import CHANNELS, VIZ_TOPICS
from nhmr_exp.report.plots import FIGURES

SHORT = ["sim=short", "sim.duration=0.5", "sim.steady_state_from=0.25"]


def _metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def test_single_run_writes_mcap_and_metrics(cli, tmp_path):
    res = cli("run", *SHORT, "controller=fosmc_rbf", "hydra.run.dir=out/one")
    assert res.exit_code == 0, res.output
    folder = tmp_path / "out" / "one"
    m = _metrics(folder)
    assert m["status"] == "completed"
    assert m["controller"] == "fosmc_rbf"
    for key in ("l2.eta1", "l2.eta2", "peak_tau.right", "peak_tau.left", "energy", "chattering.right"):
        assert np.isfinite(m["metrics"][key]), key
    assert "sim.duration=0.5" in m["overrides"]
    with open(folder / "run.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    topics = {ch.topic: cid for cid, ch in summary.channels.items()}
    assert set(topics) == {"/step", *VIZ_TOPICS}  # the default log: one CDR message a step + Foxglove 3D
    counts = summary.statistics.channel_message_counts
    assert counts[topics["/step"]] == 501  # 0.5 s at 1 ms, both ends included
    # resolved config and provenance in the metadata
    from nhmr_exp.recording import read_run

    log = read_run(folder / "run.mcap")
    assert "duration: 0.5" in log.metadata["config"]["yaml"]
    assert log.metadata["provenance"]["git_commit"]
    assert log.metadata["status"]["status"] == "completed"


def test_mcap_round_trip_equals_simulation(cli, tmp_path):
    """Decoded MCAP messages equal what the simulation produced, sample by sample."""
    from nhmr_exp import compose
    from nhmr_exp.experiment import build
    from nhmr_exp.recording import read_run

    overrides = SHORT + ["controller=fosmc_rbf_nochi", "seed=3"]
    res = cli("run", *overrides, "hydra.run.dir=out/rt")
    assert res.exit_code == 0, res.output
    exp = build(compose(overrides))
    result = exp.simulate()
    sig = read_run(tmp_path / "out" / "rt" / "run.mcap").signals()
    for fields in CHANNELS.values():
        for f in fields:
            np.testing.assert_array_equal(sig[f], result[f], err_msg=f)
    np.testing.assert_array_equal(sig["time"], result.time)


@pytest.mark.slow  # end to end (sweeps, subprocesses, reports): CI runs it in make test-slow
def test_multirun_joblib_and_report(cli, tmp_path):
    res = cli(
        "sweep",
        *SHORT,
        "controller=smc_rbf,fosmc_rbf_nochi,fosmc_rbf",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "hydra.sweep.dir=sw",
    )
    assert res.exit_code == 0, res.output
    sweep = tmp_path / "sw"
    jobs = sorted(p.parent for p in sweep.glob("*/metrics.json"))
    assert len(jobs) == 3
    assert {_metrics(j)["controller"] for j in jobs} == {"smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf"}
    report = sweep / "report"
    import pandas as pd

    table = pd.read_csv(report / "table1.csv")
    assert list(table["controller"]) == ["smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf"]
    for stem in FIGURES:
        for ext in ("png", "pdf"):
            f = report / f"{stem}.{ext}"
            assert f.is_file() and f.stat().st_size > 1000, f
    md = (report / "report.md").read_text()
    assert f"{next(iter(FIGURES))}.png" in md and "0.1548" in md
    # the report can be rebuilt from the job folders alone
    (report / "table1.csv").unlink()
    res = cli("report", str(sweep))
    assert res.exit_code == 0, res.output
    assert (report / "table1.csv").is_file()


def test_inspect_prints_counts(cli, tmp_path):
    assert cli("run", *SHORT, "hydra.run.dir=out/i").exit_code == 0
    res = cli("inspect", "out/i/run.mcap")
    assert res.exit_code == 0, res.output
    assert "complete" in res.output
    for topic in ("/step", *VIZ_TOPICS):
        assert topic in res.output
    assert "501 messages" in res.output
    res = cli("inspect", "out/i/run.mcap", "--json")
    info = json.loads(res.output)
    assert info["channels"]["/step"]["messages"] == 501


def test_log_decimation_and_off(cli, tmp_path):
    assert cli("run", *SHORT, "log=decimated", "hydra.run.dir=out/d").exit_code == 0
    with open(tmp_path / "out/d/run.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    step = next(cid for cid, ch in summary.channels.items() if ch.topic == "/step")
    assert summary.statistics.channel_message_counts[step] == 51
    assert cli("run", *SHORT, "log=off", "hydra.run.dir=out/o").exit_code == 0
    assert not (tmp_path / "out/o/run.mcap").exists()
    assert _metrics(tmp_path / "out/o")["status"] == "completed"


def test_default_run_dirs_do_not_collide(cli, tmp_path):
    a = cli("run", *SHORT, "log=off")
    b = cli("run", *SHORT, "log=off")
    assert a.exit_code == b.exit_code == 0
    runs = list((tmp_path / "runs" / "single").iterdir())
    assert len(runs) == 2


def test_cfg_job_flag_passes_through(cli):
    res = cli("run", "--cfg", "job", "controller=smc_rbf", quiet=False)
    assert res.exit_code == 0, res.output
    assert "nhmr_exp.model.controllers.smc_rbf.SMCRBF" in res.output


@pytest.mark.slow  # end to end with reports (~30-80 s): CI runs it in make test-slow
def test_paper_command_serial_and_parallel_give_the_same_table(cli, tmp_path):
    """`nhmr-exp paper` (the main job, `make run`): three runs, Table 1 and the figures; with
    -j 2 (Hydra's joblib launcher) the same numbers as one after the other."""
    import pandas as pd

    tables = {}
    for jobs in ("1", "2"):
        res = cli("paper", "--out", f"paper{jobs}", "-j", jobs)
        assert res.exit_code == 0, res.output
        report = tmp_path / f"paper{jobs}" / "report"
        tables[jobs] = pd.read_csv(report / "table1.csv")
        for stem in list(FIGURES)[:2]:
            assert (report / f"{stem}.png").stat().st_size > 1000
        assert "smc_rbf" in res.output and "fosmc_rbf" in res.output
    assert list(tables["1"]["controller"]) == ["smc_rbf", "fosmc_rbf_nochi", "fosmc_rbf"]
    pd.testing.assert_frame_equal(tables["1"], tables["2"])


@pytest.mark.parametrize(
    "log, topics",
    [
        (
            "log=json",
            ["/state", "/reference", "/error", "/sliding", "/control", "/adaptation", "/disturbance", "/planar"],
        ),
        ("log=fast", ["/step"]),
    ],
)
@pytest.mark.slow  # end to end with reports (~30-80 s): CI runs it in make test-slow
def test_cdr_log_holds_the_same_run_and_feeds_the_report(cli, tmp_path, log, topics):
    """log=json (JSON-schema families) and log=fast (CDR, one /step channel, uncompressed chunks)
    hold the same signals bit for bit as the default log (CDR /step, zstd; the run is finite),
    the same metrics, and report / inspect work from them."""
    from nhmr_exp.recording import read_run

    base = [*SHORT, "controller=smc_rbf,fosmc_rbf", "seed=2"]
    for name, extra in (("default", []), ("other", [log])):
        res = cli("sweep", *base, *extra, f"hydra.sweep.dir=sw_{name}")
        assert res.exit_code == 0, res.output
    for job in ("0", "1"):
        j = read_run(tmp_path / "sw_default" / job / "run.mcap").signals()
        other = read_run(tmp_path / "sw_other" / job / "run.mcap")
        assert [t for t in other.channels if t not in VIZ_TOPICS] == topics
        c = other.signals()
        assert list(j) == list(c)
        for name in j:
            assert np.array_equal(j[name].view(np.uint64), c[name].view(np.uint64)), name
        assert _metrics(tmp_path / "sw_default" / job)["metrics"] == _metrics(tmp_path / "sw_other" / job)["metrics"]
    # an independent CDR decoder (mcap-ros2-support) reads the same values
    from mcap_ros2.decoder import DecoderFactory

    with open(tmp_path / "sw_default" / "1" / "run.mcap", "rb") as f:  # the default log: CDR
        decoded = [
            (ch.topic, m)
            for _s, ch, _m, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/step"], log_time_order=False
            )
        ]
    topic = "/step"
    eta1 = np.array([m.eta1 for tp, m in decoded if tp == topic])
    assert np.array_equal(eta1, read_run(tmp_path / "sw_default" / "1" / "run.mcap").signals()["eta1"])
    table = (tmp_path / "sw_other" / "report" / "table1.csv").read_text()
    assert table == (tmp_path / "sw_default" / "report" / "table1.csv").read_text()
    shown = cli("inspect", "sw_other/1/run.mcap")
    assert shown.exit_code == 0 and topics[-1] in shown.output and "eta1" in shown.output
