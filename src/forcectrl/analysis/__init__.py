"""Stability analysis of the force/position loops: the theorems' conditions, SPR and KYP
(:mod:`~forcectrl.analysis.passivity`), the sampled loops a scenario closes
(:mod:`~forcectrl.analysis.loops`) and the report of a scenario
(:mod:`~forcectrl.analysis.report`, :func:`~forcectrl.analysis.report.analyze`).

Examples
--------
>>> from forcectrl.analysis import spr_check
>>> r = spr_check(180, 30, 45)
>>> r.spr, round(r.band[0], 2), r.band[1]
(False, 23.24, inf)
"""

from forcectrl.analysis.loops import (
    LoopPoles,
    contact_loop,
    contact_step_map,
    filter_loop,
    force_loop_known_stiffness,
    largest_stable_Ts,
    null_space_loop,
    orientation_loop,
    position_loop,
    position_step_map,
    slotine_li_loop,
)
from forcectrl.analysis.passivity import (
    Condition,
    KYPResult,
    SPRResult,
    kyp_pair,
    realization,
    spr_check,
    theorem1_conditions,
    theorem2_conditions,
)
from forcectrl.analysis.report import (
    AnalysisReport,
    analyze,
    axes_statement,
    dynamics_statement,
    gain_warnings,
    payload_offset,
)

__all__ = [
    "AnalysisReport",
    "Condition",
    "KYPResult",
    "LoopPoles",
    "SPRResult",
    "analyze",
    "axes_statement",
    "contact_loop",
    "contact_step_map",
    "dynamics_statement",
    "filter_loop",
    "force_loop_known_stiffness",
    "gain_warnings",
    "kyp_pair",
    "largest_stable_Ts",
    "null_space_loop",
    "orientation_loop",
    "payload_offset",
    "position_loop",
    "position_step_map",
    "realization",
    "slotine_li_loop",
    "spr_check",
    "theorem1_conditions",
    "theorem2_conditions",
]
