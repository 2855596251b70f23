"""The baselines every comparison runs against: the thesis scenarios (:mod:`.scenarios`) and the reproduction of
the thesis figures and table (:mod:`.reproduce`)."""

__all__: list[str] = []
