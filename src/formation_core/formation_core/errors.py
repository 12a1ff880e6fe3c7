"""Exceptions raised by the numeric core.

Every error is a :class:`ValueError` so callers that validate user input can
catch one type; each message names the offending field or condition.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations


class FormationError(ValueError):
    """Base class of all errors raised on bad input to the core."""


class InfeasibleFormation(FormationError):
    """The nominal formation violates Lemma 1, 2 or 3 (no usable stress matrix).

    ``condition`` names the failed condition (``"lemma1"``, ``"lemma2"``,
    ``"lemma3"``, ``"input"``) so programs can react without parsing text.
    """

    def __init__(self, condition: str, message: str) -> None:
        super().__init__(f"{condition}: {message}")
        self.condition = condition


class ScenarioError(FormationError):
    """A scenario file is malformed; ``field`` is the dotted path to the culprit."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.reason = message
