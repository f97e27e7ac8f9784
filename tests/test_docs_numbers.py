"""The tables the README and docs quote come out of runs: scripts/docs_numbers.py finds the marked
blocks, reruns their sources and compares (or rewrites) them; CI checks the `paper` blocks."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("docs_numbers", ROOT / "scripts" / "docs_numbers.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["docs_numbers"] = mod
    spec.loader.exec_module(mod)
    return mod


DOC = """# A page

text before
<!-- numbers: paper/table1.md -->
| a | b |
| :-- | --: |
| x | 0.1 |
<!-- /numbers -->
between
<!-- numbers: paper/table1.md#2 -->
| c |
| old |
<!-- /numbers -->
after
"""

REPORT = "# Table 1\n\n| a | b |\n| :-- | --: |\n| x | 0.2 |\n\nnotes\n\n| c |\n| new |\n"


def _fake(tmp_path, monkeypatch):
    tool = _tool()
    doc = tmp_path / "page.md"
    doc.write_text(DOC)
    run = tmp_path / "run"
    (run / "report").mkdir(parents=True)
    (run / "report" / "table1.md").write_text(REPORT)
    monkeypatch.setattr(tool, "ROOT", tmp_path)
    monkeypatch.setattr(tool, "markdown_files", lambda: [doc])
    monkeypatch.setattr(tool, "run_source", lambda name, reuse: run)
    return tool, doc


def test_nth_table_takes_consecutive_pipe_lines():
    tool = _tool()
    assert tool.nth_table(REPORT, 1) == "| a | b |\n| :-- | --: |\n| x | 0.2 |\n"
    assert tool.nth_table(REPORT, 2) == "| c |\n| new |\n"
    assert tool.nth_table(REPORT, 3) is None


def test_check_names_every_block_that_differs_and_changes_nothing(tmp_path, monkeypatch, capsys):
    tool, doc = _fake(tmp_path, monkeypatch)
    assert tool.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert "page.md: paper/table1.md#1 differs from its run" in err
    assert "page.md: paper/table1.md#2 differs from its run" in err
    assert doc.read_text() == DOC


def test_a_rewrite_replaces_only_the_blocks_and_then_checks_clean(tmp_path, monkeypatch):
    tool, doc = _fake(tmp_path, monkeypatch)
    assert tool.main([]) == 0
    text = doc.read_text()
    assert "| x | 0.2 |" in text and "| new |" in text and "| x | 0.1 |" not in text and "| old |" not in text
    assert text.startswith("# A page\n\ntext before\n") and "between\n" in text and text.endswith("after\n")
    assert tool.main(["--check"]) == 0


def test_an_unknown_source_is_refused(tmp_path, monkeypatch):
    tool, doc = _fake(tmp_path, monkeypatch)
    doc.write_text("<!-- numbers: nosuch/table1.md -->\n| a |\n<!-- /numbers -->\n")
    with pytest.raises(SystemExit, match="unknown source"):
        tool.main(["--check"])


@pytest.mark.slow  # runs `nhmr-exp paper` (~20-80 s): CI runs it in make test-slow
def test_the_paper_tables_of_the_readme_and_docs_are_those_of_a_fresh_run():
    tool = _tool()
    assert any(b.source == "paper" for b in tool.blocks(tool.markdown_files())), "no paper block in README/docs"
    assert tool.main(["--check", "--only", "paper"]) == 0


#: the studies the docs quote besides Table 1, and what a check of each costs on 2 cores
STUDY_SOURCES = {
    "robustness_reduced": "216 runs, ~1 min",
    "cartesian": "24 jobs of 120 s, ~3 min",
    "implementation": "378 runs of 30 s, ~6 min",
    "long_horizon": "15 runs of an hour, ~8 min",
}


#: sources too costly for CI, checked with `make docs-numbers ARGS="--check --only <source>"`
ON_REQUEST = {"fair": "5 controllers x 150 Optuna trials, ~13 min"}


@pytest.mark.slow  # reruns a study (see STUDY_SOURCES): CI runs it in make test-slow
@pytest.mark.parametrize("source", sorted(STUDY_SOURCES))
def test_the_study_tables_of_the_docs_are_those_of_a_fresh_run(source):
    tool = _tool()
    assert set(STUDY_SOURCES) | set(ON_REQUEST) | {"paper"} == set(tool.SOURCES), "a source no test names"
    assert any(b.source == source for b in tool.blocks(tool.markdown_files())), f"no {source} block in the docs"
    assert tool.main(["--check", "--only", source]) == 0
