"""Vector libm calls in a generated body (forcectrl.model.vcalls, issue 39): the rewritten
body computes the same function as CasADi's, built on glibc's vector libm or without it;
a body it does not know stays CasADi's."""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np
import pytest

from forcectrl.closedloop.runs import _NATIVE, _RUN_CFLAGS, _SCALAR_CFLAGS
from forcectrl.model.cache import compile_shared
from forcectrl.model.vcalls import vector_calls

pytestmark = pytest.mark.needs_cc

N_IN, N_OUT = 7, 5


def _graph(seed: int) -> ca.Function:
    """A random SX graph of arithmetic, CasADi's helpers (fmax, fmin, sq) and sin, cos and
    tanh on several levels (the calls of a level independent, later ones on earlier
    results), outputs on every level."""
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", N_IN)
    pool = [x[i] for i in range(N_IN)]
    for _ in range(120):
        a, b = (pool[i] for i in rng.integers(0, len(pool), 2))
        kind = rng.integers(0, 9)
        new = (ca.sin(a + b), ca.cos(a * 0.5), ca.tanh(a - b), a * b, a + 0.3 * b,
               a / (1.5 + b * b), ca.fmax(a, b), ca.fmin(a, 0.5 * b), a ** 2)[kind]
        pool.append(new)
    outs = [pool[i] for i in rng.integers(N_IN, len(pool), N_OUT)]
    return ca.Function("g", [x], [ca.vertcat(*outs)], {"cse": True})


def _build(fn: ca.Function, flags, work, rewrite: bool = True) -> ctypes.CDLL:
    cg = ca.CodeGenerator("g.c", {"casadi_int": "long long int"})
    cg.add(fn)
    text = cg.dump()
    src = work / "g.c"
    src.write_text(vector_calls(text) if rewrite else text, encoding="utf-8")
    return ctypes.CDLL(str(compile_shared(src, work / "g.so", flags)))


def _call(lib: ctypes.CDLL, x: np.ndarray) -> np.ndarray:
    dp = ctypes.POINTER(ctypes.c_double)
    x = np.ascontiguousarray(x, dtype=float)
    y = np.zeros(N_OUT)
    arg = (dp * 4)(x.ctypes.data_as(dp))
    res = (dp * 4)(y.ctypes.data_as(dp))
    iw = (ctypes.c_longlong * 16)()
    w = np.zeros(64)
    assert lib.g(arg, res, iw, w.ctypes.data_as(dp), 0) == 0
    return y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_rewritten_body_computes_casadis_function(tmp_path, seed):
    """At random inputs, the vector-call build equals CasADi's own evaluation to a few ulp
    of the values (libmvec is within 4 ulp of the libm), and the build without the vector
    libm compiles CasADi's body: the same numbers as the unrewritten source, bit for bit,
    with CasADi's helpers inlined (-fno-semantic-interposition) or called."""
    fn = _graph(seed)
    for sub in "vsoc":
        (tmp_path / sub).mkdir()
    vec = _build(fn, _RUN_CFLAGS, tmp_path / "v")
    scalar = _build(fn, _SCALAR_CFLAGS, tmp_path / "s")
    plain = _build(fn, _SCALAR_CFLAGS, tmp_path / "o", rewrite=False)
    called = _build(fn, [_NATIVE], tmp_path / "c", rewrite=False)
    assert scalar.fc_vcalls_libmvec() == 0
    assert (tmp_path / "v" / "g.c").read_text().count("y=_ZGVdN4v_") >= 5  # calls batched
    rng = np.random.default_rng(100 + seed)
    for _ in range(20):
        x = rng.uniform(-3, 3, N_IN)
        want = np.asarray(fn(x)).ravel()
        got = _call(vec, x)
        assert np.allclose(got, want, rtol=1e-12, atol=1e-13), (got - want)
        assert np.array_equal(_call(scalar, x), _call(plain, x))
        assert np.array_equal(_call(plain, x), _call(called, x))


def test_the_vector_build_calls_libmvec_where_it_links(tmp_path):
    """On glibc x86-64 with AVX2 (this project's CI machine) the run's first flags link the
    vector libm and the rewritten body is the one compiled."""
    import platform

    if platform.machine() != "x86_64" or platform.libc_ver()[0] != "glibc":
        pytest.skip("libmvec's AVX2 variants are glibc x86-64 only")
    cpu = open("/proc/cpuinfo", encoding="utf-8").read()
    if " avx2" not in cpu:
        pytest.skip("this CPU has no AVX2")
    lib = _build(_graph(0), _RUN_CFLAGS, tmp_path)
    assert lib.fc_vcalls_libmvec() == 1


def test_a_body_it_does_not_know_stays_casadis():
    """A body with a statement other than a scalar assignment or an output (here a work
    array) is not rewritten; its calls stay the libm's."""
    sig = "const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem"
    body = (f"static int casadi_f0({sig}) {{\n  casadi_real a0;\n"
            "  a0=arg[0]? arg[0][0] : 0;\n  w[0]=sin(a0);\n  a0=sin(a0);\n"
            "  if (res[0]!=0) res[0][0]=a0;\n  return 0;\n}\n")
    out = vector_calls(body)
    assert "#if FC_VCALLS" not in out and out.endswith(body)
    assert "fc_vcalls_libmvec" in out


def test_the_inline_fmax_and_fmin_give_the_libms_bits(tmp_path):
    """fmax and fmin inline (model/csrc/fc_minmax.c, before every run's C) return what
    the libm's return, bit for bit, on signed zeros, infinities, NaN, subnormals and random
    numbers: a run's numbers do not change (its ``(fmax)`` is the libm's function)."""
    import platform

    from forcectrl.model.vcalls import inline_minmax

    if platform.libc_ver()[0] != "glibc":  # another libm may give either zero for fmax(0, -0)
        pytest.skip("the inline fmax and fmin follow glibc's")
    src = tmp_path / "mm.c"
    src.write_text(inline_minmax(
        "#include <string.h>\n"
        "static int same(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }\n"
        "int check(const double* x, int n) {\n  int bad = 0;\n"
        "  for (int i = 0; i < n; ++i) for (int j = 0; j < n; ++j)\n"
        "    bad += !same(fmax(x[i], x[j]), (fmax)(x[i], x[j]))"
        " + !same(fmin(x[i], x[j]), (fmin)(x[i], x[j]));\n  return bad;\n}\n"))
    lib = ctypes.CDLL(str(compile_shared(src, tmp_path / "mm.so", _RUN_CFLAGS)))
    rng = np.random.default_rng(7)
    xs = np.concatenate([[0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324],
                         rng.normal(size=40), rng.normal(size=10) * 1e300])
    xs = np.ascontiguousarray(xs)
    dp = ctypes.POINTER(ctypes.c_double)
    assert lib.check(xs.ctypes.data_as(dp), len(xs)) == 0
