"""``scara simulate`` and ``scara reproduce`` against the kernel, and their usage errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scara_gym.kernel import Scenario, simulate
from scara_gym.presets import THESIS_FUZZY, THESIS_IPD, save_preset
from scara_gym.tuning.cli import main

from .test_kernel import REFERENCE


def test_simulate_json_matches_the_c_reference(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--controller", "fuzzy", "--joints", "both", "--payload", "0.8", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert set(got) == {"joint1", "joint2"}
    rows = [r for r in REFERENCE if r["controller"] == "fuzzy" and r["joints"] == 3 and r["payload_kg"] == 0.8]
    for r in rows:
        m = got[f"joint{r['joint']}"]
        assert set(m) == {"max_abs_e_deg", "final_e_deg", "iae_deg_s", "max_abs_v", "tv_v"}
        for k, v in m.items():
            assert v == pytest.approx(r[k], rel=1e-6, abs=1e-9)


def test_simulate_csv_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, png = tmp_path / "o.csv", tmp_path / "o.png"
    argv = "simulate --controller ipd --joints 2 --horizon 0.5 --plant linear --json".split()
    assert main([*argv, "--out", str(out), "--plot", str(png)]) == 0
    assert set(json.loads(capsys.readouterr().out)) == {"joint2"}
    assert out.read_text().splitlines()[0] == "t,ref,q1,q2,v1,v2"
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    res = simulate(THESIS_IPD, Scenario(joints="2", horizon=0.5, plant="linear"))
    assert table.shape == (500, 6)
    np.testing.assert_allclose(table[:, 3], res.q[:, 1], rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(table[:, 4], 0.0)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_accepts_a_preset_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    laws = tuple(law.replace(H_I=180.0) for law in THESIS_FUZZY)
    path = tmp_path / "p.json"
    save_preset(path, laws)
    assert main(["simulate", "--preset", str(path), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["joint1"]["iae_deg_s"] == pytest.approx(simulate(laws).metrics["joint1"]["iae_deg_s"], rel=1e-12)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--controller", "pid"], "--controller"),
        (["--joints", "3"], "--joints"),
        (["--payload", "-2"], "payload"),
        (["--horizon", "0"], "horizon"),
        (["--plant", "rigid"], "--plant"),
        (["--preset", "nope"], "preset"),
        (["--horizon", "abc"], "--horizon"),
    ],
)
def test_simulate_usage_errors_exit_2_one_line(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err


def test_reproduce_writes_six_figures_and_the_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--out", str(tmp_path), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 16  # the same 16 joint results as bench/reference.sh
    assert sorted(p.name for p in tmp_path.glob("fig5_*.png")) == [f"fig5_{k}.png" for k in range(4, 10)]
    by_key = {(r["scenario"], r["controller"], r["joint"]): r for r in rows}
    for ref in REFERENCE:
        joints = {1: "joint1", 2: "joint2", 3: "both"}[ref["joints"]]
        r = by_key[(f"{joints}-{ref['payload_kg']:g}kg", ref["controller"], f"joint{ref['joint']}")]
        assert r["iae_deg_s"] == pytest.approx(ref["iae_deg_s"], rel=1e-6)
    assert json.loads((tmp_path / "metrics.json").read_text()) == rows
