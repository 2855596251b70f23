"""The circle criterion (sound, for the linearised arm, under signal bounds): :func:`~.certificate.certify` and
:func:`~.certificate.certify_box`, built on the method object :class:`~.certificate.CircleCriterion`
(:mod:`.certificate`), the nominal closed loop (:mod:`.loop`), the ZOH plant it
closes the loop with (:mod:`.plant`), its signal region and gain sectors (:mod:`.sectors`), the jitted search for
the scaling D (:mod:`.dscale`) and Lyapunov's indirect verdict at a set point (:func:`~.local.local_stability`,
:mod:`.local`).
The names are public at :mod:`scara_gym.stability`."""
