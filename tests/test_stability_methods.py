"""The stability package by method: set-point methods are objects, names map to them through one table, one
class per concept (one ``Region``), no module re-exports another's names, the analysis is a library call."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import numpy as np
import pytest

import scara_gym.stability as st
from scara_gym.errors import ParameterError
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD
from scara_gym.stability import LPV, FrozenCell, certify_setpoint, local_family
from scara_gym.stability.setpoint.methods import DEFAULT_METHOD, METHOD_NAMES, method_from_name

TINY_HOLD = local_family(0.0, 0.0, payload=(0.0, 0.0), q0_max_deg=0.01)
"""A hold at 0 deg from 0.01 deg offsets with no payload: cheap for every method."""


def _modules() -> list[object]:
    return [importlib.import_module(m.name) for m in pkgutil.walk_packages(st.__path__, "scara_gym.stability.")]


def test_the_default_method_is_the_lpv_object_and_names_map_to_objects() -> None:
    assert DEFAULT_METHOD == LPV() and LPV().kp == "bounded"
    c = certify_setpoint(THESIS_FUZZY, TINY_HOLD)
    assert c.method == LPV() and not c.certified and "Schur" in c.notes[0]  # the thesis preset is unstable at 0 deg
    assert method_from_name("lyapunov") == FrozenCell() and method_from_name("lmi") == FrozenCell(candidate="sdp")
    assert method_from_name("lpv", kp="vertices") == LPV(kp="vertices") and set(METHOD_NAMES) == {
        "lyapunov",
        "lmi",
        "lpv",
    }
    by_name = certify_setpoint(THESIS_IPD, TINY_HOLD, method="lyapunov", iterations=2)
    by_object = certify_setpoint(THESIS_IPD, TINY_HOLD, method=FrozenCell(), iterations=2)
    assert by_name.margin == by_object.margin and np.array_equal(by_name.P, by_object.P)
    assert by_object.describe().startswith(f"Set-point certificate ({FrozenCell().name}):")


def test_method_options_belong_to_their_method() -> None:
    with pytest.raises(ParameterError, match="kp is not an option of method 'lyapunov'"):
        certify_setpoint(THESIS_IPD, TINY_HOLD, method="lyapunov", kp="bounded")
    with pytest.raises(ParameterError, match="q2_step is not an option of method 'lpv'"):
        certify_setpoint(THESIS_IPD, TINY_HOLD, method="lpv", q2_step=1.0)
    with pytest.raises(ParameterError, match="give the options to the method object"):
        certify_setpoint(THESIS_IPD, TINY_HOLD, method=LPV(), kp="bounded")
    with pytest.raises(ParameterError, match="method must be one of"):
        certify_setpoint(THESIS_IPD, TINY_HOLD, method="sdp")
    with pytest.raises(ParameterError, match="method must be a set-point method"):
        certify_setpoint(THESIS_IPD, TINY_HOLD, method=3)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="kp"):
        LPV(kp="all")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="decay_fraction"):
        LPV(decay_fraction=1.0)
    with pytest.raises(ParameterError, match="candidate"):
        FrozenCell(candidate="lmi")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="q2_step"):
        FrozenCell(q2_step=0.0)


def test_the_frozen_cell_sdp_candidate_is_a_verified_lyapunov_matrix() -> None:
    """The SDP candidate comes from the package's one SDP path and is re-checked in numpy like any other."""
    c = certify_setpoint(THESIS_IPD, TINY_HOLD, method=FrozenCell(candidate="sdp"), iterations=1)
    assert c.P is not None and np.allclose(c.P, c.P.T) and np.linalg.eigvalsh(c.P)[0] > 0
    assert np.isfinite(c.margin) and c.rho < 1.0  # the vertices contract; the cell margins are what fail


def test_one_class_per_name_and_no_reexports() -> None:
    regions = {
        m.__name__
        for m in _modules()
        if inspect.isclass(getattr(m, "Region", None)) and m.Region.__module__ == m.__name__
    }  # type: ignore[attr-defined]
    assert (
        regions == {"scara_gym.stability.setpoint.family"}
        and st.Region.__module__ == "scara_gym.stability.setpoint.family"
    )
    assert st.SectorRegion.__module__ == "scara_gym.stability.circle.sectors"
    for mod in _modules():
        if hasattr(mod, "__path__"):  # a subpackage's face lists its modules' names by design
            continue
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                assert obj.__module__ == mod.__name__, f"{mod.__name__} re-exports {name} from {obj.__module__}"


def test_the_report_is_a_library_call_and_checks_its_joints() -> None:
    with pytest.raises(ParameterError, match="joints"):
        st.stability_report(THESIS_IPD, (2,))
