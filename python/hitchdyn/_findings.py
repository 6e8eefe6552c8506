"""The record of one checked finding of the study report (shared by the study and control parts)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List


@dataclass
class Finding:
    """One finding of the paper, checked by a number.

    Attributes
    ----------
    id : str
        ``"F1"`` ... ``"F13"``.
    title : str
        The paper's claim, in a sentence, with its figure.
    predicate : str
        The test applied, in words, with its threshold (e.g. ``"zeta_trailer < zeta_vehicle"``).
    measured : dict
        The numbers that decide it, name -> value (units in the names, e.g. ``"zeta_trailer"``,
        ``"f_Hz"``).
    holds : bool
        Whether the predicate holds on this parameter set (a finding that does not hold is a
        result, not an error).
    figures : list of str
        File names of the figures that show it.
    note : str
        Anything the reader should know (thresholds' origin, what was seen).
    """

    id: str
    title: str
    predicate: str
    measured: Dict[str, float]
    holds: bool
    figures: List[str] = field(default_factory=list)
    note: str = ""
