"""Measured equivalence of the exported controllers with the simulator; writes docs/results/export_equivalence.md.

C99 (``scara export``): the thesis fuzzy I-PD, the CDM I-PD, the main job's best and a high-gain I-PD, each
compiled with cc and the strict flags at -O2, measured (with the bounds of ``--check``) by
:func:`scara_gym.tuning.export_check.check_export` (10^6 random map inputs and joint steps, the six thesis
scenarios in closed loop), and the fixed point's headroom. ONNX (``scara rl export``): a small PPO, SAC and
TD3 run each, the largest |onnxruntime - torch| and |onnxruntime - Agent.act| on held-out observations.

    python experiments/export_equivalence.py [--samples 1000000] [--seed 0] [--no-onnx]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "export_equivalence.md"


PRESET_FILES = {
    "main job's best": ROOT / "tests" / "data" / "main_job_best_preset.json",
    "high-gain I-PD": ROOT / "tests" / "data" / "high_gain_ipd_preset.json",
}
"""Presets measured besides the named ones: the main job's best and a high-gain I-PD (the tests' files)."""


def c_rows(samples: int, seed: int) -> tuple[list[str], list[str]]:
    """(equivalence rows, fixed-point headroom rows) of the named presets and PRESET_FILES."""
    from scara_gym.baselines.scenarios import THESIS_SCENARIOS
    from scara_gym.codegen import generate_c
    from scara_gym.presets import PRESETS, resolve_preset
    from scara_gym.tuning.export_check import check_export, fixed_headroom

    rows, headroom = [], []
    presets = {name: PRESETS[name] for name in ("thesis", "cdm-ipd")}
    presets |= {name: resolve_preset(str(path)) for name, path in PRESET_FILES.items()}
    for name, laws in presets.items():
        with tempfile.TemporaryDirectory() as tmp:
            res = check_export(generate_c(laws, precision="all"), laws, tmp, samples=samples, seed=seed)
        for r in res:
            b = r.bounds
            m = "-" if r.map is None else f"{r.map:.3g} / {b.map:.3g}"
            share = max(r.loop[k] / b.loop[k] for k in r.loop)
            rows.append(
                f"| {name} | {r.precision} | {m} | {r.tick:.3g} / {b.tick:.3g} | {r.loop_max:.3g} / "
                f"{b.loop_max:.3g} | {share:.3f} |"
            )
        h = fixed_headroom(laws, THESIS_SCENARIOS)
        init = "any angle" if h.init_at_max_deg == float("inf") else f"abs(y0) < {h.init_at_max_deg:.4g} deg"
        headroom.append(
            f"| {name} | {h.angle:.3g} | {h.error:.3g} | {h.u_i:.3g} | {h.u_pd:.3g} | {h.headroom:.3g}x | {init} |"
        )
    return rows, headroom


def kept_onnx_section() -> list[str]:
    """The ONNX section of the page as it stands (kept by --no-onnx), or a line saying it was not measured."""
    if OUT.is_file():
        text = OUT.read_text()
        if "## ONNX" in text:
            kept = text[text.index("## ONNX") :].rstrip("\n").split("\n")
            note = "(Kept from the page's previous run: this one ran with --no-onnx.)"
            return [kept[0], "", note, *[ln for ln in kept[1:] if ln != note], ""]
    return ["## ONNX (`scara rl export`)", "", "Not measured (run without --no-onnx).", ""]


def onnx_rows(seed: int) -> list[str]:
    from scara_gym.tuning import rl
    from scara_gym.tuning.rl.export import CHECK_OBSERVATIONS, export_onnx

    budgets = {
        "ppo": (256, {"n_steps": 64, "batch_size": 64, "normalize": {"norm_obs": True, "norm_reward": False}}),
        "sac": (64, {"learning_starts": 32, "batch_size": 32}),
        "td3": (64, {"learning_starts": 32, "batch_size": 32}),
    }
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for algo, (steps, hp) in budgets.items():
            run = Path(tmp) / algo
            rl.train(
                rl.RunConfig(
                    algo=algo,
                    timesteps=steps,
                    n_envs=2,
                    seed=seed,
                    vec_env="dummy",
                    eval_freq=0,
                    eval_episodes=2,
                    hyperparams=hp,
                ),
                run,
            )
            r = export_onnx(run, Path(tmp) / f"{algo}.onnx", seed=rl.HELD_OUT_SEED)
            rows.append(
                f"| {algo} | {r.env_id} | {steps} | {CHECK_OBSERVATIONS} | {r.max_abs_torch:.3g} | "
                f"{r.max_abs_predict:.3g} |"
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--no-onnx", action="store_true", help="skip the ONNX part (no SB3 training): keep the page's ONNX section"
    )
    args = ap.parse_args(argv)
    from scara_gym.files import write_text_atomic
    from scara_gym.tuning.export_check import CFLAGS, OPT

    c_main, c_headroom = c_rows(args.samples, args.seed)
    lines = [
        "# Exported controllers: measured equivalence with the simulator",
        "",
        f"Written by `python experiments/{Path(__file__).name} --samples {args.samples} --seed {args.seed}"
        f"{' --no-onnx' if args.no_onnx else ''}` on "
        f"{datetime.date.today().isoformat()}, {platform.platform()} ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores), Python {platform.python_version()}.",
        "",
        "## C99 (`scara export`)",
        "",
        f"Compiled with `cc {' '.join((*CFLAGS, *OPT))}`. *map*: max |F_C - F| / H over {args.samples} random "
        "inputs of random maps (a, b over [-3, 3], all twelve regions, an eighth on the region boundaries); "
        f"*tick*: max |v_C - v| [V] over {args.samples} random joint steps against `law_step` (map inputs over "
        "[-3, 3] L, integral states over +-3 V_sat); *closed loop*: max |v_C - v_kernel| [V] over every tick of the "
        "six thesis scenarios, the compiled tick inside the Python plant against `kernel.simulate`. The float rows "
        "compare the single-precision code with the double law at the same float-rounded inputs (map, tick) and "
        "with the double simulation (closed loop); the fixed rows likewise, at the Q16.16-rounded inputs (tick; "
        "only rows whose angles fit Q16.16, abs < 32768 deg) and with the measured angles rounded to Q16.16 "
        "(closed loop).",
        "",
        "Each cell is measured / bound (the bounds `scara export --check` derives from the preset, docs/export.md); "
        "*share*: the largest measured closed-loop difference over its bound, over the scenarios.",
        "",
        "| preset | precision | map max abs(dF)/H | tick max abs(dv) [V] | closed loop max abs(dv) [V] | share |",
        "|---|---|---|---|---|---|",
        *c_main,
        "",
        "Fixed point (Q16.16, +-32768): the largest magnitudes over the six thesis scenarios (kernel runs) and "
        "the headroom, 32768 over the largest.",
        "",
        "| preset | max abs(y) [deg] | max abs(e) [deg] | max abs(u_I) [V] | max abs(u_PD) [V] | headroom | "
        "init_at fits for |",
        "|---|---|---|---|---|---|---|",
        *c_headroom,
        "",
    ]
    if not args.no_onnx:
        lines += [
            "## ONNX (`scara rl export`)",
            "",
            "Tiny runs (a few hundred one-shot episodes, seed "
            f"{args.seed}; PPO with observation normalisation); held-out observations are the env's reset "
            "observations at seeds 2000003, 2000004, ...",
            "",
            "| algo | env | timesteps | observations | max abs(ONNX - torch) | max abs(ONNX - Agent.act) |",
            "|---|---|---|---|---|---|",
            *onnx_rows(args.seed),
            "",
        ]
    else:
        lines += kept_onnx_section()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(OUT, "\n".join(lines))
    sys.stdout.write("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
