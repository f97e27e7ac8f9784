"""Where the configs live, for editable and non-editable installs alike.

A wheel carries ``conf/`` inside the package (``nhmr_exp/conf``, see
pyproject.toml); a source checkout has it beside the package.  The path is
absolute: a relative ``config_path`` breaks once the ``@hydra.main``
function is imported from elsewhere (console script, Typer, pytest).
"""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def conf_dir() -> Path:
    for cand in (_PKG / "conf", _PKG.parent / "conf"):
        if (cand / "config.yaml").is_file():
            return cand
    raise FileNotFoundError(
        f"nhmr-exp: no conf/ found at {_PKG / 'conf'} or {_PKG.parent / 'conf'}; reinstall the package"
    )


CONF_DIR = conf_dir()
