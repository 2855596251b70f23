"""Benchmark of the closed-loop kernel: prints figures and ratios, asserts nothing.

1. Median time of the 2 s two-joint fuzzy episode in the kernel vs ``../shared/bench/reference.sh time``
   (the compiled-C floor), measured in the same run.
2. Batch throughput (episodes/s) of :func:`scara_gym.kernel.evaluate` on all cores vs one core.
3. The first episode in a fresh process with the JIT cache warm (import + first simulate).

Run: ``python benchmarks/bench_kernel.py``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np

from scara_gym.controllers import pack_controllers
from scara_gym.kernel import N_METRICS, STATE_N, Scenario, _reset_state, advance, compile_scenarios, evaluate
from scara_gym.presets import THESIS_FUZZY

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "bench" / "reference.sh"


def kernel_episode_us(reps: int = 400) -> tuple[float, float]:
    """Median microseconds of one 2 s two-joint fuzzy episode: metrics only, and with the trajectory recorded."""
    cs = compile_scenarios([Scenario()])
    ctrl = pack_controllers(THESIS_FUZZY)
    st = np.empty(STATE_N)
    met = np.zeros((2, N_METRICS))
    N = int(cs.n_ticks[0])
    out = []
    for record in (False, True):
        rec = np.zeros((N if record else 0, 12))
        times = []
        for _ in range(reps):
            _reset_state(st, cs.q0[0])
            met[:] = 0.0
            t0 = time.perf_counter()
            advance(cs, 0, st, met, record, rec, ctrl, N)
            times.append(time.perf_counter() - t0)
        out.append(float(np.median(times)) * 1e6)
    return out[0], out[1]


def c_reference_us() -> float | None:
    """Median microseconds of the C reference, or None where it cannot run here."""
    if not REFERENCE.exists() or shutil.which("cc") is None:
        return None
    res = subprocess.run(["bash", str(REFERENCE), "time"], capture_output=True, text=True, check=True)
    return float(json.loads(res.stdout)["episode_us_median"])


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
    code = ("import time; t0 = time.perf_counter(); from scara_gym.kernel import simulate, Scenario; "
            "from scara_gym.presets import THESIS_FUZZY; simulate(THESIS_FUZZY, Scenario()); "
            "print(time.perf_counter() - t0)")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # make sure the cache exists
    runs = [float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)
            for _ in range(3)]
    return float(np.median(runs))


def main() -> None:
    kernel_episode_us(10)
    k_us, k_rec_us = kernel_episode_us()
    c_us = c_reference_us()
    print("closed-loop kernel, 2 s two-joint fuzzy episode (2000 ticks, RK4, nonlinear arm)")
    print(f"  kernel, metrics only     : {k_us:8.1f} us/episode")
    print(f"  kernel, trajectory kept  : {k_rec_us:8.1f} us/episode")
    if c_us is not None:
        print(f"  C reference (cc -O3)     : {c_us:8.1f} us/episode")
        print(f"  ratio kernel / C         : {k_us / c_us:8.2f}x   (target <= 1.3x)")
    else:
        print("  C reference not available here (../shared/bench/reference.sh)")
    cores = numba.config.NUMBA_NUM_THREADS
    r1, rn = batch_rate(1), batch_rate(cores)
    print(f"batch evaluate, 512 sets x 6 scenarios: {r1:,.0f} episodes/s on 1 core, {rn:,.0f} on {cores} cores")
    print(f"  speed-up                 : {rn / r1:8.2f}x   (target >= 1.7x on 2 cores)")
    fe = first_episode_s()
    print(f"first episode in a fresh process (JIT cache warm): {fe:.2f} s   (target <= 2 s)")


if __name__ == "__main__":
    main()
