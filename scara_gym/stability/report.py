"""Everything the package says about one pair of joint laws, as one JSON-friendly dict (what ``scara stability``
prints): Table 5.1 as published, as the thesis computes it, as printed and by our derivation, with the fuzzy
maps' true gains; the thesis verdict (4.25); the plant's true H-infinity norm; the circle-criterion certificate
with its hypotheses; the set-point certificate over the thesis family (frozen-cell method: fast, and no method
certifies that family) and over :data:`~scara_gym.stability.setpoint.family.HOLD_FAMILY` (the default method);
Lyapunov's indirect method at 0 and 90 deg; randomised simulations of the nonlinear arm."""

from __future__ import annotations

import math
from typing import Any

from scara_gym.controllers import FuzzyIPDConstants, JointLaw
from scara_gym.errors import ParameterError
from scara_gym.params import THESIS_ARM, ArmParams, check_no_coulomb, one_payload
from scara_gym.presets import THESIS_FUZZY
from scara_gym.stability.checks.empirical import empirical_check, random_scenarios
from scara_gym.stability.circle.certificate import certify, local_stability
from scara_gym.stability.circle.plant import PlantKind
from scara_gym.stability.published.gains import gain_table
from scara_gym.stability.published.norms import plant_norm_report
from scara_gym.stability.published.thesis import (
    IC_GROUPS,
    THESIS_PLANT_NORM,
    THESIS_PRODUCT,
    THESIS_TABLE_51,
    table44,
    thesis_test,
)
from scara_gym.stability.setpoint.certify import certify_setpoint
from scara_gym.stability.setpoint.family import HOLD_FAMILY, THESIS_FAMILY
from scara_gym.stability.setpoint.frozen import FrozenCell
from scara_gym.stability.setpoint.methods import DEFAULT_METHOD


def _is_thesis(law: JointLaw, j: int) -> bool:
    """Whether ``law`` is joint j's thesis preset (whose published figures the report shows next to it)."""
    return isinstance(law, FuzzyIPDConstants) and law == THESIS_FUZZY[j]


def stability_report(
    laws: tuple[JointLaw, JointLaw],
    joints: tuple[int, ...] = (0, 1),
    plant: PlantKind = "linear",
    payload: float = 0.0,
    n_scenarios: int = 16,
    seed: int = 0,
    arm: ArmParams = THESIS_ARM,
) -> dict[str, Any]:
    """Every analysis of the package for one pair of laws, as a JSON-friendly dict (module docstring).

    Parameters
    ----------
    laws : tuple of JointLaw
        The laws of joint 1 and joint 2.
    joints : tuple of int
        The controlled joints (0-based): (0,), (1,) or (0, 1).
    plant : {"linear", "decoupled"}
        The circle criterion's plant.
    payload : float
        Its payload [kg] (0: the arm's own payload).
    n_scenarios : int
        Randomised simulations.
    seed : int
        Seed of the simulations.
    arm : ArmParams
        The arm of every analysis (without Coulomb friction).

    Returns
    -------
    dict
        By analysis: 'joints', 'tables', 'thesis', 'plant_norm', 'sound', 'local', 'setpoint', 'empirical'.

    Raises
    ------
    ParameterError
        If ``joints`` is none of the three, the payload is given twice with two values, or the arm has Coulomb
        friction.
    """
    check_no_coulomb(arm, "stability_report")
    if not joints or any(j not in (0, 1) for j in joints) or len(set(joints)) != len(joints):
        raise ParameterError(f"joints must be (0,), (1,) or (0, 1), got {joints!r}")

    jsel = "both" if len(joints) == 2 else str(joints[0] + 1)
    loaded = arm.with_payload(one_payload(payload, arm))  # the certificate's plant
    tables: list[dict[str, Any]] = []
    for j in joints:
        law = laws[j]
        modes = {m: table44(law, m) for m in ("thesis", "printed", "derived")}
        rows = []
        for k, g in enumerate(modes["thesis"]):
            row: dict[str, Any] = {
                "group": g.group,
                "thesis": g.total,
                "printed": modes["printed"][k].total,
                "derived": modes["derived"][k].total,
                "alpha_I": {m: modes[m][k].alpha_I for m in modes},
                "alpha_PD": {m: modes[m][k].alpha_PD for m in modes},
            }
            if _is_thesis(law, j) and g.group in IC_GROUPS:
                row["published"] = THESIS_TABLE_51[j][IC_GROUPS.index(g.group)]
            rows.append(row)
        entry: dict[str, Any] = {"joint": j + 1, "rows": rows}
        if isinstance(law, FuzzyIPDConstants):
            gt = gain_table(law)
            entry["true_gains"] = {
                "slope_I": gt.slope_I,
                "slope_PD": gt.slope_PD,
                "sector_I": gt.sector_I,
                "sector_PD": gt.sector_PD,
                "origin_I": gt.origin_I,
                "origin_PD": gt.origin_PD,
            }
        tables.append(entry)
    tt = thesis_test(laws, "thesis")
    is_thesis = all(_is_thesis(laws[j], j) for j in (0, 1))
    thesis = {
        "controller_norm": tt.controller_norm,
        "joint_norms": tt.joint_norms,
        "plant_norm": THESIS_PLANT_NORM,
        "product": tt.product,
        "printed_product": THESIS_PRODUCT if is_thesis else None,
        "implied_plant_norm": tt.implied_plant_norm if is_thesis else None,
        "satisfied": tt.satisfied,
    }
    pn = plant_norm_report(arm=arm)
    norms = {
        "hinf": pn.hinf,
        "hinf_infinite": math.isinf(pn.hinf),
        "max_pole_modulus": pn.max_pole,
        "hinf_printed_510": pn.hinf_printed,
        "printed_cubic_roots": pn.printed_cubic_roots,
        "printed_quadratic_roots": pn.printed_quadratic_roots,
        "crossing_level": pn.level,
        "crossing_hz": pn.crossing_hz,
    }
    cert = certify(laws, plant, joints=jsel, arm=loaded)
    sound = {
        "certified": cert.certified,
        "margin": cert.margin,
        "gain": cert.gain,
        "spectral_radius": cert.spectral_radius,
        "linear_equivalent_radius": cert.linear_equivalent_radius,
        "sat_lower": cert.sat_lower,
        "method": cert.method,
        "plant": cert.plant,
        "region": cert.region,
        "sectors": [
            {"channel": s.channel, "lower": s.lower, "upper": s.upper, "center": s.center, "radius": s.radius}
            for s in cert.sectors
        ],
        "notes": list(cert.notes),
    }
    setpoint = None
    if len(joints) == 2:  # the set-point certificate covers the two-joint task family
        spc = certify_setpoint(laws, THESIS_FAMILY, method=FrozenCell(), arm=arm.with_payload(0.0))
        setpoint = {
            "method": spc.method.name,
            "certified": spc.certified,
            "margin": spc.margin,
            "rho_total": spc.rho_total,
            "decay_per_s": spc.decay_per_s,
            "family": spc.family.describe(),
            "region": spc.region.describe(),
            "notes": list(spc.notes),
            "text": spc.describe(),
        }
        hold = certify_setpoint(laws, HOLD_FAMILY, method=DEFAULT_METHOD, arm=arm.with_payload(0.0))
        setpoint["local"] = {
            "method": hold.method.name,
            "certified": hold.certified,
            "margin": hold.margin,
            "rho_total": hold.rho_total,
            "family": hold.family.describe(),
            "region": hold.region.describe(),
            "notes": list(hold.notes),
            "text": hold.describe(),
        }
    local = []
    for sp in (0.0, 90.0):
        ls = local_stability(laws, (sp, sp), plant, joints=jsel, arm=loaded)
        local.append(
            {"setpoint_deg": sp, "spectral_radius": ls.spectral_radius, "stable": ls.stable, "unstable": ls.unstable}
        )
    scs = random_scenarios(n_scenarios, seed, joints=jsel, arm=arm)
    emp = empirical_check(laws, scs)
    empirical = {
        "scenarios": n_scenarios,
        "seed": seed,
        "horizon_s": scs[0].horizon,
        "bounded": bool(emp.bounded[0]),
        "settled": bool(emp.settled[0]),
        "episodes_bounded": int(emp.bounded_episode.sum()),
        "episodes_settled": int(emp.settled_episode.sum()),
        "worst": emp.worst,
    }
    return {
        "joints": [j + 1 for j in joints],
        "tables": tables,
        "thesis": thesis,
        "plant_norm": norms,
        "sound": sound,
        "local": local,
        "setpoint": setpoint,
        "empirical": empirical,
    }


__all__ = ["stability_report"]
