"""The paper's experiments (Sec. 6): :func:`reproduce` reruns them from ``scenarios/paper``.

:mod:`arfic.experiments.paper` runs the scenario files over sensor profiles and plants and writes
figures, metrics and the report; :mod:`arfic.experiments.claims` checks each claim of Sec. 6
against the metrics.
"""

from __future__ import annotations

__all__ = ["reproduce"]


def reproduce(*args, **kwargs):
    """See :func:`arfic.experiments.paper.reproduce` (imported lazily: matplotlib is heavy)."""
    from arfic.experiments.paper import reproduce as _reproduce

    return _reproduce(*args, **kwargs)
