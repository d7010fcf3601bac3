"""python -m agents.sweep: Optuna studies in SQLite and in a real PostgreSQL server, pruning on
the periodic evaluation, several workers on one study."""

import glob
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from agents.sweep import SEARCH_SPACES, default_storage, main, open_storage, run_sweep, suggest
from agents.training import TrainConfig, evaluation_score
from delfly_gym.evaluation import Evaluation

TINY = {
    "wind_speeds_mps": (1.2,),
    "timesteps": 512,
    "n_envs": 2,
    "eval_freq": 256,
    "eval_episodes": 1,
    "eval_duration_s": 1.0,
    "episode_duration_s": 3.0,
    "checkpoint_freq": 0,
    "out_dir": "unused",
}
TINY_ARGS = ["--timesteps", "512", "--n-envs", "2", "--speeds", "1.2", "--eval-freq", "256"]
TINY_ARGS += ["--eval-episodes", "1", "--eval-duration", "1", "--episode-duration", "3"]


def test_suggest_draws_every_parameter_of_the_space_inside_its_range():
    for algorithm, space in SEARCH_SPACES.items():
        trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
        fields, hp = suggest(trial, algorithm)
        assert set(trial.params) == set(space)
        TrainConfig(algorithm=algorithm, **fields, hyperparams=hp)  # a valid config
        for name, spec in space.items():
            value = trial.params[name]
            assert spec[1] <= value <= spec[2] if spec[0] == "float" else value in spec[1]


def test_pruned_and_complete_trials_in_sqlite(tmp_path):
    storage = default_storage(tmp_path, "s")
    base = TrainConfig(**TINY)
    # a pruner no score can pass: each trial stops at its first periodic evaluation
    study = run_sweep(base, "s", storage, 2, tmp_path, pruner=optuna.pruners.ThresholdPruner(lower=2.0))
    assert [t.state for t in study.trials] == [TrialState.PRUNED, TrialState.PRUNED]
    for t in study.trials:
        assert list(t.intermediate_values) == [256]  # pruned at its first evaluation
        assert Path(t.user_attrs["run_dir"]).is_dir()
    # another worker joins the same study (load_if_exists) and runs a trial to the end
    study = run_sweep(base, "s", storage, 1, tmp_path, pruner=optuna.pruners.NopPruner())
    assert len(study.trials) == 3 and study.trials[2].state == TrialState.COMPLETE
    run_dir = Path(study.trials[2].user_attrs["run_dir"])
    assert run_dir.name == "trial_0002"
    evals = [Evaluation.from_json(d) for d in json.loads((run_dir / "evaluation.json").read_text())]
    assert study.trials[2].value == pytest.approx(evaluation_score(evals[1]))
    info = json.loads((run_dir / "config.json").read_text())
    assert info["config"]["seed"] == 2 and info["hyperparams"]["n_epochs"] == study.trials[2].params["n_epochs"]


def test_command_line_errors_are_readable(tmp_path, capsys):
    assert main(["--storage", "nosuchdb://x/y", "--out", str(tmp_path), *TINY_ARGS]) == 2
    assert "cannot open storage" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--trials", "0"])


def _postgres_bin(name: str) -> str | None:
    found = shutil.which(name) or sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found if isinstance(found, str) else (found[-1] if found else None)


@pytest.fixture
def postgres_url():
    """A throw-away PostgreSQL server (Debian's package; .ci/run installs it), trust auth on
    localhost, one database ``sweep``; as the ``postgres`` user where the tests run as root."""
    initdb, pg_ctl, createdb = (_postgres_bin(n) for n in ("initdb", "pg_ctl", "createdb"))
    if not (initdb and pg_ctl and createdb):
        pytest.skip("PostgreSQL is not installed (Debian: apt install postgresql; .ci/run installs it)")
    as_user: list[str] = []
    root = tempfile.mkdtemp(prefix="delfly-pg-")
    if os.geteuid() == 0:  # initdb refuses to run as root
        as_user = ["runuser", "-u", "postgres", "--"]
        shutil.chown(root, "postgres")
    data = os.path.join(root, "data")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run = dict(check=True, capture_output=True, text=True, timeout=120)
    subprocess.run([*as_user, initdb, "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8"], **run)
    opts = f"-p {port} -k {root} -c listen_addresses=127.0.0.1"
    subprocess.run([*as_user, pg_ctl, "-D", data, "-o", opts, "-l", os.path.join(root, "log"), "-w", "start"], **run)
    try:
        subprocess.run([*as_user, createdb, "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "sweep"], **run)
        yield f"postgresql://postgres@127.0.0.1:{port}/sweep"
    finally:
        subprocess.run([*as_user, pg_ctl, "-D", data, "-m", "immediate", "stop"], capture_output=True, timeout=60)
        shutil.rmtree(root, ignore_errors=True)


def test_two_workers_share_one_study_in_postgresql(postgres_url, tmp_path):
    open_storage(postgres_url)  # the schema, once, before the workers race to create it
    command = [sys.executable, "-m", "agents.sweep", "--storage", postgres_url, "--study", "pg", "--trials", "1"]
    command += ["--out", str(tmp_path), *TINY_ARGS]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    workers = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)]
    workers.append(subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env))
    outputs = [w.communicate(timeout=600)[0] for w in workers]
    assert [w.returncode for w in workers] == [0, 0], outputs
    study = optuna.load_study(study_name="pg", storage=open_storage(postgres_url))
    assert sorted(t.number for t in study.trials) == [0, 1]
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.trials)
    assert {Path(t.user_attrs["run_dir"]).name for t in study.trials} == {"trial_0000", "trial_0001"}
    for t in study.trials:  # each worker's periodic evaluation reported into its trial
        assert t.intermediate_values, t
    assert time.perf_counter() - t0 < 600
    assert "study 'pg' in postgresql://" in outputs[0] + outputs[1]
