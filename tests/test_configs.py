"""Every YAML of every config group composes and instantiates (discovered by glob)."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from nhmr_exp import schema
from nhmr_exp.experiment import ConfigError, build
from nhmr_exp.paths import CONF_DIR

GROUPS = ["robot", "trajectory", "disturbance", "gains", "controller", "sim", "log", "experiment"]
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((CONF_DIR / g).glob("*.yaml"))]


def _compose(overrides):
    schema.register()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def _partner(group, option):
    """A v_omega option needs a v_omega partner (robot=vomega / trajectory=circle)."""
    from hydra.utils import instantiate

    if group == "trajectory":
        cfg = _compose([f"trajectory={option}"])
        return ["robot=vomega"] if instantiate(cfg.trajectory).reduction == "v_omega" else []
    if group == "robot":
        cfg = _compose([f"robot={option}"])
        return ["trajectory=circle"] if cfg.robot.reduction == "v_omega" else []
    return []


def test_every_group_has_options():
    for g in GROUPS:
        assert list((CONF_DIR / g).glob("*.yaml")), f"conf/{g}/ is empty"


@pytest.mark.parametrize("group,option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_option_composes_and_builds(group, option):
    overrides = [f"{group}={option}"] + _partner(group, option)
    cfg = _compose(overrides)
    exp = build(cfg)
    assert exp.sim.n_steps >= 1
    assert exp.trajectory.reduction == exp.robot.reduction


@pytest.mark.parametrize("group,option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_yaml_starts_with_description(group, option):
    first = (CONF_DIR / group / f"{option}.yaml").read_text().splitlines()[0]
    if first.startswith("# @package"):
        first = (CONF_DIR / group / f"{option}.yaml").read_text().splitlines()[1]
    assert first.startswith("# ") and len(first) > 10, f"{group}/{option}.yaml needs a one-line description"


def test_typo_in_typed_group_fails_at_compose_time():
    with pytest.raises(Exception) as exc:
        _compose(["sim.dtt=0.001"])
    assert "dtt" in str(exc.value)


def test_wrong_type_fails_at_compose_time():
    with pytest.raises(Exception) as exc:
        _compose(["sim.dt=fast"])
    assert "dt" in str(exc.value)


def test_gains_are_shared_by_the_variants():
    """Changing a shared gain changes it in every variant (one source of truth)."""
    for ctrl in ("fosmc_rbf", "fosmc_rbf_nochi", "smc_rbf"):
        cfg = _compose([f"controller={ctrl}", "gains.k1=[7.0,8.0]", "gains.lam=[3.0,4.0]"])
        exp = build(cfg)
        assert list(exp.controller.k1) == [7.0, 8.0]
        assert list(exp.controller.lam) == [3.0, 4.0]


def test_vomega_trajectory_with_ytheta_robot_is_a_clear_error():
    cfg = _compose(["trajectory=circle"])
    with pytest.raises(ConfigError, match="robot=vomega"):
        build(cfg)
