"""Checks of the proofs, which prove nothing themselves: randomised simulations of the nonlinear arm
(:mod:`.empirical`, on the tasks of :mod:`.scenarios` and the region-ratio stack of :mod:`.region`), sets just
inside the certification boundary (:mod:`.attack`) and nonlinear simulations of the holds inside a workspace cell
(:mod:`.workspace_attack`). The names are public at :mod:`scara_gym.stability`."""
