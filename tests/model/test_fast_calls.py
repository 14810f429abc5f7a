"""The model's Python face (issue 21): direct calls of the compiled C, batched calls with
numpy's broadcasting, ``out=`` and ``workers``, against the CasADi Functions of the same
model on every shipped arm and the test arms."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from forcectrl import load_model
from forcectrl.model.calls import ModelCalls, extension
from tests.helpers import SHIPPED

#: method -> its arguments (names of the random arrays)
METHODS = {"fk": "q", "J": "q", "Jdot": "q qd", "B": "q", "C": "q qd", "g": "q",
           "friction": "qd", "R": "q", "Jg": "q", "Jg_drift": "q qd", "frames": "q",
           "nle": "q qd", "rnea": "q qd qdd", "fd": "q qd qdd", "regressor": "q qd qdd",
           "base_regressor": "q qd qdd"}
QUICK_TEST_ARMS = ["rprr_modified", "arm7_standard", "dense3"]
SLOW_TEST_ARMS = ["dense5", "dense6", "dense7"]


def _model(name, test_arms):
    return load_model(name if name in SHIPPED else test_arms(name))


def _states(n, count, seed=1):
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(-1.5, 1.5, (count, n)) for k in ("q", "qd", "qdd")}


def _casadi(m, name, *args):
    """The CasADi Function's value as the method's shape (the reference)."""
    out = np.asarray(m.functions[name](*args).full())
    return out.T if name == "frames" else (out.ravel() if out.shape[1] == 1 else out)


def _check_arm(m):
    S = _states(m.n, 6)
    for name, names in METHODS.items():
        method = getattr(m, name)
        args = [S[k] for k in names.split()]
        batched = method(*args)
        for s in range(6):
            one = method(*(a[s] for a in args))
            ref = _casadi(m, name, *(a[s] for a in args))
            assert one.shape == ref.shape, name
            np.testing.assert_allclose(one, ref, rtol=1e-13, atol=1e-13, err_msg=name)
            assert np.array_equal(batched[s], one), f"{name}: batch differs from single"
        assert np.array_equal(method(*args, workers=3), batched), f"{name}: workers"
    t = m.terms(S["q"][0], S["qd"][0])  # its own form (one set of shared subexpressions)
    for k in ("p", "J", "B", "g"):
        ref = _casadi(m, "fk" if k == "p" else k, S["q"][0])
        np.testing.assert_allclose(t[k], ref, rtol=1e-12, atol=1e-12, err_msg=k)
    assert m.terms(S["q"], S["qd"])["C"].shape == (6, m.n, m.n)


@pytest.mark.parametrize("robot", SHIPPED + QUICK_TEST_ARMS)
def test_direct_batched_and_casadi_agree(robot, test_arms):
    _check_arm(_model(robot, test_arms))


@pytest.mark.slow
@pytest.mark.parametrize("robot", SLOW_TEST_ARMS)
def test_direct_batched_and_casadi_agree_dense(robot, test_arms):
    _check_arm(_model(robot, test_arms))


def test_direct_path_is_used():
    m = load_model("puma560")
    assert m.backend == "compiled" and m.calls.direct
    assert extension() is not None  # the test machine has Python's headers
    assert m.calls._extension_caller("rnea") is not False


def test_broadcasting_shapes_and_out():
    m = load_model("puma560")
    S = _states(6, 5)
    q = S["q"][0]
    # one q against five qd, qdd: q is broadcast
    r = m.rnea(q, S["qd"], S["qdd"])
    assert r.shape == (5, 6)
    assert np.array_equal(r[2], m.rnea(q, S["qd"][2], S["qdd"][2]))
    # leading dimensions are kept; (1, n) is a batch of one
    Q = S["q"][:4].reshape(2, 2, 6)
    assert m.B(Q).shape == (2, 2, 6, 6) and m.J(Q).shape == (2, 2, 3, 6)
    assert np.array_equal(m.B(Q)[1, 0], m.B(Q[1, 0]))
    assert m.fk(S["q"][:1]).shape == (1, 3)
    assert m.frames(S["q"]).shape == (5, 8, 3)
    assert m.rnea(np.empty((0, 6)), q, q).shape == (0, 6)
    # out=: filled and returned, single and batched
    out = np.empty((6, 6))
    assert m.B(q, out=out) is out and np.array_equal(out, m.B(q))
    outb = np.empty((5, 6))
    assert m.rnea(S["q"], S["qd"], S["qdd"], out=outb) is outb
    assert np.array_equal(outb, m.rnea(S["q"], S["qd"], S["qdd"]))
    # workers past the samples or the cap run one thread a sample at most
    assert np.array_equal(m.B(S["q"], workers=10**9), m.B(S["q"]))
    # lists and integer arrays take the general path, same numbers
    assert np.array_equal(m.g(list(q)), m.g(q))
    assert np.array_equal(m.g(np.zeros(6, dtype=int)), m.g(np.zeros(6)))
    # a column (n, 1), as CasADi gives it, is one sample
    assert np.array_equal(m.g(q.reshape(6, 1)), m.g(q))
    assert np.array_equal(m.B(np.asfortranarray(S["q"])), m.B(S["q"]))


@pytest.mark.parametrize("call, match", [
    (lambda m: m.B(np.zeros(5)), r"puma560\.B: q must have 6 entries, or shape \(\.\.\., 6\) "
                                 r"for a batch; got shape \(5,\)"),
    (lambda m: m.rnea(np.zeros((4, 6)), np.zeros((3, 6)), np.zeros(6)),
     r"puma560\.rnea: the batch shapes do not broadcast: q \(4, 6\), qd \(3, 6\)"),
    (lambda m: m.rnea(np.zeros(6), np.full(6, np.nan), np.zeros(6)),
     r"puma560\.rnea: qd has a non-finite entry$"),
    (lambda m: m.nle(np.zeros((3, 6)), np.array([[0.0] * 6, [0.0] * 5 + [np.inf], [0.0] * 6])),
     r"puma560\.nle: qd has a non-finite entry at sample 1"),
    (lambda m: m.B(np.zeros(6), out=np.empty((6, 5))), r"puma560\.B: out must be"),
    (lambda m: m.B(np.zeros(6), workers=0), r"workers must be a whole number"),
    (lambda m: m.g(["a"] * 6), r"puma560\.g: q holds text \(<U1\), not real numbers"),
    (lambda m: m.g(["1.5"] * 6), r"puma560\.g: q holds text"),  # numpy would parse it
    (lambda m: m.g(np.zeros(6) + 1e-3j), r"puma560\.g: q holds complex numbers"),
    (lambda m: m.g(np.zeros(6, dtype=complex)), r"puma560\.g: q holds complex numbers"),
    (lambda m: m.g(np.zeros(6, dtype="datetime64[s]")), r"puma560\.g: q holds dates"),
    (lambda m: m.g(np.zeros(6, dtype="timedelta64[ns]")), r"puma560\.g: q holds durations"),
    (lambda m: m.g(np.zeros(6, dtype=bool)), r"puma560\.g: q holds booleans"),
    (lambda m: m.g([0.1, 0.2, None, 0, 0, 0]), r"puma560\.g: q is not an array of real"),
    (lambda m: m.B(np.zeros(6), workers=1.0), r"workers must be a whole number"),
    (lambda m: m.B(np.zeros(6), workers=True), r"workers must be a whole number"),
])
def test_refusals_name_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call(load_model("puma560"))


def test_serialized_and_ctypes_paths_give_the_same_numbers():
    """Without a library (serialized functions) and without the extension (ctypes), the
    same numbers as the direct calls."""
    m = load_model("ur5")
    S = _states(6, 4)
    ser = load_model("ur5", backend="serialized")
    assert not ser.calls.direct
    bare = ModelCalls(m.name, m.functions, m.evaluators, m.calls.dll, m.calls.symbols,
                      m.calls.transposed)
    bare._ext = {k: False for k in METHODS}
    for name, names in METHODS.items():
        args = [S[k] for k in names.split()]
        want = getattr(m, name)(*args)
        np.testing.assert_allclose(getattr(ser, name)(*args), want, rtol=1e-13, atol=1e-13)
        assert np.array_equal(bare.call1(name, [a[1] for a in args]), want[1]), name
        assert np.array_equal(bare.call1(name, args), want), name
    with pytest.raises(ValueError, match=r"ur5\.fd: tau has a non-finite entry"):
        ser.fd(S["q"][0], S["qd"][0], np.full(6, np.nan))
    with pytest.raises(ValueError, match=r"ur5\.fd: tau has a non-finite entry"):
        bare.call1("fd", [S["q"][0], S["qd"][0], np.full(6, np.nan)])


def test_four_threads_get_the_serial_results():
    m = load_model("panda")
    S = _states(7, 300, seed=5)
    serial = [m.rnea(S["q"][i], S["qd"][i], S["qdd"][i]) for i in range(300)]
    serial_B = m.B(S["q"])
    got: dict[int, tuple] = {}
    start = threading.Barrier(4)

    def work(k):
        start.wait()
        singles = [m.rnea(S["q"][i], S["qd"][i], S["qdd"][i]) for i in range(300)]
        got[k] = (singles, m.B(S["q"]), m.calls.call1("rnea", [S["q"], S["qd"], S["qdd"]]))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for singles, B, batch in got.values():
        assert all(np.array_equal(a, b) for a, b in zip(singles, serial, strict=True))
        assert np.array_equal(B, serial_B) and np.array_equal(batch, np.array(serial))


def test_fast_api_takes_any_integer_type_for_workers():
    m = load_model("puma560")
    Q = np.random.default_rng(1).uniform(-1, 1, (50, 6))
    for w in (np.int64(2), np.int32(3), np.uint8(2)):
        assert np.array_equal(m.B(Q, workers=w), m.B(Q))


def test_out_overlapping_an_input_is_computed_as_numpy_would():
    """``out`` sharing memory with an input (issue 27: off by 1e33): the input is read
    before anything is written, as numpy's ufuncs copy on overlap."""
    m = load_model("puma560")
    rng = np.random.default_rng(2)
    X = rng.uniform(-1, 1, (101, 6))
    Q, QD = rng.uniform(-1, 1, (100, 6)), rng.uniform(-1, 1, (100, 6))
    want = m.rnea(Q, QD, X[:-1].copy())
    m.rnea(Q, QD, X[:-1], out=X[1:])
    np.testing.assert_array_equal(X[1:], want)
    A = rng.uniform(-1, 1, (40, 6))
    want = m.g(A.copy())
    m.g(A, out=A)  # in place
    np.testing.assert_array_equal(A, want)


def test_out_is_untouched_when_a_later_sample_is_refused():
    """A non-finite input at sample 37 of 50: every sample is checked before ``out`` is
    written, on the compiled and on the serialized path."""
    for backend in ("compiled", "serialized"):
        m = load_model("puma560", backend=backend)
        Q = np.random.default_rng(3).uniform(-1, 1, (50, 6))
        Q[37, 2] = np.nan
        out = np.full((50, 6, 6), 7.0)
        with pytest.raises(ValueError, match=r"q has a non-finite entry at sample 37"):
            m.B(Q, out=out, workers=2)
        assert np.all(out == 7.0), backend


def test_broadcast_inputs_are_never_copied_to_full_size(monkeypatch):
    """A stride-0 view of one row (np.broadcast_to) is passed as it is (issue 27: a
    (1e8, 6) view was copied to 4.5 GB before anything was checked), and a batch that
    could not fit in memory is refused before anything is allocated."""
    import forcectrl.model.calls as fc

    m = load_model("puma560")
    q = np.random.default_rng(4).uniform(-1, 1, 6)
    big = np.broadcast_to(q, (1000, 6))
    copies = []
    real = np.ascontiguousarray
    monkeypatch.setattr(fc.np, "ascontiguousarray", lambda *a, **k: copies.append(1) or
                        real(*a, **k))
    out = m.g(big)
    assert copies == [] and np.array_equal(out, np.broadcast_to(m.g(q), (1000, 6)))
    with pytest.raises(ValueError, match=r"puma560\.B: a batch of shape \(10000000000000,\) "
                                         r"needs .* GiB .* more than this machine's"):
        m.B(np.broadcast_to(q, (10**13, 6)))
    # strided and reversed views take no copy either
    Q = np.random.default_rng(5).uniform(-1, 1, (20, 12))
    np.testing.assert_array_equal(m.g(Q[::-2, 3:9]), m.g(Q[::-2, 3:9].copy()))


# ------------------------------------------------------------ lanes kernels (issue 30)

def test_lanes_kernels_give_the_single_calls_bit_for_bit():
    """Every function the Puma's batches run through a lanes kernel (four samples per
    vector): batches of 1 to 9 samples (a short last block), strided and broadcast inputs,
    and 20,000 states, each sample equal bit for bit to its single call, and to CasADi's
    own evaluation to 1e-14 relative."""
    m = load_model("puma560")
    lanes = {name for name in m.functions
             if (c := m.calls.caller(name)) is not None and c._lanes is not None}
    assert {"rnea", "nle", "C", "J", "fk", "terms", "regressor"} <= lanes
    S = _states(m.n, 20_000, seed=7)
    S["q"][:40] *= 1e3  # far from the first turn: sin and cos still the libm's
    for name, names in METHODS.items():
        args = [S[k] for k in names.split()]
        method = getattr(m, name)
        full = method(*args)
        for count in (1, 2, 3, 4, 5, 7, 9):
            part = method(*(a[:count] for a in args))
            assert np.array_equal(part, full[:count]), (name, count)
        for s in range(0, 20_000, 2_003):
            assert np.array_equal(full[s], method(*(a[s] for a in args))), (name, s)
        strided = method(*(a[::-3] for a in args))
        assert np.array_equal(strided, full[::-3]), name
        ref = _casadi(m, name, *(a[11] for a in args))
        assert np.abs(full[11] - ref).max() <= 1e-14 * max(1.0, np.abs(ref).max()), name
    one = m.rnea(S["q"][5], np.broadcast_to(S["qd"][5], (9, m.n)), S["qdd"][:9])
    assert np.array_equal(one[3], m.rnea(S["q"][5], S["qd"][5], S["qdd"][3]))


def test_sin_and_cos_of_one_variable_share_a_sincos_only_while_it_holds():
    """A sin and a cos of the same variable become one sincos at the first; a variable
    assigned between them (CasADi reuses its temporaries) keeps two calls."""
    from forcectrl.model.lanes import _sincos_pairs

    lines = ["  a1=sin(a0);", "  a2=(a1*a1);", "  a3=cos(a0);",   # paired
             "  a4=sin(a5);", "  a5=(a2+a3);", "  a6=cos(a5);",   # a5 changed between
             "  a7=cos(a8);", "  a8=sin(a8);"]                    # cos first, overwritten
    out = _sincos_pairs(lines)
    assert set(out) == {0, 2, 6, 7}
    assert "fc_l_sincos(a0, &fc_t0s, &fc_t0c); a1=fc_t0s;" in out[0]
    assert out[2] == "  a3=fc_t0c;" and out[7] == "  a8=fc_t6s;"


def test_auto_workers_are_bounded_and_change_nothing(monkeypatch):
    """``workers="auto"`` (the default) takes one thread per 8192 samples at most and no
    more than the free cores; its results are the serial ones bit for bit."""
    import forcectrl.model.calls as fc

    monkeypatch.setattr(fc.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    cores = len(fc.os.sched_getaffinity(0))
    assert fc.auto_workers(100) == 1 and fc.auto_workers(8191) == 1
    assert fc.auto_workers(10**9) == min(cores, fc.MAX_WORKERS)
    monkeypatch.setattr(fc.os, "getloadavg", lambda: (50.0, 0.0, 0.0))
    assert fc.auto_workers(10**9) == 1  # a busy machine: no thread added
    m = load_model("puma560")
    S = _states(m.n, 3 * fc.AUTO_SAMPLES + 5)
    monkeypatch.setattr(fc.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert np.array_equal(m.rnea(S["q"], S["qd"], S["qdd"]),
                          m.rnea(S["q"], S["qd"], S["qdd"], workers=1))
    with pytest.raises(ValueError, match="'auto'"):
        m.B(S["q"], workers="all")
