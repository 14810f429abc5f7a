"""The log of a run: the signals logged per sample and their sizes (:func:`log_fields`),
the singularity check's columns after them (:data:`AUX`) and the width of one sample
(:func:`log_width`). The compiled run writes this layout, :class:`forcectrl.Result` reads
it, and the scenario's memory bound counts it: all from here."""

from __future__ import annotations

from forcectrl.closedloop.dynamics import PER_JOINT

__all__ = ["AUX", "LOG_FIELDS", "log_fields", "log_width"]


def log_fields(n: int, dynamics: bool = False) -> tuple[tuple[str, int], ...]:
    """Logged signals per sample of an n-joint run and their sizes; with adapted dynamics
    (``controller.dynamics``) also theta_hat of the standard parameters (13 n, before the
    sample's update) and the sliding variable ``s = qd - qd_r`` (n)."""
    extra = (("theta_dyn", PER_JOINT * n), ("s_dyn", n)) if dynamics else ()
    return (("t", 1), ("q", n), ("qd", n), ("p", 3), ("p_d", 3), ("f", 3), ("f_d", 3),
            ("u", n), ("theta_hat", 1), ("xi", 3), ("e_o", 3), ("n_hat", 3), *extra)


#: logged signals per sample and their sizes for a 3-joint arm (see :func:`log_fields`)
LOG_FIELDS = log_fields(3)


#: columns logged after :func:`log_fields` for the singularity check: trace and determinant
#: columns logged after :func:`log_fields`: for the singularity check the trace and the
#: determinant of J J^T (m x m), which bound cond(J)^2 <= trace^m / det; then the plant's
#: error estimate over the sample (:mod:`forcectrl.closedloop.integrators`)
AUX = 3


def log_width(n: int, dynamics: bool = False) -> int:
    """Logged doubles per sample of an n-joint run: :func:`log_fields` and the :data:`AUX`
    columns.

    Examples
    --------
    >>> log_width(3), log_width(3, dynamics=True)
    (35, 77)
    """
    return sum(k for _, k in log_fields(n, dynamics)) + AUX
