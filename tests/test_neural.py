"""Tests of nhmr_exp.model.neural: centres, Gaussian features and update law (19)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhmr_exp.model.neural import RBFNetwork, make_centres


def test_make_centres_line_shape_and_values():
    c = make_centres(n_in=8, kind="line", n_nodes=7, low=-2.0, high=3.0)
    assert c.shape == (7, 8)
    # every centre lies on the diagonal, evenly spaced from low to high
    np.testing.assert_array_equal(c, np.repeat(c[:, :1], 8, axis=1))
    np.testing.assert_allclose(c[:, 0], np.linspace(-2.0, 3.0, 7))
    one = make_centres(n_in=4, kind="line", n_nodes=1, low=-1.0, high=3.0)
    assert one.shape == (1, 4)
    np.testing.assert_array_equal(one, 1.0)


def test_make_centres_grid_and_explicit():
    levels = [[-1.0, 1.0], [0.0], [-1.0, 0.0, 1.0]]
    c = make_centres(n_in=3, kind="grid", levels=levels)
    assert c.shape == (6, 3)
    assert {tuple(r) for r in c} == {(a, b, d) for a in levels[0] for b in levels[1] for d in levels[2]}
    e = make_centres(n_in=2, kind="explicit", explicit=[[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]])
    assert e.shape == (3, 2)
    np.testing.assert_array_equal(e[2], [4.0, 5.0])


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(kind="line", n_nodes=0), "controller.rbf.n_nodes"),
        (dict(kind="line", low=1.0, high=-1.0), "controller.rbf.low"),
        (dict(kind="line", low=float("nan")), "controller.rbf.low"),
        (dict(kind="grid"), "controller.rbf.levels"),
        (dict(kind="grid", levels=[[0.0], [1.0]]), "controller.rbf.levels"),
        (dict(kind="grid", levels=[[0.0], [], [1.0]]), "controller.rbf.levels"),
        (dict(kind="explicit"), "controller.rbf.explicit"),
        (dict(kind="explicit", explicit=[[0.0, 1.0]]), "controller.rbf.explicit"),
        (dict(kind="spiral"), "controller.rbf.kind"),
    ],
)
def test_make_centres_errors_name_the_key(kwargs, key):
    with pytest.raises(ValueError) as exc:
        make_centres(n_in=3, **kwargs)
    assert key in str(exc.value)


@pytest.mark.parametrize(
    "kwargs, key",
    [
        (dict(widths=0.0), "controller.rbf.width"),
        (dict(widths=[1.0, -1.0, 1.0]), "controller.rbf.width"),
        (dict(widths=1.0, gain=-1.0), "controller.rbf.gain"),
        (dict(widths=1.0, input_scale=0.0), "controller.rbf.input_scale"),
    ],
)
def test_rbf_network_errors_name_the_key(kwargs, key):
    with pytest.raises(ValueError) as exc:
        RBFNetwork(centres=np.zeros((3, 2)), **kwargs)
    assert key in str(exc.value)
    with pytest.raises(ValueError, match="controller.rbf"):
        RBFNetwork(centres=np.zeros((0, 2)), widths=1.0)


def test_features_range_closed_form_and_centre_value():
    rng = np.random.default_rng(11)
    centres = rng.uniform(-1, 1, size=(9, 8))
    widths = rng.uniform(0.5, 2.0, size=9)
    net = RBFNetwork(centres=centres, widths=widths, input_scale=1.0)
    assert net.n_nodes == 9 and net.n_in == 8
    for _ in range(200):
        y = rng.normal(0, 2, size=8)
        xi = net.features(y)
        assert xi.shape == (9,)
        assert np.all(xi > 0.0) and np.all(xi <= 1.0)
        ref = np.exp(-np.sum((y - centres) ** 2, axis=1) / widths**2)
        np.testing.assert_allclose(xi, ref, rtol=1e-13)
    for i in range(9):
        assert net.features(centres[i])[i] == 1.0
    # the feature falls to exp(-1) at distance sigma
    d = np.zeros(8)
    d[3] = widths[2]
    assert net.features(centres[2] + d)[2] == pytest.approx(math.exp(-1.0), rel=1e-12)


def test_input_scale_divides_inputs():
    centres = np.array([[1.0, 2.0], [0.0, 0.0]])
    net = RBFNetwork(centres=centres, widths=0.7, input_scale=[10.0, 0.5])
    y = np.array([10.0, 1.0])  # y / scale == centre 0
    assert net.features(y)[0] == 1.0
    assert net.features(y)[1] == pytest.approx(math.exp(-(1.0 + 4.0) / 0.49), rel=1e-12)


def test_update_law_and_output_and_reset():
    rng = np.random.default_rng(12)
    net = RBFNetwork(centres=rng.uniform(-1, 1, size=(5, 4)), widths=1.3, gain=2.5, n_out=2)
    np.testing.assert_array_equal(net.w_hat, 0.0)
    W0 = rng.normal(size=(5, 2))
    net.w_hat[:] = W0
    xi = net.features(rng.normal(size=4))
    s = np.array([0.3, -1.1])
    dt = 1e-3
    np.testing.assert_allclose(net.output(xi), W0.T @ xi, rtol=1e-14)
    net.update(xi, s, dt)
    np.testing.assert_allclose(net.w_hat, W0 + dt * 2.5 * np.outer(xi, s), rtol=1e-14, atol=1e-16)
    # the increment is exactly the rank-one outer product (eq. 19)
    np.testing.assert_allclose(net.w_hat - W0, dt * 2.5 * np.outer(xi, s), rtol=1e-9, atol=1e-18)
    net.reset()
    np.testing.assert_array_equal(net.w_hat, 0.0)
    # zero gain: no learning
    frozen = RBFNetwork(centres=np.zeros((2, 4)), widths=1.0, gain=0.0)
    frozen.update(np.ones(2), np.ones(2), 0.1)
    np.testing.assert_array_equal(frozen.w_hat, 0.0)
