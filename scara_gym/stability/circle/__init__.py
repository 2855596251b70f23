"""The circle criterion (sound, for the linearised arm, under signal bounds): :func:`~.certificate.certify` and
:func:`~.certificate.certify_box` (:mod:`.certificate`), the ZOH plant it closes the loop with (:mod:`.plant`),
its signal region and gain sectors (:mod:`.sectors`) and the jitted search for the scaling D (:mod:`.dscale`).
The names are public at :mod:`scara_gym.stability`."""
