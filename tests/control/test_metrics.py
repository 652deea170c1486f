"""Control metrics on analytic responses with known values."""

from __future__ import annotations

import numpy as np

from hrljax.eval.control_metrics import METRICS, response_metrics

DT = 0.01


def _first_order(tau=2.0, duration=20.0):
    t = np.arange(0, duration, DT)
    return t, 1 - np.exp(-t / tau)


def _second_order(zeta=0.25, wn=0.5, duration=80.0):
    t = np.arange(0, duration, DT)
    wd = wn * np.sqrt(1 - zeta**2)
    return t, 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))


def test_first_order_rise_settling_no_overshoot_and_integrals():
    tau = 2.0
    t, y = _first_order(tau)
    m = response_metrics(y, np.ones_like(y), np.ones_like(y), DT)
    assert abs(float(m["rise_time"]) - tau * np.log(9)) < 1e-3
    assert abs(float(m["settling_time"]) - tau * np.log(50)) < 1e-3
    assert float(m["overshoot"]) == 0.0
    assert abs(float(m["iae"]) - np.sum(np.exp(-t / tau)) * DT) < 1e-4  # ≈ τ (1 − e^{−10}) + O(dt)
    assert abs(float(m["iae"]) - tau) < 0.01
    assert abs(float(m["ise"]) - tau / 2) < 0.01
    assert float(m["tv_u"]) == 0.0
    assert abs(float(m["steady_state_error"]) - np.mean(np.exp(-t[-200:] / tau))) < 1e-6


def test_second_order_overshoot_is_the_textbook_value():
    zeta = 0.25
    _, y = _second_order(zeta)
    m = response_metrics(y, np.zeros_like(y), np.ones_like(y), DT)
    assert abs(float(m["overshoot"]) - 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))) < 1e-2
    assert 4 / (zeta * 0.5) * 0.8 < float(m["settling_time"]) < 4 / (zeta * 0.5) * 1.1  # ≈ 4/(ζω_n)


def test_step_at_a_later_index_from_a_nonzero_level_and_downward():
    _, y = _first_order()
    pad = 300
    trace = np.concatenate([np.full(pad, 2.0), 2.0 - 3.0 * y])  # from 2 down to −1, starting at index pad
    sp = np.concatenate([np.full(pad, 2.0), np.full(len(y), -1.0)])
    m = response_metrics(trace, np.zeros_like(trace), sp, DT, start=pad)
    assert abs(float(m["rise_time"]) - 2.0 * np.log(9)) < 1e-3
    assert abs(float(m["settling_time"]) - 2.0 * np.log(50)) < 1e-3
    assert float(m["overshoot"]) == 0.0


def test_batched_total_variation_and_unsettled_and_no_step():
    u = np.array([[0.0, 1.0, -1.0, 2.0], [0.0, 0.0, 0.0, 0.0]])
    y = np.array([[0.0, 0.5, 1.5, 0.5], [0.0, 0.0, 0.0, 0.0]])
    sp = np.array([[1.0] * 4, [0.0] * 4])
    m = response_metrics(y, u, sp, 1.0, start=np.array([0, 0]))
    assert set(m) == set(METRICS) and m["tv_u"].shape == (2,)
    np.testing.assert_allclose(np.asarray(m["tv_u"]), [6.0, 0.0])
    assert np.isnan(float(m["settling_time"][0]))  # last sample outside the band
    assert abs(float(m["overshoot"][0]) - 50.0) < 1e-4
    assert all(np.isnan(float(m[k][1])) for k in ("rise_time", "overshoot", "settling_time"))
    np.testing.assert_allclose(np.asarray(m["iae"]), [1.0 + 0.5 + 0.5 + 0.5, 0.0])
