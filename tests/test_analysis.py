"""Stability analysis: SPR decided analytically vs. complex evaluation of G(jw), KYP matrices
against eqs. (41)-(42) and (44) written out here, forward-Euler poles vs. eigenvalues."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import yaml

from forcectrl import load_scenario, simulate
from forcectrl.analysis import (
    analyze,
    force_loop_known_stiffness,
    kyp_pair,
    position_loop,
    spr_check,
    theorem2_conditions,
)
from forcectrl.cli import main
from forcectrl.scenario import shipped_scenario_path
from forcectrl.simulate import GainWarning


def G(w: np.ndarray, l1: float, l2: float, l3: float, k: float = 1.0) -> np.ndarray:
    """Eq. (37) evaluated on s = jw with complex arithmetic (independent of the closed form)."""
    s = 1j * np.asarray(w, dtype=float)
    return k * l1 * (s + l3) / (s**2 + l2 * s + l1)


W = np.logspace(-3, 6, 20001)


def test_paper_gains_are_not_spr_band_from_23_2():
    r = spr_check(180, 30, 45, k=5000)
    assert r.hurwitz and not r.positive_on_axis and not r.high_frequency and not r.spr
    lo, hi = r.band
    assert lo == pytest.approx(math.sqrt(180 * 45 / 15), rel=1e-12)
    assert 23.2 < lo < 23.3 and math.isinf(hi)
    re = G(W, 180, 30, 45, 5000).real
    assert np.all(re[W < lo * (1 - 1e-6)] > 0) and np.all(re[W > lo * (1 + 1e-6)] < 0)
    assert r.sweep_min < 0
    assert any("lambda3 < lambda2" in why for why in r.reasons)


def test_lambda3_20_is_spr():
    r = spr_check(180, 30, 20, k=5000)
    assert r.spr and r.band is None and r.reasons == ()
    g = G(W, 180, 30, 20, 5000)
    assert np.all(g.real > 0)
    big = np.array([1e5, 1e6, 1e7])
    assert np.all(big**2 * G(big, 180, 30, 20, 5000).real > 0.99 * 5000 * 180 * (30 - 20))


@pytest.mark.parametrize(("l1", "l2", "l3", "spr", "positive", "band"), [
    (180, 30, 30, False, True, None),          # positive real, high-frequency condition fails
    (180, 30, -5, False, False, (0.0, math.sqrt(180 * 5 / 35))),
    (180, 30, 0, False, False, (0.0, 0.0)),
    (180, -1, 10, False, False, "any"),        # not Hurwitz
    (1, 1, 0.5, True, True, None),
])
def test_known_cases(l1, l2, l3, spr, positive, band):
    r = spr_check(l1, l2, l3)
    assert r.spr is spr and r.positive_on_axis is positive
    if band is None:
        assert r.band is None
    elif band != "any":
        assert r.band == pytest.approx(band)
    if l2 < 0:
        assert not r.hurwitz


def test_analytic_decision_agrees_with_sweep():
    rng = np.random.default_rng(5)
    for _ in range(300):
        l1, l2 = rng.uniform(1, 500), rng.uniform(1, 100)
        l3 = rng.uniform(-0.2, 2.0) * l2
        r = spr_check(l1, l2, l3)
        re = G(W, l1, l2, l3).real
        assert r.positive_on_axis == bool(np.all(re > 0) and l3 > 0), (l1, l2, l3)
        assert r.spr == (0 < l3 < l2)


@pytest.mark.parametrize(("l1", "l2", "l3", "k"), [(180, 30, 20, 5000), (180, 30, 1, 1),
                                                   (180, 30, 29.5, 1e4), (4, 3, 2, 1),
                                                   (1e4, 200, 100, 1e5)])
def test_kyp_pair_satisfies_41_42_and_44(l1, l2, l3, k):
    res = kyp_pair(l1, l2, l3, k)
    assert res.exists
    A = np.array([[0, -l1], [1, -l2]], dtype=float)       # eq. (33)
    b1 = np.array([k * l1 * l3, k * l1])                  # eq. (34)
    b2, c = np.array([1.0, 0.0]), np.array([0.0, 1.0])    # eqs. (35), (36)
    P, Q = res.P, res.Q
    assert np.array_equal(P, P.T) and np.allclose(Q, Q.T, rtol=0, atol=1e-12)
    assert np.linalg.eigvalsh(P).min() > 0 and np.linalg.eigvalsh(Q).min() > 0
    scale = max(1.0, np.abs(P).max() * np.abs(A).max())
    assert np.abs(A.T @ P + P @ A + Q).max() <= 1e-9 * scale   # (41)
    assert np.abs(P @ b1 - c).max() <= 1e-9                     # (42)
    p, q = np.linalg.eigvalsh(P).max(), np.linalg.eigvalsh(Q).min()
    assert res.mu_min == pytest.approx(p * p / q, rel=1e-9)
    mu = 1.001 * res.mu_min                                     # (44): Vdot <= 0
    rng = np.random.default_rng(1)
    for _ in range(200):
        x, e = rng.normal(size=2), rng.normal()
        assert -x @ Q @ x + 2 * x @ P @ b2 * e - mu * e * e <= 1e-12 * (x @ x + e * e)


def test_no_kyp_pair_without_spr():
    res = kyp_pair(180, 30, 45, 5000)
    assert not res.exists and res.P is None
    assert "not strictly positive real" in res.statement and "23.24" in res.statement


def test_theorem2_uses_the_corrected_condition():
    conds = {c.name: c.holds for c in theorem2_conditions(2500, 90, 4e-5, 180, 30, 45)}
    assert conds["0 < lambda3 < lambda2 (corrected (40))"] is False
    assert all(v for n, v in conds.items() if "lambda3" not in n)
    assert all(c.holds for c in theorem2_conditions(2500, 90, 4e-5, 180, 30, 20))


def test_loop_poles_and_forward_euler():
    lp = position_loop(2500, 90, 1e-3)
    Ac = np.array([[0, 1], [-2500, -90]], dtype=float)
    assert sorted(np.round(lp.poles, 9), key=lambda z: z.imag) == \
        pytest.approx(sorted(np.linalg.eigvals(Ac), key=lambda z: z.imag))
    zs = np.linalg.eigvals(np.eye(2) + 1e-3 * Ac)
    assert max(abs(zs)) == pytest.approx(lp.z_radius) and lp.z_stable
    # the reported limit separates stable from unstable sample times
    for factor, stable in ((0.99, True), (1.01, False)):
        Ts = factor * lp.Ts_max
        assert bool(max(abs(np.linalg.eigvals(np.eye(2) + Ts * Ac))) < 1) is stable
        assert position_loop(2500, 90, Ts).z_stable is stable
    # known-stiffness force loop with mismatch: s^2 + lambda2 s + (k/k_hat) lambda1
    fl = force_loop_known_stiffness(180, 30, 0.5, 1e-3)
    assert np.allclose(sorted(np.real(fl.poles)), sorted(np.roots([1, 30, 90]).real))


def test_large_ts_is_flagged():
    sc = load_scenario("paper_known_stiffness").with_overrides(Ts=0.05)
    rep = analyze(sc)
    assert not rep.loops[0].z_stable
    assert any("forward-Euler" in w and "unstable" in w for w in rep.warnings)
    assert not any("forward-Euler" in w for w in analyze(load_scenario(
        "paper_known_stiffness")).warnings)


@pytest.mark.parametrize("name", ["paper_adaptive", "paper_known_stiffness"])
def test_analyze_cli(name, tmp_path, capsys):
    fig = tmp_path / "spr.png"
    assert main(["analyze", name, "--figure", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "## Loop poles" in text and "## Warnings" in text
    assert main(["analyze", name, "--json", "--no-figure"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["scenario"] == name and rep["warnings"]
    if name == "paper_adaptive":
        assert "**SPR: no**" in text and "23.24" in text and fig.stat().st_size > 10000
        assert rep["spr"]["spr"] is False and rep["spr"]["band"][1] == "inf"
        assert rep["kyp"]["exists"] is False
    else:
        assert rep["spr"] is None and "Theorem 1" in text and not fig.exists()


def test_simulate_records_gain_warnings(tmp_path, capsys):
    out = tmp_path / "run"
    sc = tmp_path / "short.yaml"
    doc = yaml.safe_load(shipped_scenario_path("paper_adaptive").read_text())
    doc["simulation"]["duration"] = 0.2
    sc.write_text(yaml.safe_dump(doc))
    assert main(["simulate", str(sc), "--out", str(out)]) == 0
    assert "warning: " in capsys.readouterr().err
    recorded = json.loads((out / "metrics.json").read_text())["warnings"]
    # the gain warning, and (a 0.2-s run stops before the plane) the no-contact warning
    assert len(recorded) == 2 and "Theorem 2" in recorded[0] and "no contact" in recorded[1]
    assert json.loads((out / "metrics.json").read_text())["contact"] is False
    with pytest.warns(GainWarning, match="Theorem 2"):
        simulate(str(sc))
    # inside the proven region: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", GainWarning)
        r = simulate(str(sc), lambda3=20.0)
    assert not [w for w in r.metrics["warnings"] if "Theorem" in w]
