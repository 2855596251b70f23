"""Former module path of ``ScaraFuzzyIPD-v0``'s env, kept for code that imports it: see :mod:`.fuzzy_ipd`."""

from .fuzzy_ipd import ScaraFuzzyIPDEnv, ScaraFuzzyIPDVectorEnv, ScheduledCore  # noqa: F401
