"""Stability analysis: SPR decided analytically vs. complex evaluation of G(jw), KYP matrices
against eqs. (41)-(42) and (44) written out here, forward-Euler poles vs. eigenvalues."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import yaml
from scipy.signal import cont2discrete

from forcectrl import SimulationError, load_scenario, simulate
from forcectrl.analysis import (
    analyze,
    contact_step_map,
    force_loop_known_stiffness,
    kyp_pair,
    largest_stable_Ts,
    position_loop,
    position_step_map,
    spr_check,
    theorem2_conditions,
)
from forcectrl.cli.commands import main
from forcectrl.closedloop.scenario import shipped_scenario_path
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


def _zoh_loop(kP, kD, l1, l2, kg, T):
    """Independent build of the sampled contact loop: scipy's ZOH of the plant x'' = a,
    composed with the controller of (10)-(14) whose states advance by forward Euler."""
    Ad, Bd, *_ = cont2discrete((np.array([[0, 1], [0, 0.0]]), np.array([[0], [1.0]]),
                                np.eye(2), np.zeros((2, 1))), T, method="zoh")
    # controller: xidd = -l2 xid + l1 f_c, f_c = -kg x; a = -kD v - kP x + xidd + kD xid + kP xi
    K_xidd = np.array([-l1 * kg, 0, 0, -l2])
    K_a = np.array([-kP, -kD, kP, kD]) + K_xidd
    M = np.zeros((4, 4))
    M[:2, :2] = Ad
    M[:2] += Bd @ K_a[None, :]
    M[2:, 2:] = np.eye(2)
    M[2, 3] = T
    M[3] += T * K_xidd
    return M


def test_sampled_position_loop():
    lp = position_loop(2500, 90, 1e-3)
    Ac = np.array([[0, 1], [-2500, -90]], dtype=float)
    assert sorted(np.round(lp.poles, 9), key=lambda z: z.imag) == \
        pytest.approx(sorted(np.linalg.eigvals(Ac), key=lambda z: z.imag))
    # the case: kP = 1600, kD = 80, Ts = 0.03 has |z| = 1.557; the limit is 2/kD
    bad = position_loop(1600, 80, 0.03)
    assert bad.z_radius == pytest.approx(1.5568, abs=1e-4) and not bad.z_stable
    assert bad.Ts_max == pytest.approx(2 / 80, rel=1e-7)
    assert lp.Ts_max == pytest.approx(2 / 90, rel=1e-7)  # the paper's gains: 0.0222 s
    # against scipy's zero-order hold of the double integrator with the same feedback
    for T in (1e-3, 0.01, 0.024, 0.03):
        Ad, Bd, *_ = cont2discrete((np.array([[0, 1], [0, 0.0]]), np.array([[0], [1.0]]),
                                    np.eye(2), np.zeros((2, 1))), T, method="zoh")
        np.testing.assert_allclose(position_step_map(1600, 80, T),
                                   Ad - Bd @ np.array([[1600, 80]]), rtol=1e-12, atol=1e-14)
    # the reported limit separates stable from unstable sample times
    for factor, stable in ((0.99, True), (1.01, False)):
        assert position_loop(2500, 90, factor * lp.Ts_max).z_stable is stable


def test_sampled_contact_loop():
    for kP, kD, l1, l2, kg in ((2500, 90, 180, 30, 0.5), (400, 40, 4000, 200, 1.0)):
        for T in (1e-3, 5e-3, 0.02):
            np.testing.assert_allclose(contact_step_map(kP, kD, l1, l2, kg, T),
                                       _zoh_loop(kP, kD, l1, l2, kg, T), rtol=1e-12,
                                       atol=1e-12)
    # continuous poles: position s^2 + kD s + kP and force s^2 + lambda2 s + (k/k_hat) lambda1
    fl = force_loop_known_stiffness(2500, 90, 180, 30, 0.5, 1e-3)
    want = np.concatenate([np.roots([1, 90, 2500]), np.roots([1, 30, 90])])
    np.testing.assert_allclose(np.sort_complex(np.array(fl.poles)), np.sort_complex(want),
                               rtol=1e-6)
    assert largest_stable_Ts(lambda T: contact_step_map(400, 40, 4000, 200, 1.0, T)) == \
        pytest.approx(0.01, rel=1e-3)


@pytest.mark.parametrize("gains", [{"kP": 1600, "kD": 80}, {"kP": 2500, "kD": 90},
                                   {"kP": 400, "kD": 40, "lambda1": 4000, "lambda2": 200}],
                         ids=["issue-1600-80", "paper", "contact-limited"])
def test_predicted_ts_limit_matches_simulated_divergence(gains):
    """The largest stable Ts of analyze() is within 10% of the divergence boundary that
    bisection finds with simulate() (the run diverging or leaving its Jacobian bound)."""
    sc = load_scenario("paper_known_stiffness").with_overrides(**gains, k_hat=5000)
    pred = analyze(sc, with_kyp=False).Ts_max

    def diverges(T):
        try:
            simulate(sc, engine="loop", Ts=T)
        except SimulationError:
            return True
        return False

    lo, hi = 0.5 * pred, 2.0 * pred
    assert not diverges(lo) and diverges(hi)
    while hi - lo > 2e-3 * pred:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if diverges(mid) else (mid, hi)
    assert abs(0.5 * (lo + hi) / pred - 1) < 0.10, (pred, lo, hi)


def test_large_ts_is_flagged():
    sc = load_scenario("paper_known_stiffness").with_overrides(Ts=0.03)
    rep = analyze(sc)
    assert not rep.loops[0].z_stable
    assert any("as sampled" in w and "unstable" in w for w in rep.warnings)
    assert not any("as sampled" in w for w in analyze(load_scenario(
        "paper_known_stiffness")).warnings)
    # the case used to be reported stable: kP = 1600, kD = 80, Ts = 0.03
    rep = analyze(sc.with_overrides(kP=1600, kD=80))
    assert rep.Ts_max == pytest.approx(0.025, rel=1e-6) and rep.warnings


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
