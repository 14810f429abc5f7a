"""The package's rooms (issue 31): imports run one way between forcectrl's subpackages and
top modules, read from the sources (AST), with no cycle; the flat layout's module paths
still work, with a DeprecationWarning, as the same module objects; no Python module holds
C source."""

from __future__ import annotations

import ast
import importlib
import re
import shutil
import warnings
from pathlib import Path

import pytest

import forcectrl

PKG = Path(forcectrl.__file__).resolve().parent

#: each room and the rank it sits at: a module may import its own room and rooms of a lower
#: rank only (two rooms of one rank never import each other)
RANKS = {"_moved": 1, "_version": 0, "io": 0, "symbolic": 0, "model": 1, "closedloop": 2,
         "identification": 2, "analysis": 3, "plots": 4, "simulate": 5, "sweeps": 6,
         "scene": 6, "export": 6, "explore": 7, "api": 8, "cli": 9}
"""``explore`` sits above ``sweeps`` and ``scene``, whose sweeps and arm it draws. ``api``
is ``forcectrl/__init__.py``, the public API (``_moved`` the old paths' finder it
installs, above ``io`` whose :data:`~forcectrl.io.errors.REMOVED_IN` it names; ``_version``
its version); only the command line sits above it."""


def _room(module: str) -> str:
    """``forcectrl.closedloop.plant`` -> ``closedloop``; ``forcectrl.simulate`` ->
    ``simulate``; ``forcectrl`` (and a name it gives, ``forcectrl.__version__``) -> ``api``."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] not in RANKS or parts[1] == "api":
        return "api"
    return parts[1]


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> list[Path]:
    return [p for p in PKG.rglob("*.py") if "generated" not in p.relative_to(PKG).parts]


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The forcectrl modules a source imports (at any depth: a function's own imports too);
    ``from forcectrl.cli import identify`` is the module ``forcectrl.cli.identify``."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("forcectrl")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("forcectrl"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                found.add(sub if sub in modules else node.module)
    return found


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p) for p in _sources()}
    return {_module_name(p): _imports(p, modules) for p in _sources()}


def test_every_module_sits_in_a_room():
    """Every module but the API's own file is in one of :data:`RANKS`' rooms."""
    strays = {m for m in _graph() if m != "forcectrl" and m.split(".")[1] not in RANKS}
    assert not strays, strays


def test_imports_run_down_between_rooms():
    """A module imports from its own room or a lower one; nothing imports the API on top."""
    upward = []
    for module, deps in _graph().items():
        here = _room(module)
        for dep in deps:
            there = _room(dep)
            if there != here and RANKS[there] >= RANKS[here]:
                upward.append(f"{module} -> {dep} ({here} {RANKS[here]}, {there} "
                              f"{RANKS[there]})")
    assert not upward, "\n".join(sorted(upward))


def test_no_import_cycle_between_modules():
    """Depth-first search over the module graph: no module reaches itself again."""
    graph = {m: {d for d in deps if d in _graph_names()} for m, deps in _graph().items()}
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if d == m:
                continue
            if state.get(d) == 1:
                cycle = [*path[path.index(d):], d] if d in path else [m, d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d, [*path, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def _graph_names() -> set[str]:
    return set(_graph())


MODELGEN = PKG.parents[1] / "modelgen"


def _modelgen_graph() -> dict[str, set[str]]:
    """modelgen's modules and the modules (its own and forcectrl's) each imports."""
    names = {f"modelgen.{p.stem}" for p in MODELGEN.glob("*.py") if p.stem != "__init__"}
    graph = {}
    for p in MODELGEN.glob("*.py"):
        found = set()
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names
                          if a.name.startswith(("modelgen", "forcectrl"))}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                    ("modelgen", "forcectrl")):
                found |= {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in names
                          else node.module for a in node.names}
        graph["modelgen" if p.stem == "__init__" else f"modelgen.{p.stem}"] = found
    return graph


def test_modelgen_imports_only_the_runtimes_ground_floor():
    """The generator sits below the runtime: of forcectrl it imports ``io`` and
    ``symbolic`` only (the runtime imports modelgen only to regenerate on request)."""
    bad = sorted(f"{m} imports {d}" for m, deps in _modelgen_graph().items() for d in deps
                 if d.startswith("forcectrl") and _room(d) not in ("io", "symbolic"))
    assert not bad, bad
    assert any(d.startswith("forcectrl.io") for deps in _modelgen_graph().values()
               for d in deps)  # the check sees the imports there are


def test_no_import_cycle_within_modelgen():
    graph = {m: {d for d in deps if d.startswith("modelgen.") and d != m}
             for m, deps in _modelgen_graph().items()}
    done: set[str] = set()

    def visit(m: str, path: list[str]) -> None:
        for d in sorted(graph.get(m, ())):
            assert d not in path, "import cycle: " + " -> ".join([*path, d])
            if d not in done:
                visit(d, [*path, d])
        done.add(m)

    for m in sorted(graph):
        visit(m, [m])
    assert len(graph) > 10


def test_modules_and_functions_a_reader_can_hold_in_mind():
    """No module of forcectrl or modelgen over 700 lines; no function over 80 lines
    without a comment in its body saying why ("longer than 80 lines ...")."""
    long_modules, long_functions = [], []
    for path in [*_sources(), *MODELGEN.glob("*.py")]:
        text = path.read_text(encoding="utf-8")
        if len(text.splitlines()) > 700:
            long_modules.append(f"{path.name}: {len(text.splitlines())}")
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and (
                    node.end_lineno - node.lineno + 1 > 80):
                body = "\n".join(lines[node.lineno - 1:node.end_lineno])
                if "# longer than 80 lines" not in body:
                    long_functions.append(f"{path.name}:{node.lineno} {node.name}")
    assert not long_modules, long_modules
    assert not long_functions, long_functions


def test_the_flat_layouts_paths_still_work_with_a_warning():
    """``forcectrl.scenario`` is ``forcectrl.closedloop.scenario``, the same object, with a
    DeprecationWarning naming the new path; the packages that took an old module's name
    keep its public names."""
    from forcectrl._moved import MOVED

    for old, new in MOVED.items():
        importlib.import_module(new)
        import sys
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=re.escape(f"{old} moved to {new}")):
            module = importlib.import_module(old)
        assert module is importlib.import_module(new), old
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from forcectrl.cli import main
        from forcectrl.closedloop import closed_loop_step
        from forcectrl.model import load_model, reusing_models
    from forcectrl.cli.commands import main as cli_main
    from forcectrl.closedloop.sample import closed_loop_step as step
    from forcectrl.model.loader import load_model as loader
    from forcectrl.model.loader import reusing_models as reusing

    assert (closed_loop_step, main, load_model, reusing_models) == (step, cli_main, loader,
                                                                    reusing)


def test_no_python_module_holds_c_source():
    """C lives in .c and .h files (model/csrc, embedded): no string literal of a module
    is a C source of more than 10 lines."""
    c_line = re.compile(r"^\s*(#include|#define|.*[;{}]\s*$)")
    offenders = []
    for path in _sources():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                lines = [x for x in node.value.splitlines() if c_line.match(x)]
                if len(lines) > 10:
                    offenders.append(f"{path.relative_to(PKG)}:{node.lineno}")
    assert not offenders, offenders


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_the_c_sources_build_with_every_warning_as_an_error(tmp_path):
    """The extension (model/csrc/fc_ext.c), the batch helper with the Puma's lanes
    kernels (model/csrc/fc_lanes.c and fc_batch.c, as the model library appends them) and
    a lanes run's loop (fc_lanes_run.c, with and without the vector libm) and a single
    run's preamble of vector calls (fc_vcalls.c, with and without it) compile as C99
    with -Wall -Wextra -Werror."""
    import json
    import subprocess
    import sysconfig

    import numpy as np

    from forcectrl.model.calls import HELPER_C
    from forcectrl.model.lanes import LANES_C, lanes_kernel

    csrc = PKG / "model" / "csrc"
    flags = ["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-c", "-o",
             str(tmp_path / "out.o")]
    ext = subprocess.run([*flags, f"-I{sysconfig.get_paths()['include']}",
                          f"-I{np.get_include()}", str(csrc / "fc_ext.c")],
                         capture_output=True, text=True)
    assert ext.returncode == 0, ext.stderr
    folder = PKG.parents[1] / "generated" / "puma560"
    manifest = json.loads((folder / "manifest.json").read_text())
    text = (folder / manifest["c"]["source"]).read_text()
    kernels = [k for f in manifest["functions"].values()
               if (k := lanes_kernel(text, f["symbol"])) is not None]
    assert len(kernels) >= 10
    unit = tmp_path / "batch.c"
    unit.write_text("typedef double casadi_real;\ntypedef long long casadi_int;\n"
                    + HELPER_C + "\n".join(kernels))
    batch = subprocess.run([*flags, str(unit)], capture_output=True, text=True)
    assert batch.returncode == 0, batch.stderr
    # a sweep's lanes run: the helpers with the vector libm's declarations, a kernel and
    # the loop over the samples (model/csrc/fc_lanes_run.c)
    run = tmp_path / "lanes_run.c"
    run.write_text(LANES_C + "FC_LANES_KERNEL void step(const double* const* in, "
                   "double* const* out) {\n  fc_l_store(out[0], fc_l_sin(fc_l_load(in[0])));"
                   "\n  fc_l_store(out[1], fc_l_tanh(fc_l_load(in[1])));\n}\n"
                   "#define FC_NS 1\n#define FC_NP 1\n#define FC_NLOG 1\n"
                   "#define FC_LANES_STEP step\n" + (csrc / "fc_lanes_run.c").read_text())
    for extra in ([], ["-DFC_LIBMVEC", "-mavx2"]):
        built = subprocess.run([*flags, *extra, str(run)], capture_output=True, text=True)
        assert built.returncode == 0, (extra, built.stderr)
        # a single run's preamble (model/csrc/fc_vcalls.c): libmvec's declarations
        built = subprocess.run([*flags, *extra, str(csrc / "fc_vcalls.c")],
                               capture_output=True, text=True)
        assert built.returncode == 0, (extra, built.stderr)
