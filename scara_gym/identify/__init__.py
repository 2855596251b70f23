"""Identify an arm from voltage-to-angle logs: nonlinear least squares on the full model (3.28) and its loop.

A voltage-to-angle experiment determines each joint's equation of motion only up to that joint's torque
constant, so the fitted quantities are the combinations it can determine (SI units, angles in rad):

* ``I1/K1`` = (J_M1 + J1 + J2 + 2 r) / K_M1, the joint-1 inertia at q2 = 0 over its torque constant [V s^2/rad];
* ``I2/K2`` = (J_M2 + J2) / K_M2 [V s^2/rad];
* ``B1/K1``, ``B2/K2``: damping over torque constant [V s/rad];
* ``r/K1``, ``r/K2``: the coupling inertia over each torque constant [V s^2/rad];
* ``payload``: the end-effector mass [kg], which sets J2 apart from r.

The published K_M1 and the geometry (l1, l2, a1, a2, m1) of the base arm fix the scale; from the fit follow
K_M2, m2, J_M1, J_M2 and the time constants T1, T2, i.e. a full :class:`ArmParams`.

Asked for (``friction="coulomb"``), each joint's Coulomb friction torque is fitted too, over its torque
constant: ``Fc1/K1``, ``Fc2/K2`` [V] (:data:`FRICTION_PARAMETERS`), the voltage that balances the friction,
with the smooth sign tanh(q' / v_s) of :mod:`scara_gym.dynamics` at the base arm's ``fc_speed`` (fixed: the
term is then linear in the friction, in the first stage's regressor as in the damping's column). Without it
(the default) the model has viscous damping only and every output is as before the term existed.

Besides the arm, a real log shows its measurement chain (:class:`~scara_gym.params.LoopParams`): a loop delay
of whole sampling periods (the voltage logged at row k reaches the arm ``delay`` periods later; before the
first row it receives the first row's voltage) and an encoder zero offset (logged angle = true angle +
offset). Joint 2's offset is estimated (the dynamics depend on the true q2 through cos q2); joint 1's zero is
arbitrary (nothing depends on q1), so it is not identifiable and is reported as 0. Each log's initial angles
and speeds are fitted too, so a log need not start at rest.

The fit: (1) a global first stage that needs no start, linear least squares of the model's regressor form on
Savitzky-Golay derivatives of the logged angles (the equations (3.28) divided by each torque constant are
linear in the quantities above and mL/K); (2) nonlinear least squares (:func:`scipy.optimize.least_squares`,
Levenberg-Marquardt) of the logged angles against the model driven by the logged voltages (the kernel's RK4,
each voltage held until the next row; on the log's grid with the voltages of its dropped rows fitted too, or on
its own time stamps when they are jittered), from each start: the first stage's, the
thesis' own identification (figures 5.2-5.3) and the caller's; the lowest-cost physical answer is kept. The
delay is scanned (or given): the fit is repeated at neighbouring delays and the 95 % interval of the delay is
the set of delays the likelihood-ratio test (chi^2, 1 degree of freedom) does not reject. The other intervals
are 95 % (Student t) from the Jacobian at the solution and the residual variance, each joint's residuals
weighted by its own scatter.
"""

from __future__ import annotations

from scara_gym.identify import first_stage, fit, logs, model, plots, result, validation
from scara_gym.identify.first_stage import *  # noqa: F403  (the face re-exports every public name of its modules)
from scara_gym.identify.fit import *  # noqa: F403
from scara_gym.identify.logs import *  # noqa: F403
from scara_gym.identify.model import *  # noqa: F403
from scara_gym.identify.plots import *  # noqa: F403
from scara_gym.identify.result import *  # noqa: F403
from scara_gym.identify.validation import *  # noqa: F403
from scara_gym.params import FRICTION_MODELS

__all__ = [
    "FRICTION_MODELS",
    *first_stage.__all__,
    *fit.__all__,
    *logs.__all__,
    *model.__all__,
    *plots.__all__,
    *result.__all__,
    *validation.__all__,
]
