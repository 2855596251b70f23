"""Benchmark of the closed-loop kernel: prints figures and ratios, asserts nothing.

1. The 2 s two-joint fuzzy episode in the kernel against the compiled-C floor (``shared/bench``), in the
   same run: ``reference.sh time`` as it stands, and then ``--rounds`` rounds that alternate short blocks
   (``--block`` episodes) of the kernel and of the C program built with reference.sh's flags. A round's
   ratio takes each side's fastest block (the one least disturbed by other processes); the median ratio
   over the rounds is the figure to quote, and holds up on a loaded machine.
2. Batch throughput (episodes/s) of :func:`scara_gym.kernel.evaluate` on all cores vs one core.
3. The first episode in a fresh process with the JIT cache warm (import + first simulate).

Run: ``python benchmarks/bench_kernel.py``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

from scara_gym.controllers import pack_controllers
from scara_gym.kernel import (
    N_METRICS,
    REC_N,
    STATE_N,
    Scenario,
    advance,
    compile_scenarios,
    evaluate,
    reset_state,
)
from scara_gym.presets import THESIS_FUZZY

REFERENCE = next(
    (
        d / "shared" / "bench" / "reference.sh"
        for d in Path(__file__).resolve().parents
        if (d / "shared" / "bench" / "reference.sh").exists()
    ),
    None,
)
"""The C reference: ``shared/bench/reference.sh`` beside the checkout or beside one of its parents."""


def _episode() -> tuple[Callable[[bool], None], int]:
    """A function running the 2 s two-joint fuzzy episode once (metrics only, or with its trajectory)."""
    cs = compile_scenarios([Scenario()])
    ctrl = pack_controllers(THESIS_FUZZY)
    st = np.empty(STATE_N)
    met = np.zeros((2, N_METRICS))
    N = int(cs.n_ticks[0])
    recs = {False: np.zeros((0, REC_N)), True: np.zeros((N, REC_N))}

    def run(record: bool) -> None:
        reset_state(st, cs.q0[0])
        met[:] = 0.0
        advance(cs, 0, st, met, record, recs[record], ctrl, N)

    run(False)
    run(True)
    return run, N


def kernel_episode_us(reps: int = 400) -> tuple[float, float]:
    """Median microseconds of one episode: metrics only, and with the trajectory recorded."""
    run, _ = _episode()
    out = []
    for record in (False, True):
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            run(record)
            times.append(time.perf_counter() - t0)
        out.append(float(np.median(times)) * 1e6)
    return out[0], out[1]


def c_reference_us() -> float | None:
    """Median microseconds of ``reference.sh time``, or None where it cannot run here."""
    if REFERENCE is None or shutil.which("cc") is None:
        return None
    res = subprocess.run(["bash", str(REFERENCE), "time"], capture_output=True, text=True, check=True)
    return float(json.loads(res.stdout)["episode_us_median"])


def interleaved_ratios(rounds: int, blocks: int, block: int, tmp: Path) -> list[tuple[float, float]] | None:
    """(kernel us, C us) per round: the fastest of ``blocks`` alternating blocks of ``block`` episodes each."""
    if REFERENCE is None or shutil.which("cc") is None:
        return None
    binary = tmp / "closed_loop"
    subprocess.run(
        ["cc", "-O3", "-march=native", "-o", str(binary), str(REFERENCE.parent / "closed_loop.c"), "-lm"], check=True
    )
    run, _ = _episode()

    def c_block() -> float:  # the program times its own episodes (mode 1 = fuzzy, no load, both joints)
        out = subprocess.run([str(binary), "1", "0", "3", str(block)], capture_output=True, text=True, check=True)
        return float(out.stdout.split()[1])

    def k_block() -> float:
        t0 = time.perf_counter()
        for _ in range(block):
            run(False)
        return (time.perf_counter() - t0) / block * 1e6

    out = []
    for _ in range(rounds):
        k_us, c_us = [], []
        for _ in range(blocks):
            k_us.append(k_block())
            c_us.append(c_block())
        out.append((min(k_us), min(c_us)))
    return out


def batch_rate(threads: int, m: int = 512) -> float:
    """Episodes per second of evaluate() over m constant sets x the six thesis scenarios."""
    from scara_gym.baselines.scenarios import THESIS_SCENARIOS

    scenarios = list(THESIS_SCENARIOS.values())
    cs = compile_scenarios(scenarios)
    rng = np.random.default_rng(0)
    base = pack_controllers(THESIS_FUZZY)
    ctrls = np.repeat(base[None], m, axis=0)
    ctrls[:, :, 4:10] *= 10.0 ** rng.uniform(-0.3, 0.3, (m, 2, 6))
    numba.set_num_threads(threads)
    evaluate(ctrls[:2], scenarios, cs)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        evaluate(ctrls, scenarios, cs)
        best = min(best, time.perf_counter() - t0)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return m * len(scenarios) / best


def first_episode_s() -> float:
    """Wall time of import + first 2 s episode in a fresh interpreter (JIT cache already on disk)."""
    code = (
        "import time; t0 = time.perf_counter(); from scara_gym.kernel import simulate, Scenario; "
        "from scara_gym.presets import THESIS_FUZZY; simulate(THESIS_FUZZY, Scenario()); "
        "print(time.perf_counter() - t0)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # make sure the cache exists
    runs = [
        float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)
        for _ in range(3)
    ]
    return float(np.median(runs))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds of alternating kernel / C blocks")
    parser.add_argument("--blocks", type=int, default=40, help="blocks of each side per round")
    parser.add_argument("--block", type=int, default=5, help="episodes per block")
    args = parser.parse_args(argv)
    k_us, k_rec_us = kernel_episode_us()
    c_us = c_reference_us()
    print("closed-loop kernel, 2 s two-joint fuzzy episode (2000 ticks, RK4, nonlinear arm)")
    print(f"  kernel, metrics only     : {k_us:8.1f} us/episode (median)")
    print(f"  kernel, trajectory kept  : {k_rec_us:8.1f} us/episode (median)")
    with tempfile.TemporaryDirectory() as tmp:
        pairs = interleaved_ratios(args.rounds, args.blocks, args.block, Path(tmp))
    if c_us is None or pairs is None:
        print("  C reference not available here (shared/bench/reference.sh and cc)")
    else:
        print(f"  reference.sh time        : {c_us:8.1f} us/episode (its median of 5 runs)")
        ratios = [k / c for k, c in pairs]
        for i, (k, c) in enumerate(pairs):
            print(
                f"  round {i + 1}: kernel {k:7.1f} us, C {c:7.1f} us (fastest of {args.blocks} alternating blocks "
                f"of {args.block}): {k / c:.3f}x"
            )
        print(
            f"  ratio kernel / C         : {float(np.median(ratios)):8.2f}x   (median of {len(ratios)} rounds; "
            f"target <= 1.15x)"
        )
    cores = numba.config.NUMBA_NUM_THREADS
    r1, rn = batch_rate(1), batch_rate(cores)
    print(f"batch evaluate, 512 sets x 6 scenarios: {r1:,.0f} episodes/s on 1 core, {rn:,.0f} on {cores} cores")
    print(f"  speed-up                 : {rn / r1:8.2f}x   (target >= 1.7x on 2 cores)")
    fe = first_episode_s()
    print(f"first episode in a fresh process (JIT cache warm): {fe:.2f} s   (target <= 2 s)")


if __name__ == "__main__":
    main()
