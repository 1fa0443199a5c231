"""Euro NCAP-style whiplash points from criteria; limits per protocol in TOML files.

    euroncap  load_protocol / load_limits (scoring/limits/*.toml), score, percent_of_capping,
              assign_limit_set (which limit set scores a pulse)
    rules     the scoring rules, defined once over the criteria's array backend (exact / smooth)
    plots     Figure 8-style box plots of criteria as % of their capping limits

Exports (``__all__``): ``DEFAULT_PROTOCOL``, ``CriterionLimits``, ``Deduction``, ``JointCap``,
``LimitSet``, ``Protocol``, ``Score``, ``assign_limit_set``, ``available_protocols``, ``load_limits``,
``load_protocol``, ``percent_of_capping``, ``score``.
"""

from seattune.scoring.euroncap import (DEFAULT_PROTOCOL, CriterionLimits, Deduction, JointCap, LimitSet, Protocol, Score,
                                       assign_limit_set, available_protocols, load_limits,
                                       load_protocol, percent_of_capping, score)

__all__ = [
    "DEFAULT_PROTOCOL", "CriterionLimits", "Deduction", "JointCap", "LimitSet", "Protocol", "Score", "assign_limit_set",
    "available_protocols", "load_limits", "load_protocol", "percent_of_capping", "score",
]
