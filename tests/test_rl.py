"""RL agents (scara rl): determinism, save/load, exact resume, worker errors, learning, evaluation, CLI errors.

Budgets are small (hundreds to a few thousand env steps) so the whole file runs in a few minutes on 2 cores;
every comparison is exact (bit-equal parameters, rewards and buffers), never a tolerance.
"""

from __future__ import annotations

import json
import pickle
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from scara_gym.errors import ParameterError
from scara_gym.presets import THESIS_FUZZY, resolve_preset
from scara_gym.tuning import rl
from scara_gym.tuning.cli import main
from tests._helpers import ENV, SCARA, SMALL_PPO, run_config

TUNE = "ScaraFuzzyIPDTune-v0"
SCHED = "ScaraFuzzyIPD-v0"


def _default_sigint() -> None:
    """Child setup: Ctrl-C as in a terminal, even when the test run itself ignores SIGINT (a background job)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Interrupt(BaseCallback):
    """Simulates a crash: raises KeyboardInterrupt once ``at`` steps are done."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt
        return True


def monitor_rewards(run: Path) -> list[str]:
    """The episode rewards of a run's monitor.csv, as written."""
    lines = (run / rl.MONITOR_FILE).read_text().splitlines()[2:]
    return [ln.split(",")[0] for ln in lines]


def final_state(run: Path, algo: str) -> dict[str, torch.Tensor]:
    """Every tensor of a run's final model: policy parameters and optimiser states."""
    import io
    import zipfile

    out = {}
    with zipfile.ZipFile(run / rl.FINAL_DIR / rl.MODEL_FILE) as z:
        for name in z.namelist():
            if name.endswith(".pth"):
                obj = torch.load(io.BytesIO(z.read(name)), map_location="cpu", weights_only=False)
                for k, v in _flatten(obj, name):
                    out[k] = v
    assert out, "no tensors found"
    return out


def _flatten(obj: object, prefix: str):  # type: ignore[no-untyped-def]
    if isinstance(obj, torch.Tensor):
        yield prefix, obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _flatten(v, f"{prefix}/{k}")
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            yield from _flatten(v, f"{prefix}/{i}")
    elif isinstance(obj, int | float):
        yield prefix, torch.tensor(obj)


def assert_same_state(a: Path, b: Path, algo: str) -> None:
    sa, sb = final_state(a, algo), final_state(b, algo)
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k


# ---------------------------------------------------------------------------------------------------------
# a trained agent shared by the learning, save/load and evaluation tests


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """PPO on the one-shot env, seed 0, 2,048 simulated episodes (the CI learning budget)."""
    out = tmp_path_factory.mktemp("rl") / "ppo"
    rl.train(run_config(timesteps=2048, eval_freq=1024, eval_episodes=16, checkpoint_freq=1024, hyperparams={}), out)
    return out


def test_learning_beats_random_constants_and_the_thesis_preset(trained: Path) -> None:
    agent = rl.load_agent(trained)
    env = agent.make_env()
    n, seed = 64, rl.HELD_OUT_SEED
    agent_r, _ = rl.rollout_returns(agent.act, env, n, seed)
    thesis_r, _ = rl.rollout_returns(lambda o: np.zeros(12, np.float32), env, n, seed)
    rng = np.random.default_rng(0)
    random_r, _ = rl.rollout_returns(lambda o: rng.uniform(-1, 1, 12).astype(np.float32), env, n, seed)
    # the reward is log(J_CDM / J): 0 is the CDM baseline; the thesis preset is about 1.5 on these tasks
    assert thesis_r.mean() > 1.0
    assert agent_r.mean() > thesis_r.mean() + 0.2
    assert agent_r.mean() > random_r.mean() + 1.0
    assert np.mean(agent_r > thesis_r) >= 0.9
    # contextual: the proposals depend on the task (payload, goals, duration)
    obs = np.stack([env.reset(seed=s)[0] for s in range(8)])
    acts = np.stack([agent.act(o) for o in obs])
    assert np.ptp(acts, axis=0).max() > 0.01
    # the periodic evaluation recorded the same comparison (at steps 0, 1024 and the end)
    rows = (trained / rl.EVAL_FILE).read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "1024", "2048"]
    first, last = (dict(zip(rows[0].split(","), map(float, r.split(",")), strict=True)) for r in (rows[1], rows[-1]))
    assert abs(first["agent_mean"] - first["thesis_mean"]) < 0.1  # PPO starts at action 0 = the thesis preset
    assert last["agent_mean"] > last["thesis_mean"] and last["cdm_mean"] == 0.0


def test_save_load_same_predictions(trained: Path, tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    agent = rl.load_agent(trained)
    env = agent.make_env()
    obs = np.stack([env.reset(seed=100 + i)[0] for i in range(16)])
    live = PPO.load(trained / rl.FINAL_DIR / rl.MODEL_FILE, device="cpu")
    want = live.predict(obs, deterministic=True)[0]
    assert np.array_equal(agent.act(obs), want)
    assert np.array_equal(agent.act(obs[3]), live.predict(obs[3], deterministic=True)[0])
    # saved again and reloaded: bit-identical predictions
    live.save(tmp_path / "again.zip")
    again = PPO.load(tmp_path / "again.zip", device="cpu").predict(obs, deterministic=True)[0]
    assert np.array_equal(again, want)
    # the best model and the newest checkpoint load too, and the checkpoint equals the final model
    assert rl.load_agent(trained / rl.BEST_DIR).algo == "ppo"
    ck = rl.load_agent(rl.latest_checkpoint(trained))
    assert ck.timesteps == 2048
    assert np.array_equal(ck.act(obs), want)


# ---------------------------------------------------------------------------------------------------------
# determinism and exact resume


def test_deterministic_training_same_rewards_twice(tmp_path: Path) -> None:
    """Same seed, same rewards and parameters: twice, once in this process and once in worker processes."""
    rl.train(run_config(vec_env="dummy"), tmp_path / "a")
    rl.train(run_config(vec_env="subproc"), tmp_path / "b")
    rl.train(run_config(seed=1), tmp_path / "c")
    ra, rb, rc = (monitor_rewards(tmp_path / x) for x in "abc")
    assert len(ra) == 256 and ra == rb
    assert ra != rc  # another seed, other tasks and actions
    assert_same_state(tmp_path / "a", tmp_path / "b", "ppo")


@pytest.mark.parametrize(
    ("algo", "env_id", "hp", "total", "ckpt", "crash"),
    [
        ("ppo", TUNE, SMALL_PPO, 640, 256, 450),  # ends on a rollout boundary
        ("ppo", TUNE, SMALL_PPO, 700, 256, 300),  # ends inside a rollout: stops at exactly 700
        ("ppo", SCHED, SMALL_PPO, 384, 128, 300),  # mid-episode checkpoints (replayed actions), VecNormalize
        ("sac", TUNE, {"learning_starts": 40, "batch_size": 32}, 240, 100, 170),
        ("td3", TUNE, {"learning_starts": 40, "batch_size": 32}, 240, 100, 170),
    ],
)
def test_resume_after_interruption_is_exact(
    tmp_path: Path, algo: str, env_id: str, hp: dict, total: int, ckpt: int, crash: int
) -> None:
    c = run_config(
        algo=algo, env_id=env_id, hyperparams=hp, timesteps=total, checkpoint_freq=ckpt, eval_freq=ckpt, eval_episodes=2
    )
    ref = rl.train(c, tmp_path / "ref")
    assert ref.timesteps == total
    with pytest.raises(KeyboardInterrupt):
        rl.train(c, tmp_path / "run", callbacks=[Interrupt(crash)])
    ck = rl.latest_checkpoint(tmp_path / "run")
    assert ck is not None and ck.name == f"step_{ckpt * (crash // ckpt):012d}"
    assert not (tmp_path / "run" / rl.FINAL_DIR).exists()
    res = rl.resume(tmp_path / "run")
    assert res.timesteps == total
    assert_same_state(tmp_path / "ref", tmp_path / "run", algo)
    assert monitor_rewards(tmp_path / "ref") == monitor_rewards(tmp_path / "run")
    assert (tmp_path / "ref" / rl.EVAL_FILE).read_text() == (tmp_path / "run" / rl.EVAL_FILE).read_text()
    if algo != "ppo":  # the replay buffers are equal too
        bufs = []
        for d in ("ref", "run"):
            with open(rl.latest_checkpoint(tmp_path / d) / rl.BUFFER_FILE, "rb") as fh:
                bufs.append(pickle.load(fh))
        assert bufs[0].pos == bufs[1].pos and bufs[0].pos == total // 2
        for field in ("observations", "actions", "rewards", "dones"):
            assert np.array_equal(getattr(bufs[0], field), getattr(bufs[1], field)), field
    if env_id == SCHED:
        with open(rl.latest_checkpoint(tmp_path / "run") / rl.VECNORM_FILE, "rb") as fh:
            assert pickle.load(fh).ret_rms.count > 1


def test_resume_after_sigkill_through_the_cli(tmp_path: Path) -> None:
    """A real interruption: `scara rl train` killed with SIGKILL once a checkpoint exists, then --resume."""
    out = tmp_path / "run"
    args = [
        "rl",
        "train",
        "--timesteps",
        "2048",
        "--n-envs",
        "2",
        "--vec-env",
        "dummy",
        "--checkpoint-freq",
        "256",
        "--eval-freq",
        "0",
        "--hyperparams",
        json.dumps(SMALL_PPO),
        "--no-progress",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen([*SCARA, *args], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while rl.latest_checkpoint(out) is None:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    assert not (out / rl.FINAL_DIR).exists(), "the run finished before it was killed"
    killed_at = rl.latest_checkpoint(out).name
    r = subprocess.run(
        [*SCARA, "rl", "train", "--resume", str(out), "--no-progress"],
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "trained 2048 steps" in r.stdout
    rl.train(run_config(timesteps=2048, checkpoint_freq=256), tmp_path / "ref")
    assert_same_state(tmp_path / "ref", out, "ppo")
    assert monitor_rewards(tmp_path / "ref") == monitor_rewards(out)
    stored = json.loads((out / rl.CONFIG_FILE).read_text())
    assert stored["resumed"][0]["from_step"] == int(killed_at.split("_")[1])


def test_checkpoints_are_published_atomically(trained: Path) -> None:
    ckdir = trained / rl.CHECKPOINTS_DIR
    names = sorted(p.name for p in ckdir.iterdir())
    assert names == [rl.LATEST, "step_000000001024", "step_000000002048"]  # no temporary folders left
    assert (ckdir / rl.LATEST).read_text().strip() == "step_000000002048"
    for p in ckdir.glob("step_*"):
        assert {f.name for f in p.iterdir()} == {rl.MODEL_FILE, rl.STATE_FILE}
    stored = json.loads((trained / rl.HYPERPARAMS_FILE).read_text())
    assert stored == rl.default_hyperparams("ppo", TUNE)
    config = json.loads((trained / rl.CONFIG_FILE).read_text())
    assert config["env_kwargs"] == rl.DEFAULT_ENV_KWARGS[TUNE] and config["versions"]["stable_baselines3"]
    assert list((trained / rl.TB_DIR).glob("run_1/events.out.tfevents.*"))


# ---------------------------------------------------------------------------------------------------------
# worker errors


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (read from /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def test_env_error_in_a_worker_surfaces_as_the_original_exception() -> None:
    make = rl.EnvFactory(TUNE, rl.resolved_env_kwargs(TUNE, {}))
    local = make()
    local.reset(seed=0)
    bad = np.full(12, np.nan, dtype=np.float32)
    with pytest.raises(ParameterError) as want:
        local.step(bad)
    venv = rl.WorkerVecEnv([make, make])
    pids = venv.pids
    assert all(_alive(p) for p in pids)
    venv.seed(0)
    venv.reset()
    venv.step(np.zeros((2, 12), np.float32))
    with pytest.raises(ParameterError) as got:
        venv.step(np.stack([np.zeros(12, np.float32), bad]))
    assert str(got.value) == str(want.value) and "finite" in str(got.value)
    assert isinstance(got.value.__cause__, rl.RemoteTraceback)
    assert "Traceback" in str(got.value.__cause__) and "validate" in str(got.value.__cause__)
    assert venv.closed
    assert not any(_alive(p) for p in pids), "orphan worker processes"


def test_env_construction_error_in_a_worker_and_no_orphans() -> None:
    import multiprocessing as mp

    before = {p.pid for p in mp.active_children()}
    with pytest.raises(ParameterError, match="payload"):
        rl.WorkerVecEnv([rl.EnvFactory(TUNE, {"payload": -1.0})] * 2)
    assert {p.pid for p in mp.active_children()} - before == set()  # every worker was joined


# ---------------------------------------------------------------------------------------------------------
# evaluation, presets, the CLI


def test_laws_to_action_inverts_the_env_mapping() -> None:
    env = rl.make_env(TUNE, rl.resolved_env_kwargs(TUNE, {}))
    layout = env.unwrapped.core.layout
    rng = np.random.default_rng(1)
    a = rng.uniform(-1, 1, layout.size)
    back, amax = rl.laws_to_action(layout, layout.to_laws(a))
    assert np.allclose(back, a, atol=1e-6) and amax <= 1.0
    assert np.array_equal(rl.laws_to_action(layout, THESIS_FUZZY)[0], np.zeros(layout.size, np.float32))
    with pytest.raises(ParameterError, match="tune_gains"):
        rl.laws_to_action(layout, (THESIS_FUZZY[0].replace(K1=1e-3), THESIS_FUZZY[1]))


def test_rl_eval_table_figures_and_preset(trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    db = f"journal:{tmp_path / 'study.log'}"
    assert main(["tune", "--n-trials", "12", "--seed", "0", "--storage", db, "--study-name", "s"]) == 0
    capsys.readouterr()
    out = tmp_path / "eval"
    assert (
        main(
            [
                "rl",
                "eval",
                "--model",
                str(trained),
                "--episodes",
                "16",
                "--storage",
                db,
                "--study-name",
                "s",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    for label in ("CDM I-PD", "thesis fuzzy", "Optuna best", "agent (ppo)"):
        assert label in text
    report = json.loads((out / "eval.json").read_text())
    ctrls = {c["label"]: c for c in report["comparison"]["controllers"]}
    assert ctrls["agent (ppo)"]["values"][0] < ctrls["thesis fuzzy"]["values"][0] < ctrls["CDM I-PD"]["values"][0]
    held = report["heldout"]["summary"]
    assert held["agent"]["mean"] > held["thesis"]["mean"] and held["cdm"]["mean"] == 0.0
    for f in (
        "table.txt",
        "heldout.csv",
        "heldout_returns.png",
        "constants.png",
        "responses_both-0kg.png",
        "agent_preset.json",
        "presets/both-0.8kg.json",
    ):
        assert (out / f).is_file(), f
    assert (out / "heldout_returns.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the preset is what the agent ran on the thesis task: `scara simulate --preset` reproduces its table row
    laws = resolve_preset(str(out / "agent_preset.json"))
    row = next(
        r
        for r in report["comparison"]["rows"]
        if r["scenario"] == "both-0kg" and r["joint"] == 1 and r["controller"] == "agent (ppo)"
    )
    assert main(["simulate", "--preset", str(out / "agent_preset.json"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["joint1"]["iae_deg_s"] == pytest.approx(row["iae_deg_s"], rel=1e-12)
    assert laws != THESIS_FUZZY


def test_scheduler_agent_replay_matches_the_env_and_evaluates(tmp_path: Path) -> None:
    from scara_gym.baselines.scenarios import THESIS_SCENARIOS

    run = tmp_path / "sched"
    rl.train(run_config(env_id=SCHED, timesteps=128, eval_episodes=2), run)
    agent = rl.load_agent(run)
    env = agent.make_env()
    res, ctrls, ret = rl.schedule(agent, env, THESIS_SCENARIOS["both-0kg"])
    assert ctrls.shape[0] == 100 and not res.diverged
    tvw = env.unwrapped.options.tv_weight
    j = sum(m["iae_deg_s"] + tvw * m["tv_v"] for m in res.metrics.values())
    assert -j == pytest.approx(ret, rel=1e-9)  # the kernel replay has the env's cost
    # the CDM baseline's return on the scheduler is -J_CDM from the kernel: worse than the thesis preset's
    last = (run / rl.EVAL_FILE).read_text().splitlines()[-1].split(",")
    cdm_mean, thesis_mean = (
        float(last[rl.EVAL_COLUMNS.index("cdm_mean")]),
        float(last[rl.EVAL_COLUMNS.index("thesis_mean")]),
    )
    assert cdm_mean < thesis_mean < 0.0
    ev = rl.evaluate_run(run, tmp_path / "ev", episodes=4, empirical=False)
    assert ev.report["heldout"]["summary"]["cdm"]["mean"] < ev.report["heldout"]["summary"]["thesis"]["mean"]
    assert "agent (ppo, scheduled)" in ev.table and "joint1-0kg: skipped" in ev.table
    assert (tmp_path / "ev" / "schedule_both-0kg.csv").is_file()
    resolve_preset(str(tmp_path / "ev" / "agent_preset.json"))


@pytest.mark.parametrize(
    "argv",
    [
        ["rl", "train", "--algo", "dqn"],
        ["rl", "train", "--timesteps", "-5"],
        ["rl", "train", "--env-kwargs", "{bad"],
        ["rl", "train", "--env-kwargs", "[1, 2]"],
        ["rl", "train", "--env", "NoSuchEnv-v0"],
        ["rl", "train", "--env-kwargs", '{"no_such_option": 1}', "--timesteps", "8"],
        ["rl", "train", "--hyperparams", '{"no_such_key": 1}'],
        ["rl", "train", "--timesteps", "7", "--n-envs", "2"],
        ["rl", "eval", "--model", "/no/such/model/dir"],
        ["rl", "train", "--resume", "/no/such/run"],
    ],
)
def test_usage_errors_exit_2_with_one_line(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()


def test_config_validation() -> None:
    with pytest.raises(ParameterError, match="multiple of n_envs"):
        rl.RunConfig(timesteps=5, n_envs=2)
    with pytest.raises(ParameterError, match="activation_fn"):
        rl.RunConfig(hyperparams={"policy_kwargs": {"activation_fn": "sigmoid"}})
    with pytest.raises(ParameterError, match="train_freq"):
        rl.train(rl.RunConfig(algo="sac", timesteps=6, n_envs=2, hyperparams={"train_freq": 2}), "/nonexistent/x")
    c = rl.RunConfig(env_kwargs={"payload": [0.0, 0.8]})
    assert c.env_kwargs["payload"] == [0.0, 0.8] and c.env_kwargs["ratio"] == rl.DEFAULT_ENV_KWARGS[TUNE]["ratio"]
    assert rl.RunConfig.from_dict(c.to_dict()) == c


def test_hyperparams_files_read_as_rl_zoo_reads_them() -> None:
    """The defaults are RL Zoo entries: what RL Zoo evaluates (kwargs strings, noise, normalize) is what a run uses."""
    import torch.nn as nn

    from scara_gym.tuning.rl import config, defaults

    for algo in rl.ALGOS:
        for env_id in (TUNE, SCHED, "Pendulum-v1"):
            entry = defaults.zoo_entry(algo, env_id)
            assert isinstance(entry["n_timesteps"], int) and entry["policy"] == "MlpPolicy"
            hp = rl.default_hyperparams(algo, env_id)
            zoo_pk = eval(entry["policy_kwargs"], {"nn": nn})  # RL Zoo's own reading of the string
            assert config.model_kwargs(algo, hp, 12)["policy_kwargs"] == zoo_pk
            norm = entry["normalize"]
            want = False if norm is False else {**eval(norm), "gamma": entry["gamma"]}
            assert hp["normalize"] == want and (want is False) == (env_id != SCHED)
            assert hp.get("action_noise_std") == (entry["noise_std"] if "noise_type" in entry else None)
    assert rl.RunConfig(algo="td3").timesteps == defaults.zoo_entry("td3", TUNE)["n_timesteps"]
    for bad in ("dict(net_arch=__import__('os'))", "dict(activation_fn=nn.Sigmoid)", "[1, 2]", "dict(("):
        with pytest.raises(ParameterError):
            defaults.parse_kwargs(bad)


def test_hyperparameter_search_through_the_study_storage(tmp_path: Path) -> None:
    import optuna

    base = run_config(timesteps=128, eval_episodes=4)
    url = f"journal:{tmp_path / 'hp.log'}"
    study = rl.tune_hyperparams(base, tmp_path / "hp", storage=url, study_name="hp", n_trials=2, seed=0)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2
    for t in done:  # each trial trained with its sampled hyperparameters, and its value is that run's evaluation
        run = Path(t.user_attrs["run_dir"])
        stored = json.loads((run / rl.HYPERPARAMS_FILE).read_text())
        assert stored["learning_rate"] == t.params["learning_rate"] and stored["n_steps"] == t.params["n_steps"]
        last = (run / rl.EVAL_FILE).read_text().splitlines()[-1].split(",")
        assert float(last[1]) == pytest.approx(t.value, rel=1e-9)
    again = rl.tune_hyperparams(base, tmp_path / "hp", storage=url, study_name="hp", n_trials=1, seed=0)
    assert len(again.trials) == 3  # resumed by name
    with pytest.raises(ParameterError, match="another base configuration"):
        rl.tune_hyperparams(run_config(timesteps=256), tmp_path / "hp", storage=url, study_name="hp", n_trials=1)


def _descendants(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            children.setdefault(int(fields[1]), []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_training_closes_its_workers(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            *SCARA,
            "rl",
            "train",
            "--timesteps",
            "20000",
            "--vec-env",
            "subproc",
            "--checkpoint-freq",
            "256",
            "--eval-freq",
            "0",
            "--no-progress",
            "--out",
            str(out),
        ],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 120
        while rl.latest_checkpoint(out) is None:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        workers = _descendants(proc.pid)
        assert len(workers) >= 2  # the two env workers (and multiprocessing's helper processes)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert f"--resume {out}" in err and "Traceback" not in err
    time.sleep(0.5)
    assert not any(_alive(p) for p in workers), "orphan processes"
    assert rl.latest_checkpoint(out) is not None
