"""`scara rl export`: a trained policy as ONNX, reproduced by onnxruntime; foreign or corrupt models refused."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from scara_gym.tuning import rl
from scara_gym.tuning.cli import main
from scara_gym.tuning.rl.export import EXPORT_TOL, INPUT_NAME, OUTPUT_NAME, DeterministicActor
from tests._helpers import SMALL_PPO, run_config

ort = pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny PPO run (256 one-shot episodes) with observation normalisation, so the normaliser is exported too."""
    out = tmp_path_factory.mktemp("rl-export") / "ppo"
    normalize = {"normalize": {"norm_obs": True, "norm_reward": False}}
    rl.train(run_config(eval_episodes=2, hyperparams={**SMALL_PPO, **normalize}), out)
    return out


def test_export_matches_torch_and_the_agent(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "policy.onnx"
    assert main(["rl", "export", "--model", str(run), "--out", str(out), "--observations", "32", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["algo"] == "ppo" and summary["max_abs_torch"] <= EXPORT_TOL
    agent = rl.load_agent(run)
    assert agent.normalizer is not None
    env = agent.make_env()
    obs = np.stack([env.reset(seed=777 + i)[0] for i in range(64)]).astype(np.float32)  # not the export's seeds
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    got = session.run([OUTPUT_NAME], {INPUT_NAME: obs})[0]
    with torch.no_grad():
        want = DeterministicActor(agent)(torch.as_tensor(obs)).numpy()
    predicted = np.stack([agent.act(o) for o in obs])
    print(
        f"onnxruntime vs torch: {np.max(np.abs(got - want)):.3g}, vs Agent.act: {np.max(np.abs(got - predicted)):.3g}"
    )
    assert got.shape == (64, env.action_space.shape[0])
    assert np.max(np.abs(got - want)) <= EXPORT_TOL
    assert np.max(np.abs(got - predicted)) <= EXPORT_TOL
    assert np.ptp(got, axis=0).max() > 1e-4  # the policy depends on the observation: not a constant graph
    one = session.run([OUTPUT_NAME], {INPUT_NAME: obs[:1]})[0]  # any batch size
    assert np.max(np.abs(one - got[:1])) <= EXPORT_TOL
    assert np.all(got >= env.action_space.low) and np.all(got <= env.action_space.high)


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str], needle: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err


def test_refuses_foreign_and_corrupt_models(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.onnx"
    model = tmp_path / "model"
    shutil.copytree(run / rl.FINAL_DIR, model)
    (model / rl.MODEL_FILE).write_bytes(b"PK\x03\x04 this is not a zip archive")
    _one_line_exit_2(["rl", "export", "--model", str(model), "--out", str(out)], capsys, "is not a readable ppo model")
    with zipfile.ZipFile(model / rl.MODEL_FILE, "w") as z:  # a valid zip that is no SB3 model
        z.writestr("data", "{}")
    _one_line_exit_2(["rl", "export", "--model", str(model), "--out", str(out)], capsys, "--model")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    shutil.copy(run / rl.FINAL_DIR / rl.MODEL_FILE, foreign / rl.MODEL_FILE)  # SB3's zip, but not our run
    _one_line_exit_2(["rl", "export", "--model", str(foreign), "--out", str(out)], capsys, "meta.json")
    _one_line_exit_2(["rl", "export", "--model", str(tmp_path / "none"), "--out", str(out)], capsys, "--model")
    _one_line_exit_2(["rl", "export", "--model", str(run), "--out", str(tmp_path / "p.txt")], capsys, "--out")
    assert not out.exists()
