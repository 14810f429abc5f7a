"""What ``forcectrl identify`` writes: the identified robot spec that ``modelgen`` regenerates,
the report and the torque figure.

* A DH robot: ``identified.yaml``, the model's own spec (the copy in its generated folder)
  with every joint's ``mass``, ``com``, ``inertia`` (about the centre of mass),
  ``rotor_inertia``, ``viscous`` and ``coulomb`` replaced by the estimates, named
  ``<robot>_identified``, with the strict inertia check.
* A URDF robot: ``identified.urdf``, a copy of the model's URDF whose moving links'
  ``<inertial>`` hold the estimates (the links the front end lumped into them lose theirs,
  so that the chain is the same), and ``identified.yaml``, a URDF robot spec naming it with
  the rotor inertia and friction as per-joint overrides.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from forcectrl.identification.identify import Identification
from forcectrl.io.safeyaml import load_yaml
from forcectrl.model.loader import RobotModel

__all__ = ["identified_files", "identified_name", "joint_values", "motor_values", "plot_torques",
           "report", "report_markdown"]


def joint_values(theta: np.ndarray, i: int) -> dict:
    """Joint i's spec fields from standard parameters: mass, com, inertia about the com
    ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``, rotor inertia, viscous and Coulomb friction."""
    t = np.asarray(theta[13 * i:13 * (i + 1)], dtype=float)
    m = float(t[0])
    c = t[1:4] / m
    ixx, ixy, iyy, ixz, iyz, izz = t[4:10]
    Io = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    Ic = Io - m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return {"mass": m, "com": [float(x) for x in c],
            "inertia": [float(Ic[0, 0]), float(Ic[1, 1]), float(Ic[2, 2]), float(Ic[0, 1]),
                        float(Ic[0, 2]), float(Ic[1, 2])],
            "rotor_inertia": max(float(t[10]), 0.0), "viscous": max(float(t[11]), 0.0),
            "coulomb": max(float(t[12]), 0.0)}


def motor_values(theta: np.ndarray, n: int) -> dict | None:
    """A transmission's motor fields from standard parameters (the three per motor after
    the joints': :mod:`modelgen.transmission`), or None without motors."""
    t = np.asarray(theta, dtype=float)[13 * n:]
    if not t.size:
        return None
    m = t.reshape(-1, 3)
    return {k: [max(float(x), 0.0) for x in m[:, c]] for c, k in enumerate(
        ("motor_inertia", "motor_viscous", "motor_coulomb"))}


def _with_motors(doc: dict, theta: np.ndarray, n: int) -> dict:
    """The spec document with its transmission's motor fields identified."""
    motors = motor_values(theta, n)
    if motors is not None and isinstance(doc.get("transmission"), dict):
        doc["transmission"].update(motors)
    return doc


def _header(model: RobotModel, source: str, method: str) -> str:
    return (f"# {model.name}_identified: {model.name}'s spec with the dynamic parameters "
            f"identified by forcectrl identify\n# ({method}) from {Path(source).name}. "
            f"Regenerate: modelgen generate identified.yaml\n")


def _dump(doc: dict) -> bytes:
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100).encode()


def identified_files(model: RobotModel, theta: np.ndarray, source: str, method: str
                     ) -> dict[str, bytes]:
    """The identified spec's files by name (see the module docstring)."""
    man = model.manifest
    spec_copy = model.folder / man["spec"]["copy"]
    name = identified_name(model.name)
    values = [joint_values(theta, i) for i in range(model.n)]
    if man.get("urdf") is None and spec_copy.suffix == ".yaml":
        doc = load_yaml(spec_copy.read_bytes())
        doc["name"] = name
        doc["inertia_check"] = "strict"
        for j, v in zip(doc["joints"], values, strict=True):
            j.update(v)
        _with_motors(doc, theta, model.n)
        return {"identified.yaml": _header(model, source, method).encode() + _dump(doc)}
    return _urdf_files(model, values, name, source, method, theta)


#: the suffix of an identified robot's name
_SUFFIX = "_identified"
#: the longest robot name (a C symbol prefix and a folder name)
_MAX_NAME = 64


def identified_name(robot: str) -> str:
    """The identified robot's name: ``<robot>_identified``, the robot's part shortened (and
    kept without a trailing underscore) to fit 64 characters, never the robot's own name
    (regenerating it must not replace ``generated/<robot>``)."""
    keep = _MAX_NAME - len(_SUFFIX)
    head = robot[:keep].rstrip("_")
    name = head + _SUFFIX
    while name == robot:  # the robot is itself an identified one of the longest name
        head = head[:-1].rstrip("_")
        name = head + _SUFFIX
    return name


def _urdf_options(chain: dict) -> dict:
    """The chain options of a model generated from a URDF file (base, tip, tool, tool_rpy,
    inertia check), as a URDF robot spec writes them: recorded in the manifest's chain, or,
    for a folder written before they were, read back from its command-line options."""
    out = {"base": chain.get("base"), "tip": chain.get("tip")}
    opts = [str(o) for o in chain.get("options", [])]
    for flag, key in (("--tool", "tool"), ("--tool-rpy", "tool_rpy")):
        if isinstance(chain.get(key), list):
            out[key] = [float(x) for x in chain[key]]
        elif flag in opts:
            k = opts.index(flag)
            out[key] = [float(x) for x in opts[k + 1:k + 4]]
    return out


def _urdf_files(model: RobotModel, values: list[dict], name: str, source: str, method: str,
                theta: np.ndarray) -> dict[str, bytes]:
    from lxml import etree

    man = model.manifest
    chain = man["chain"]
    urdf_copy = model.folder / (man["urdf"]["copy"] if man.get("urdf") else man["spec"]["copy"])
    root = etree.fromstring(urdf_copy.read_bytes(),
                            etree.XMLParser(resolve_entities=False, no_network=True))
    links = {el.get("name"): el for el in root.iter("link")}
    for body, v in zip(chain["bodies"], values, strict=True):
        for lumped in body["lumped"]:
            for old in links[lumped].findall("inertial"):
                links[lumped].remove(old)
        el = links[body["link"]]
        for old in el.findall("inertial"):
            el.remove(old)
        inertial = etree.SubElement(el, "inertial")
        etree.SubElement(inertial, "origin", xyz=" ".join(repr(x) for x in v["com"]),
                         rpy="0 0 0")
        etree.SubElement(inertial, "mass", value=repr(v["mass"]))
        ixx, iyy, izz, ixy, ixz, iyz = v["inertia"]
        etree.SubElement(inertial, "inertia", ixx=repr(ixx), ixy=repr(ixy), ixz=repr(ixz),
                         iyy=repr(iyy), iyz=repr(iyz), izz=repr(izz))
    urdf = etree.tostring(root, xml_declaration=True, encoding="utf-8")
    spec_copy = model.folder / man["spec"]["copy"]
    doc = (load_yaml(spec_copy.read_bytes()) if spec_copy.suffix == ".yaml"
           else {**_urdf_options(chain), "gravity": [float(g) for g in model.gravity]})
    doc["name"] = name
    doc["urdf"] = "identified.urdf"
    doc["inertia_check"] = "strict"
    doc["joints"] = {j["name"]: {k: v[k] for k in ("rotor_inertia", "viscous", "coulomb")}
                     for j, v in zip(chain["joints"], values, strict=True)}
    for j, vc in zip(chain["joints"], model.parameters.coulomb_velocity, strict=True):
        doc["joints"][j["name"]]["coulomb_velocity"] = float(vc)
    _with_motors(doc, theta, model.n)
    return {"identified.urdf": urdf,
            "identified.yaml": _header(model, source, method).encode() + _dump(doc)}


def report(model: RobotModel, res: Identification, source: str | list[str]) -> dict:
    """report.json's content."""
    base = model.base_parameters
    logs = [str(x) for x in source] if isinstance(source, list | tuple) else [str(source)]
    out = {
        "robot": model.name, "log": ", ".join(logs), "logs": logs, "method": res.method,
        "samples": res.samples, "cutoff_hz": res.cutoff, "cutoff_source": res.cutoff_source,
        "clocks": res.clocks, "condition_number": res.condition,
        "relative_error": res.relative_error,
        "residual_rms": dict(zip(model.joint_names, res.residual_rms.tolist(), strict=True)),
        "ols_realisable": res.ols_realisable, "cpu_seconds": res.seconds,
        "torque_scale": res.torque_scale, "warnings": list(res.warnings),
        "no_effect": list(base.no_effect),
        "weak": list(res.weak),
        "base_parameters": [
            {"name": nm, "expression": ex, "estimate": float(b), "std": float(s),
             "prior": float(p)}
            for nm, ex, b, s, p in zip(base.names, base.expressions, res.beta, res.std,
                                       base.values, strict=True)],
    }
    if res.theta is not None:
        out["standard_parameters"] = dict(zip(model.parameters.names, res.theta.tolist(),
                                              strict=True))
        out["pseudo_inertia_min_eigenvalues"] = res.min_eigenvalues
        out["solver_status"] = res.solver_status
    out["sensor"] = {
        "offsets": (dict(zip(model.joint_names, res.offsets.tolist(), strict=True))
                    if res.offsets is not None else None),
        "offsets_std": (dict(zip(model.joint_names, res.offsets_std.tolist(), strict=True))
                        if res.offsets_std is not None else None),
        "estimated": list(res.offset_joints),
        "delay": res.delay, "delay_scan": res.delay_scan}
    out["residual_relative"] = dict(zip(model.joint_names, (res.residual_rms / np.maximum(
        np.sqrt(np.mean(res.data["tau"] ** 2, axis=0)), 1e-300)).tolist(), strict=True)) \
        if res.data.get("tau") is not None else None
    if res.data.get("validation") is not None:
        out["validation"] = res.data["validation"]
    return out


def report_markdown(rep: dict) -> str:
    """report.md: the same as a readable page."""
    cut = rep["cutoff_hz"]
    band = f"{cut:.4g} Hz ({rep.get('cutoff_source', '')})" if cut else "none"
    logs = ", ".join(f"`{x}`" for x in rep.get("logs", [rep["log"]]))
    lines = [f"# Identification of {rep['robot']}", "",
             f"- logs: {logs}, {rep['samples']} samples used, low-pass {band}",
             f"- method: {rep['method']}",
             f"- condition number of the stacked base regressor: {rep['condition_number']:.4g}",
             f"- relative torque residual: {rep['relative_error']:.4g}",
             f"- OLS estimate physically realisable: {rep['ols_realisable']}",
             f"- torque scale (measured over predicted by the prior): "
             f"{rep['torque_scale']:.4g}"]
    for c in rep.get("clocks", []):
        st = c["step"]
        lines.append(f"- clock of `{c['log']}`: {c['samples_read']} samples read, "
                     f"{c['repeats_dropped']} repeats dropped, steps {st['min']:.3g} ... "
                     f"{st['max']:.3g} s (median {st['median']:.3g}), {st['gaps']} gaps over "
                     f"1.5 steps" + (f", resampled onto the median step by a "
                                     f"{c['interpolation']}" if c["resampled"] else ""))
    sens = rep.get("sensor") or {}
    if sens.get("offsets") is not None:
        kept = set(sens.get("estimated", sens["offsets"]))
        lines.append("- sensor offsets: " + ", ".join(
            f"{j} {o:.4g} +- {sens['offsets_std'][j]:.2g}" if j in kept else f"{j} 0 (noise)"
            for j, o in sens["offsets"].items()))
    if sens.get("delay_scan") or sens.get("delay"):
        lines.append(f"- delay (states behind torques): {sens.get('delay', 0):.4g} s"
                     + (" (auto: least residual of the scan in report.json)"
                        if sens.get("delay_scan") else ""))
    lines += [f"- **warning**: {w}" for w in rep.get("warnings", [])]
    if "validation" in rep:
        v = rep["validation"]
        lines.append(f"- validation on {', '.join(f'`{x}`' for x in v['logs'])}: relative "
                     f"torque error {v['relative_error']:.4g}, the nominal model "
                     f"{v['nominal_relative_error']:.4g}")
        for k, e in (v.get("methods") or {}).items():
            lines.append(f"  - {k}: {e:.4g}" + (" (recommended)" if rep.get("recommended") == k
                                                else ""))
    if rep.get("no_effect"):
        lines.append(f"- standard parameters that move no torque (not identified; the "
                     f"LMI keeps them near the prior): {', '.join(rep['no_effect'])}")
    if rep.get("weak"):
        lines.append(f"- base parameters in directions the torques barely see (taken from the "
                     f"prior; the condition number is the rest's): {', '.join(rep['weak'])}")
    rel = rep.get("residual_relative") or {}
    val = (rep.get("validation") or {}).get("per_joint", {})
    lines += ["", "| joint | residual RMS | relative | validation RMS | relative |",
              "|---|---|---|---|---|"]
    lines += [f"| {j} | {r:.4g} | {rel.get(j, float('nan')):.3g} | "
              + (f"{val[j]['rms']:.4g} | {val[j]['relative']:.3g} |" if j in val else "- | - |")
              for j, r in rep["residual_rms"].items()]
    lines += ["", "| base parameter | estimate | std | prior | = |", "|---|---|---|---|---|"]
    lines += [f"| {b['name']} | {b['estimate']:.6g} | {b['std']:.3g} | {b['prior']:.6g} | "
              f"{b['expression']} |" for b in rep["base_parameters"]]
    return "\n".join(lines) + "\n"


def plot_torques(model: RobotModel, res: Identification, path: Path) -> None:
    """Measured against predicted torque per joint, with the residual (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, tau, pred = res.data["t"], res.data["tau"], res.data["predicted"]
    n = model.n
    fig, axes = plt.subplots(n, 2, figsize=(10, 1.6 * n + 1), sharex=True, squeeze=False)
    for i, name in enumerate(model.joint_names):
        axes[i, 0].plot(t, tau[:, i], lw=1, label="measured")
        axes[i, 0].plot(t, pred[:, i], lw=1, ls="--", label="predicted")
        axes[i, 0].set_ylabel(name, fontsize=8)
        axes[i, 1].plot(t, tau[:, i] - pred[:, i], lw=0.8, color="C3")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title("joint torque (N m or N)")
    axes[0, 1].set_title("residual")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    fig.suptitle(f"{model.name}: {res.method}, relative error {res.relative_error:.3g}, "
                 f"cond {res.condition:.3g}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(rep: dict, folder: Path) -> None:
    """report.json and report.md into ``folder``."""
    (folder / "report.json").write_text(json.dumps(rep, indent=2) + "\n")
    (folder / "report.md").write_text(report_markdown(rep))
