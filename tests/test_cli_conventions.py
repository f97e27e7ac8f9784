"""What a researcher expects of a CLI, and of a package installed beside other Hydra apps:
--version, --help listing the config groups, shell completion, and no plugin of ours in Hydra."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent


def test_version_is_the_projects(cli):
    res = cli("--version")
    assert res.exit_code == 0
    assert res.output.strip() == f"nhmr-exp {metadata.version('nhmr-exp')}"


def test_run_help_lists_the_config_groups_and_their_options(cli):
    res = cli("run", "--help")
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    for group in ("controller", "robot", "trajectory", "disturbance", "sim", "log", "experiment"):
        options = sorted(p.stem for p in (ROOT / "conf" / group).glob("*.yaml"))
        assert f"{group}: {', '.join(options)}" in text, group
    assert "hydra/launcher=basic|joblib|submitit_local|slurm|ray_local|ray" in text


def test_completion_of_overrides():
    from nhmr_exp.cli import complete_override

    assert complete_override(None, "controller=fo") == [
        "controller=fosmc_rbf",
        "controller=fosmc_rbf_hw",
        "controller=fosmc_rbf_nochi",
    ]
    assert "trajectory=" in complete_override(None, "traj")
    keys = complete_override(None, "sim.d")
    assert "sim.dt=" in keys and "sim.duration=" in keys
    assert "hydra/launcher=joblib" in complete_override(None, "hydra/launcher=j")


def _complete(words: str, tmp_path) -> list[str]:
    """What bash completion of the console script offers for ``words`` (Click's protocol)."""
    env = dict(
        os.environ,
        _NHMR_EXP_COMPLETE="complete_bash",
        COMP_WORDS=words,
        COMP_CWORD=str(len(words.split()) - (0 if words.endswith(" ") else 1)),
    )
    proc = subprocess.run(
        [sys.executable, "-c", "from nhmr_exp.cli import main; main()"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def test_shell_completion_of_commands_and_overrides(tmp_path):
    assert {"run", "sweep", "paper", "report", "inspect"} <= set(_complete("nhmr-exp ", tmp_path))
    assert "--install-completion" in _complete("nhmr-exp --inst", tmp_path)
    got = _complete("nhmr-exp run controller=smc", tmp_path)
    assert "controller=smc_rbf" in got, got
    # bash splits a word at "=" (COMP_WORDBREAKS): the words are `controller`, `=`, `fo`; the
    # option names alone are offered (bash puts them after the "=")
    assert _complete("nhmr-exp run controller = fo", tmp_path) == ["fosmc_rbf", "fosmc_rbf_hw", "fosmc_rbf_nochi"]
    assert "ctc_pd" in _complete("nhmr-exp sweep sim=short controller = ", tmp_path)
    assert "joblib" in _complete("nhmr-exp sweep hydra/launcher = ", tmp_path)


def test_a_foreign_hydra_app_sweeps_with_hydras_own_basic_sweeper(tmp_path):
    """Installing nhmr-exp changes no other program: a two-line Hydra app run with the project's
    interpreter sweeps with Hydra's BasicSweeper and no class of ours appears."""
    (tmp_path / "foreign.py").write_text(
        textwrap.dedent("""
        import hydra
        hydra.main(version_base=None, config_path=None)(lambda cfg: print("x =", cfg.get("x")))()
    """)
    )
    proc = subprocess.run(
        [sys.executable, "foreign.py", "-m", "+x=1,2", "hydra.sweep.dir=sw"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "x = 1" in proc.stdout and "x = 2" in proc.stdout
    saved = (tmp_path / "sw" / "multirun.yaml").read_text()
    assert OmegaConf.create(saved).hydra.sweeper._target_ == "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
    assert "nhmr" not in saved.lower()
    info = subprocess.run(
        [sys.executable, "foreign.py", "--info", "plugins"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert info.returncode == 0 and "nhmr" not in (info.stdout + info.stderr).lower()


def test_no_private_api_of_hydra_mcap_or_the_standard_library_in_the_edges():
    import re

    for name in ("cli.py", "app.py", "hydra_errors.py", "paths.py"):
        text = (ROOT / "nhmr_exp" / name).read_text()
        assert "hydra._internal" not in text, name
        assert not re.search(r"\bos\._exit\b|atexit\._|_run_hydra|create_main_hydra", text), name
