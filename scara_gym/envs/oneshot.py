"""Former module path of ``ScaraFuzzyIPDTune-v0``'s env, kept for code that imports it: see :mod:`.fuzzy_ipd_tune`."""

from .fuzzy_ipd_tune import CACHE_MAX, OneShotCore, ScaraFuzzyIPDTuneEnv, ScaraFuzzyIPDTuneVectorEnv  # noqa: F401
