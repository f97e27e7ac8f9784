"""nhmr_exp.model.filters against scipy.signal (the closed-form design and the recursion)."""

import numpy as np
import pytest
import scipy.signal as ss

from nhmr_exp.model.filters import butter_lowpass_sos, sosfilt


@pytest.mark.parametrize("order", [2, 4, 6])
@pytest.mark.parametrize("fc, fs", [(5.0, 1000.0), (2.0, 1000.0), (100.0, 1000.0), (0.3, 10.0)])
def test_even_order_sections_equal_scipy(order, fc, fs):
    ours = butter_lowpass_sos(order, fc, fs)
    ref = ss.butter(order, fc, fs=fs, output="sos")
    np.testing.assert_allclose(ours, ref, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("order", [1, 3, 4, 5])
def test_filter_output_equals_scipy(order):
    sos = butter_lowpass_sos(order, 5.0, 1000.0)
    x = np.random.default_rng(1).standard_normal((4000, 3))
    ref = ss.sosfilt(ss.butter(order, 5.0, fs=1000.0, output="sos"), x, axis=0)
    out = sosfilt(sos, x)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(sosfilt(sos, x[:, 1]), out[:, 1], rtol=0, atol=0)


def test_closed_form_response():
    """|H(e^{i w})| = 1 at DC, 1/sqrt(2) at the cut-off, and the Butterworth magnitude
    1/sqrt(1 + (tan(w/2)/tan(wc/2))^(2N)) everywhere (bilinear transform of the prototype)."""
    fs, fc, n = 1000.0, 5.0, 4
    sos = butter_lowpass_sos(n, fc, fs)
    f = np.array([0.0, 1.0, fc, 20.0, 200.0])
    w = 2 * np.pi * f / fs
    zi = np.exp(-1j * w)
    h = np.ones_like(zi)
    for b0, b1, b2, _a0, a1, a2 in sos:
        h *= (b0 + b1 * zi + b2 * zi**2) / (1 + a1 * zi + a2 * zi**2)
    expected = 1 / np.sqrt(1 + (np.tan(w / 2) / np.tan(np.pi * fc / fs)) ** (2 * n))
    np.testing.assert_allclose(np.abs(h), expected, rtol=1e-9)
    assert abs(np.abs(h[2]) - 2**-0.5) < 1e-9


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"order": 0, "cutoff_hz": 5.0, "fs": 1000.0}, "order"),
        ({"order": 4, "cutoff_hz": 500.0, "fs": 1000.0}, "cutoff_hz"),
        ({"order": 4, "cutoff_hz": 0.0, "fs": 1000.0}, "cutoff_hz"),
    ],
)
def test_bad_design_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        butter_lowpass_sos(**kwargs)


def test_bad_sos_shape():
    with pytest.raises(ValueError, match="sos"):
        sosfilt(np.ones((2, 5)), np.zeros(10))
