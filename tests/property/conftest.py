"""Hypothesis profiles of the property-based tests (docs/reliability.md, "Bad input").

Three profiles, chosen by the ``HYPOTHESIS_PROFILE`` environment variable:

* ``ci``: bounded and derandomized (the same examples on every run, so CI is reproducible);
  used whenever the ``CI`` environment variable is set and no profile is named.
* ``dev``: the same bound with fresh random examples (and the local example database) on
  every run; the default outside CI.
* ``thorough``: ten times the examples, for a deliberate bug hunt.

``deadline=None`` everywhere: on a shared 2-core machine an example's wall time says nothing
about the code. The bound keeps ``pytest tests/property`` under a minute there.

Loading a profile sets hypothesis' defaults for the whole pytest session; the other hypothesis
tests of the suite (``src/formation_core/test/test_integrate.py``) set their own example counts.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

#: Examples per property test in CI (the slow ones lower it with their own ``@settings``).
MAX_EXAMPLES = 100

settings.register_profile(
    "ci",
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=MAX_EXAMPLES, deadline=None, print_blob=True)
settings.register_profile(
    "thorough", max_examples=10 * MAX_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def _profile() -> str:
    """``HYPOTHESIS_PROFILE`` if set, else ``ci`` under CI and ``dev`` elsewhere."""
    named = os.environ.get("HYPOTHESIS_PROFILE")
    if named:
        return named
    return "ci" if os.environ.get("CI") else "dev"


settings.load_profile(_profile())
