"""The published test (4.25), reproduced, which certifies nothing: Table 4.4 / Table 5.1 and the condition as
published (:mod:`.thesis`), the plant's true H-infinity norm, infinite (:mod:`.norms`), and the fuzzy maps' true
slopes and sectors (:mod:`.gains`). The names are public at :mod:`scara_gym.stability`."""
