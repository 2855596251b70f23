"""Standalone C99 of a tuned controller (a preset: fuzzy I-PD or I-PD, both joints) for a controller board.

:func:`generate_c` turns the two joint laws into one header and one source that need nothing beyond the C
standard library (not even ``math.h``) and allocate nothing: a state struct, ``NAME_init`` (the simulator's
start), ``NAME_init_at(state, y0_deg[2])`` (a bumpless start at rest at y0: u_I = u_PD(y0, 0)) and the tick
``NAME_tick(state, ref_deg[2], y_deg[2], v_out[2])``, called once per sampling period. The tick first guards
the measurement (a non-finite angle, or one further than ``max_jump * (held + 1)`` from the last good one, is
replaced by the last good one and flagged in the state's ``fault``/``held``), then does what
:func:`scara_gym.controllers.law_step` does, in the same order: e = ref - y, De = e - e(n-1), Dy = y - y(n-1)
(e(-1) = y(-1) = 0), the integral increment, the positional PD path, u_I + du_I - u_PD, the anti-windup
freeze and the saturation at +-v_sat. The fuzzy map is written in its closed form over the twelve regions of
:mod:`scara_gym.fuzzy.regions` (the same expressions as :func:`~scara_gym.fuzzy.regions.closed_form`), so
no table interpolation enters. Each precision is one set of names: ``double`` (``NAME_tick``), ``float``
(``NAME_tick_f``, every operation in single precision, for boards with a single-precision FPU) and ``fixed``
(``NAME_tick_q``: angles and voltages as int32 Q16.16, gains as 29-bit mantissas with shifts, integer
arithmetic with int64 intermediates, rounding to nearest; the only header it includes is ``stdint.h``).

Constants are written as shortest round-trip literals (``repr``), so the compiled double code holds exactly
the preset's packed numbers, and the float code the nearest float of each.
"""

from __future__ import annotations

from scara_gym.codegen import common, fixed, generate
from scara_gym.codegen.common import *  # noqa: F403  (the face re-exports every public name of its modules)
from scara_gym.codegen.fixed import *  # noqa: F403
from scara_gym.codegen.generate import *  # noqa: F403

__all__ = [*common.__all__, *fixed.__all__, *generate.__all__]
