"""The README's examples run as a user types them (slow: one is the full robustness grid)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _examples() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    cli = text[text.index("## CLI") :]
    block = re.search(r"Examples:\n\n```sh\n(.*?)```", cli, flags=re.S)
    assert block, "README: no example block under ## CLI"
    lines = [line.split("#", 1)[0].strip() for line in block.group(1).splitlines()]
    return [line for line in lines if line]


def test_the_readme_has_examples_of_every_command_it_documents():
    commands = {shlex.split(line)[1] for line in _examples()}
    assert {"run", "sweep", "inspect"} <= commands


@pytest.mark.slow
def test_every_readme_example_runs(tmp_path):
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    last_run: Path | None = None
    for line in _examples():
        if "<stamp>" in line:
            assert last_run is not None, line
            line = line.replace("runs/single/<stamp>", str(last_run.relative_to(tmp_path)))
        proc = subprocess.run(shlex.split(line), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1200)
        assert proc.returncode == 0, f"{line}\n{proc.stderr[-3000:]}"
        found = re.search(r"run folder: (\S+)", proc.stderr)
        if found and (tmp_path / found.group(1) / "run.mcap").is_file():
            last_run = tmp_path / found.group(1)
        if line.split()[1] == "sweep":
            assert "sweep folder:" in proc.stderr and "failed" not in proc.stderr.split("sweep folder:")[-1], line
