"""The tables the README and docs print, regenerated from the runs that produce them.

A Markdown file marks each table it quotes from a run::

    <!-- numbers: paper/table1.md#1 -->
    | Controller | ... |
    | :-- | ... |
    <!-- /numbers -->

``paper/table1.md#1`` reads: run the source ``paper`` (see :data:`SOURCES`: a command line of the
project's own CLI), then take the first Markdown table of ``report/table1.md`` in its output
folder.  The block's text must be that table, byte for byte.

``python scripts/docs_numbers.py`` (``make docs-numbers``) runs every source that a block of
README.md or docs/*.md names and rewrites those blocks; ``--check`` rewrites nothing and exits 1
naming every block that differs from its run (CI runs the ``paper`` blocks, see
tests/test_docs_numbers.py); ``--only paper`` restricts it to some sources; ``--reuse`` takes the
output folders of an earlier call (``runs/docs-numbers/<source>/``) instead of running again.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "runs" / "docs-numbers"

#: source name -> (the CLI arguments of the run, ``{dir}`` = its output folder; what it costs here)
SOURCES: dict[str, tuple[list[str], str]] = {
    "paper": (["paper", "--out", "{dir}", "--formats", "png"], "9 runs of 20 s, ~20 s"),
    "cartesian": (
        ["sweep", "-j", "2", "experiment=cartesian", "sim.duration=120", "hydra.sweep.dir={dir}", "--formats", "png"],
        "the Cartesian study at 120 s (past the adaptation's transient), ~3 min",
    ),
    "implementation": (
        ["sweep", "-j", "2", "experiment=implementation", "hydra.sweep.dir={dir}", "--formats", "png"],
        "7 controllers x 54 settings of 30 s, ~6 min",
    ),
    "robustness_reduced": (
        [
            "sweep",
            "-j",
            "2",
            "experiment=robustness",
            "batch.axes.seed=[0,1,2,3,4,5]",
            "batch.axes.robot.inertia_scale=[0.8,1.2]",
            "batch.axes.robot.h_scale=[1.0]",
            "robot.mass_scale=0.8,1.2",
            "hydra.sweep.dir={dir}",
            "--formats",
            "png",
        ],
        "the reduced robustness grid, 216 runs, ~1 min",
    ),
    "fair": (
        [
            "fair",
            "{dir}/report",
            "-j",
            "2",
            "--controllers",
            "smc_rbf,fosmc_rbf_nochi,fosmc_rbf,smc,ctc_pd",
            "--formats",
            "png",
        ],
        "the fair comparison, 5 controllers x 150 trials, ~13 min",
    ),
    "long_horizon": (
        ["sweep", "-j", "2", "experiment=long_horizon", "hydra.sweep.dir={dir}", "--formats", "png"],
        "an hour of simulated time per controller and law, ~15 min",
    ),
}

BLOCK = re.compile(
    r"(?P<open><!-- numbers: (?P<source>[\w-]+)/(?P<file>[\w./-]+?)(?:#(?P<n>\d+))? -->\n)"
    r"(?P<body>.*?)"
    r"(?P<close><!-- /numbers -->)",
    flags=re.S,
)


@dataclass
class Block:
    path: Path
    source: str
    file: str
    n: int
    body: str

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}: {self.source}/{self.file}#{self.n}"


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("**/*.md"))]


def blocks(paths: list[Path]) -> list[Block]:
    out = []
    for path in paths:
        for m in BLOCK.finditer(path.read_text(encoding="utf-8")):
            out.append(Block(path, m["source"], m["file"], int(m["n"] or 1), m["body"]))
    return out


def nth_table(text: str, n: int) -> str | None:
    """The ``n``-th Markdown table of ``text`` (1-based): consecutive lines that start with ``|``."""
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return "\n".join(tables[n - 1]) + "\n" if len(tables) >= n else None


def run_source(name: str, *, reuse: bool) -> Path:
    args, cost = SOURCES[name]
    folder = OUT / name
    if reuse and (folder / "report").is_dir():
        return folder
    if folder.exists():
        shutil.rmtree(folder)
    OUT.mkdir(parents=True, exist_ok=True)
    cli = [str(Path(sys.executable).parent / "nhmr-exp")]
    cmd = cli + [a.replace("{dir}", str(folder)) for a in args]
    print(f"docs-numbers: {name}: {' '.join(cmd[1:])}  ({cost})", file=sys.stderr, flush=True)
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"docs-numbers: {name} failed (exit {proc.returncode}): {tail}")
    return folder


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block differs from its run")
    ap.add_argument("--only", default="", help="comma-separated sources to run (default: every source a block names)")
    ap.add_argument("--reuse", action="store_true", help="reuse runs/docs-numbers/<source>/ from an earlier call")
    opts = ap.parse_args(argv)
    found = blocks(markdown_files())
    unknown = sorted({b.source for b in found} - set(SOURCES))
    if unknown:
        raise SystemExit(f"docs-numbers: unknown source(s) {', '.join(unknown)}; known: {', '.join(SOURCES)}")
    wanted = [s for s in opts.only.split(",") if s] or sorted({b.source for b in found})
    bad = [s for s in wanted if s not in SOURCES]
    if bad:
        raise SystemExit(f"docs-numbers: --only {','.join(bad)}: unknown source; known: {', '.join(SOURCES)}")
    folders = {s: run_source(s, reuse=opts.reuse) for s in wanted}
    differ, missing = [], []

    def regenerate(path: Path, m: re.Match) -> str:
        b = Block(path, m["source"], m["file"], int(m["n"] or 1), m["body"])
        if b.source not in folders:
            return m[0]
        report = folders[b.source] / "report" / b.file
        table = nth_table(report.read_text(encoding="utf-8"), b.n) if report.is_file() else None
        if table is None:
            missing.append(f"{b.name}: no table {b.n} in {report}")
            return m[0]
        if table != b.body:
            differ.append(b)
        return m["open"] + table + m["close"]

    for path in sorted({b.path for b in found}):
        text = path.read_text(encoding="utf-8")
        new = BLOCK.sub(lambda m, path=path: regenerate(path, m), text)
        if new != text and not opts.check:
            path.write_text(new, encoding="utf-8")
    for line in missing:
        print(f"docs-numbers: {line}", file=sys.stderr)
    verb = "differs from its run" if opts.check else "rewritten from its run"
    for b in differ:
        print(f"docs-numbers: {b.name} {verb}", file=sys.stderr)
    n = sum(1 for b in found if b.source in folders)
    print(f"docs-numbers: {n} block(s) from {', '.join(wanted) or 'no source'}; {len(differ)} {verb}", file=sys.stderr)
    return 1 if missing or (opts.check and differ) else 0


if __name__ == "__main__":
    sys.exit(main())
