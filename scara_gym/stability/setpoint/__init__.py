"""The set-point certificate (sound, for the nonlinear arm, over a task family): :func:`~.certify.certify_setpoint`
(:mod:`.certify`) over a task family and its invariant region (:mod:`.family`); the methods as objects
(:mod:`.methods`: the default LPV, whose loop, plant and SDP are in :mod:`.lpv`, and :mod:`.frozen`); their shared
pieces (:mod:`.assessment`, :mod:`.ldi`, :mod:`.slopes`); the workspace cover (:mod:`.workspace`). The names are
public at :mod:`scara_gym.stability`."""
