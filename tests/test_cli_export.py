"""`nhmr-exp export` (several runs into one MCAP, a topic prefix per run) and what `inspect`
prints for a damaged file."""

from __future__ import annotations

import numpy as np
from mcap.reader import make_reader

from nhmr_exp.recording import RunWriter, read_run

SHORT = ["sim=short", "sim.duration=0.3", "log.viz_rate_hz=10"]


def _topics(path):
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    counts = summary.statistics.channel_message_counts
    return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}


def test_export_merges_two_runs_under_their_prefixes(cli, tmp_path):
    for name, ctrl in (("a", "smc_rbf"), ("b", "fosmc_rbf")):
        res = cli("run", *SHORT, f"controller={ctrl}", f"hydra.run.dir=out/{name}")
        assert res.exit_code == 0, res.output
    a, b = tmp_path / "out/a/run.mcap", tmp_path / "out/b/run.mcap"
    res = cli("export", str(a), str(b), "--out", "both.mcap", "-p", "/smc", "-p", "/fosmc")
    assert res.exit_code == 0, res.output
    merged = _topics(tmp_path / "both.mcap")
    for prefix, src in (("/smc", a), ("/fosmc", b)):
        for topic, n in _topics(src).items():
            assert merged[prefix + topic] == n, (prefix, topic)
    assert len(merged) == len(_topics(a)) + len(_topics(b))
    # the merged file holds the same /step payloads, bit for bit
    log = read_run(tmp_path / "both.mcap")
    assert "/fosmc/step" in log.channels
    np.testing.assert_array_equal(log.channels["/fosmc/step"]["eta1"], read_run(b).signals()["eta1"])


def test_export_refuses_to_overwrite_and_checks_its_arguments(cli, tmp_path):
    assert cli("run", *SHORT, "hydra.run.dir=out/a").exit_code == 0
    src = tmp_path / "out/a/run.mcap"
    existing = tmp_path / "keep.mcap"
    existing.write_bytes(b"precious")
    res = cli("export", str(src), "--out", str(existing))
    assert res.exit_code == 2 and "exists; pass --force" in res.output
    assert existing.read_bytes() == b"precious"
    res = cli("export", str(src), "--out", "x.mcap", "-p", "/a", "-p", "/b")
    assert res.exit_code == 2 and "--prefix: 2 given for 1 file(s)" in res.output
    res = cli("export", str(src), "--out", "x.mcap", "-p", "no-slash")
    assert res.exit_code == 2 and "prefix='no-slash'" in res.output
    assert not (tmp_path / "x.mcap").exists()
    res = cli("export", "missing.mcap", "--out", "x.mcap")
    assert res.exit_code == 2 and "missing.mcap: no such file" in res.output
    res = cli("export", str(src), "--out", str(existing), "--force")
    assert res.exit_code == 0, res.output
    assert existing.read_bytes()[:5] == b"\x89MCAP"


def test_inspect_names_a_damaged_chunk(cli, tmp_path):
    path = tmp_path / "run.mcap"
    with RunWriter(path, channels={"/a": ["x"]}, compression="none", viz_rate_hz=0) as w:
        for b in range(3):
            t = (b * 50 + np.arange(50)) * 1e-3
            w.write_block(t, {"/a": {"x": t}})
    with open(path, "rb") as fh:
        bad = make_reader(fh).get_summary().chunk_indexes[1]
    raw = bytearray(path.read_bytes())
    raw[bad.chunk_start_offset + bad.chunk_length - 20] ^= 0xFF
    path.write_bytes(bytes(raw))
    res = cli("inspect", str(path))
    assert res.exit_code == 0, res.output
    assert "INCOMPLETE" in res.output
    assert f"damaged: chunk 1 at byte {bad.chunk_start_offset}" in res.output
    assert "100 messages" in res.output  # chunks 0 and 2 recovered
