"""A function to generate, declared before any is emitted (acados' style): its inputs and
outputs as symbolic expressions. :mod:`modelgen.emit` declares the model's terms and
:mod:`modelgen.controller` the controller steps; :mod:`modelgen.emit` emits them all."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["FunctionDecl"]


@dataclass(frozen=True)
class FunctionDecl:
    """One function to generate: its inputs and outputs as (name, expression) pairs."""

    name: str
    """Short name (``B``); the C symbol is ``<robot>_<name>``."""
    inputs: tuple[tuple[str, ca.SX], ...]
    """Input names and symbols."""
    outputs: tuple[tuple[str, ca.SX], ...]
    """Output names and expressions."""
    doc: str
    """One-line description, recorded in the manifest."""
    form: str = "composed"
    """Where the expressions come from: ``expanded`` (trigonometric polynomials),
    ``recursive``, or ``composed`` of other terms (controller steps, ``terms``, ``fd``)."""
