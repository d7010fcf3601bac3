"""Training learned controllers for ``DelFly-PositionHold-v0`` with Stable-Baselines3.

:func:`train` takes a :class:`TrainConfig` and writes a run directory::

    RUN/config.json           the resolved config, hyperparameters, git revision, versions
    RUN/model.zip             the final model        RUN/vecnormalize.pkl       its normalisation
    RUN/best_model.zip        best on the PIV-ready share in the periodic evaluations
    RUN/best_model_vecnormalize.pkl
    RUN/checkpoints/          model_<steps>_steps.zip (+ normalisation, replay buffer)
    RUN/tb/                   TensorBoard logs (training and evaluation scalars)
    RUN/evaluation.json/.csv  the final comparison with the baseline

:func:`resume` continues an interrupted run from its newest checkpoint. The sub-envs run in the
native batched vector env (one per tunnel speed group), with seeds from ``seed`` upwards, far
from the evaluation seeds (1,000,000 + i).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from baselines import CascadeController
from delfly_gym import ENV_ID
from delfly_gym.evaluation import PAPER_SPEEDS_MPS, Evaluation, evaluate, format_table, save_results
from delfly_gym.plant.config import is_real_number
from delfly_gym.sb3 import make_sb3_vec_env

from .policy import ResidualPolicy, SB3Policy, normalisation_path
from .residual import DEFAULT_RESIDUAL_SCALE, TRIM_SCALE, ResidualVecEnv, check_base, check_base_gains
from .shaping import ThrottleSmoothingReward

ALGORITHMS = ("PPO", "SAC", "TD3")
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
_ZOO_ONLY_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "noise_type", "noise_std"}


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (``train.py --help`` lists the same options).

    Attributes:
        algorithm: ``PPO`` (default), ``SAC`` or ``TD3``.
        wind_speeds_mps: tunnel speeds; the sub-envs are split evenly between them (a mix in
            one native vector env; default the paper's four).
        timesteps: total env steps (None: the hyperparameter file's ``n_timesteps``).
        n_envs: sub-envs in all (None: the hyperparameter file's ``n_envs``).
        seed: training seed (sub-env seeds start there).
        residual: the policy adds a bounded correction to the cascade baseline's action (the
            default: a short run then starts from the baseline's behaviour; from scratch a
            policy needs millions of steps to stay in the test section).
        residual_scale: that bound, in action units, (0, 2]; None (default): 0.2 on a cascade,
            1.0 on the trim (the whole action's range around it).
        residual_base_gains: the cascade the residual corrects, as a table of gains per tunnel
            speed (``{"0.8": {"k_px": ...}, ...}``; :func:`agents.residual.tuned_base_gains`
            gives the tuned cascade's, ``train.py --residual-base tuned``); None: the paper's
            cascade. The table itself is recorded, so that re-tuning later does not change the
            base of a trained policy.
        residual_base: ``"cascade"`` (default: the cascade above) or ``"trim"``: each
            episode's trim action held constant, no feedback (:class:`agents.residual.TrimBase`);
            with ``residual_scale`` 1 the policy flies the whole action from scratch, centred on
            the trim (``train.py --residual-base trim``).
        throttle_smoothing: weight of the training-only penalty on the throttle's deviation
            from its 2 s running mean, per 1 % squared (:mod:`agents.shaping`; 0: off). The
            default 0.1 keeps the policy's throttle std within the competition's 1.5x the
            paper's controller's (without it, 2.1-2.4x at 1.2-2.4 m/s after 3 M steps).
        out_dir: the run directory.
        episode_duration_s: training episode length (s).
        eval_freq: env steps between evaluations (0: none).
        eval_episodes: episodes per speed in each evaluation and the final comparison.
        eval_duration_s: scored seconds per evaluation episode (after 30 s settling).
        checkpoint_freq: env steps between checkpoints.
        hyperparams: overrides of the hyperparameter file's entries.
        init_from: a saved model (``.zip``, same algorithm and network) whose weights, and
            normalisation statistics beside it, the run starts from (a warm start, e.g. a
            curriculum on the reward weights); None: a fresh network.
        env_kwargs: further env arguments (e.g. ``domain_randomization``).
        torch_threads: torch's intra-op threads for the network (None: the cores this process
            may run on). The env steps in this process too, between network calls, so the
            threads do not compete with it; on 2 cores 1 and 2 threads are within a few per
            cent of each other at 64 envs (``scripts/train_throughput.py``).
        max_wall_clock_s: stop learning after this much wall-clock time (s) of this session,
            whatever the step count (None: at ``timesteps``); the final model is saved and
            evaluated as usual. For comparisons at equal budgets (``python -m agents.leaderboard``).
        initial_charges: states of charge the sub-envs' batteries start their episodes at,
            cycled over the rows (row ``i`` takes ``initial_charges[i % len]``, so every speed
            block gets each); None: the env's (``initial_charge``, 0.85). The competition's
            150 s flights end near a charge of 0.55 that training episodes of 60 s from 0.85
            never reach (``train.py --initial-charge 0.85 0.7 0.55``).
    """

    algorithm: str = "PPO"
    wind_speeds_mps: tuple[float, ...] = PAPER_SPEEDS_MPS
    timesteps: int | None = None
    n_envs: int | None = None
    seed: int = 0
    residual: bool = True
    residual_scale: float | None = None
    residual_base_gains: dict[str, dict[str, float]] | None = None
    residual_base: str = "cascade"
    throttle_smoothing: float = 0.1
    out_dir: str = "runs/ppo_residual"
    episode_duration_s: float = 30.0
    eval_freq: int = 500_000
    eval_episodes: int = 3
    eval_duration_s: float = 60.0
    checkpoint_freq: int = 500_000
    hyperparams: dict[str, Any] = field(default_factory=dict)
    init_from: str | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    torch_threads: int | None = None
    max_wall_clock_s: float | None = None
    initial_charges: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if not self.wind_speeds_mps or not all(0.4 <= v <= 5.0 for v in self.wind_speeds_mps):
            raise ValueError(f"wind_speeds_mps must be speeds in [0.4, 5] m/s, got {self.wind_speeds_mps!r}")
        if self.timesteps is not None and self.timesteps < 1:
            raise ValueError(f"timesteps must be >= 1, got {self.timesteps}")
        if self.n_envs is not None and self.n_envs < len(self.wind_speeds_mps):
            raise ValueError(f"n_envs must be >= the number of speeds ({len(self.wind_speeds_mps)}), got {self.n_envs}")
        if self.residual_scale is None:
            object.__setattr__(
                self, "residual_scale", TRIM_SCALE if self.residual_base == "trim" else DEFAULT_RESIDUAL_SCALE
            )
        if not (is_real_number(self.residual_scale) and 0.0 < self.residual_scale <= 2.0):
            raise ValueError(f"residual_scale must be in (0, 2], got {self.residual_scale!r}")
        object.__setattr__(self, "residual_scale", float(self.residual_scale))
        object.__setattr__(self, "residual_base_gains", check_base_gains(self.residual_base_gains))
        if self.residual_base_gains is not None and not self.residual:
            raise ValueError("residual_base_gains needs residual=True")
        check_base(self.residual_base, self.residual_base_gains)
        if self.residual_base != "cascade" and not self.residual:
            raise ValueError("residual_base needs residual=True")
        if not (np.isfinite(self.throttle_smoothing) and self.throttle_smoothing >= 0.0):
            raise ValueError(f"throttle_smoothing must be finite and >= 0, got {self.throttle_smoothing}")
        for name in ("eval_freq", "checkpoint_freq"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.eval_episodes < 1:
            raise ValueError(f"eval_episodes must be >= 1, got {self.eval_episodes}")
        if self.torch_threads is not None and not (
            isinstance(self.torch_threads, int | np.integer)
            and not isinstance(self.torch_threads, bool)
            and self.torch_threads >= 1
        ):
            raise ValueError(f"torch_threads must be an integer >= 1 or None, got {self.torch_threads!r}")
        if self.max_wall_clock_s is not None and not (
            is_real_number(self.max_wall_clock_s) and np.isfinite(self.max_wall_clock_s) and self.max_wall_clock_s > 0
        ):
            raise ValueError(f"max_wall_clock_s must be a number > 0 or None, got {self.max_wall_clock_s!r}")
        if self.initial_charges is not None:
            charges = tuple(self.initial_charges) if isinstance(self.initial_charges, (list, tuple)) else ()
            if not charges or not all(is_real_number(c) and 0.05 <= c <= 1.0 for c in charges):
                raise ValueError(f"initial_charges must be charges in [0.05, 1] or None, got {self.initial_charges!r}")
            if "initial_charge" in self.env_kwargs or "initial_voltage_v" in self.env_kwargs:
                raise ValueError("initial_charges excludes env_kwargs' initial_charge and initial_voltage_v")
            object.__setattr__(self, "initial_charges", tuple(float(c) for c in charges))
        if self.init_from is not None and not Path(self.init_from).is_file():
            raise ValueError(f"init_from must be a saved model file, got {self.init_from!r}")

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["wind_speeds_mps"] = list(self.wind_speeds_mps)
        return d


def parse_overrides(items: list[str], option: str = "--hp") -> dict[str, Any]:
    """``KEY=VALUE`` command-line overrides of hyperparameters, each value a Python literal
    where it reads as one (``3e-4``, ``[64, 64]``) and a string otherwise.

    Raises:
        ValueError: an item without ``=``.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"{option} takes KEY=VALUE, got {item!r}")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def load_hyperparams(algorithm: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The entry for the env id in ``agents/hyperparams/<algo>.yml`` (rl-zoo3's format), with
    ``overrides`` applied."""
    path = HYPERPARAMS_DIR / f"{algorithm.lower()}.yml"
    data = yaml.safe_load(path.read_text())
    if ENV_ID not in data:
        raise ValueError(f"{path} has no entry for {ENV_ID}")
    hp = dict(data[ENV_ID])
    hp.update(overrides or {})
    return hp


def _policy_kwargs(text: str | dict | None) -> dict[str, Any]:
    """rl-zoo3 writes policy_kwargs as a Python expression of dicts and lists."""
    if text is None or isinstance(text, dict):
        return dict(text or {})
    tree = ast.parse(text, mode="eval")
    allowed = (ast.Expression, ast.Call, ast.Name, ast.Load, ast.keyword, ast.Dict, ast.List, ast.Tuple, ast.Constant)
    allowed += (ast.UnaryOp, ast.USub)
    for node in ast.walk(tree):
        if not isinstance(node, allowed) or (isinstance(node, ast.Name) and node.id != "dict"):
            raise ValueError(f"policy_kwargs may only use dict(...), lists and numbers, got {text!r}")
    return eval(compile(tree, "<policy_kwargs>", "eval"), {"__builtins__": {}, "dict": dict})


def git_revision() -> str:
    """The working tree's git revision (with ``-dirty``), or ``unknown``."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if rev.returncode != 0:
        return "unknown"
    return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


# -- envs ------------------------------------------------------------------------------------------
def make_train_env(config: TrainConfig, n_envs: int) -> VecEnv:
    """The training ``VecEnv``: one native batched vector env whose rows fly the configured
    tunnel speeds in equal blocks (the first ``n_envs / len(speeds)`` rows at the first speed,
    ...), optionally behind the residual wrapper, monitored; not yet normalised. Row ``i`` is
    seeded ``seed + i``."""
    speeds = config.wind_speeds_mps
    kwargs = {"episode_duration_s": config.episode_duration_s, **config.env_kwargs}
    sizes = [n_envs // len(speeds) + (1 if i < n_envs % len(speeds) else 0) for i in range(len(speeds))]
    row_speeds = [float(v) for v, n in zip(speeds, sizes, strict=True) for _ in range(n)]
    if config.initial_charges is not None:
        kwargs["initial_charge"] = [config.initial_charges[i % len(config.initial_charges)] for i in range(n_envs)]
    venv: VecEnv = make_sb3_vec_env(num_envs=n_envs, wind_speed_mps=row_speeds, **kwargs)
    if config.residual:
        venv = ResidualVecEnv(venv, venv.venv, config.residual_scale, config.residual_base_gains, config.residual_base)
    if config.throttle_smoothing > 0.0:
        dt = float(venv.get_attr("config")[0].control_dt_s)
        venv = ThrottleSmoothingReward(venv, config.throttle_smoothing, control_dt_s=dt)
    venv.seed(config.seed)
    return VecMonitor(venv)


# -- callbacks -------------------------------------------------------------------------------------
def policy_factory(model: Any, config: TrainConfig):
    """``env -> controller`` for the model being trained (its normalisation frozen at call
    time; residual on the config's base cascade where the config says so)."""
    venv = model.get_vec_normalize_env()
    if venv is not None:
        mean, var = venv.obs_rms.mean.copy(), venv.obs_rms.var.copy()
        clip, eps = venv.clip_obs, venv.epsilon
    else:
        mean = var = None
        clip, eps = 10.0, 1e-8

    def factory(env: Any) -> Any:
        policy = SB3Policy(model, mean, var, clip, eps, name=config.algorithm)
        if not config.residual:
            return policy
        return ResidualPolicy(policy, env, config.residual_scale, config.residual_base_gains, config.residual_base)

    return factory


BEST_SCORE_FILE = "best_score.json"


def read_best_score(run_dir: Path) -> float:
    """The score of a run's ``best_model.zip`` (-inf where it has none yet)."""
    path = run_dir / BEST_SCORE_FILE
    if not (path.is_file() and (run_dir / "best_model.zip").is_file()):
        return -np.inf
    try:
        return float(json.loads(path.read_text())["score"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is damaged ({exc}); delete it to let the next evaluation set the best") from exc


def evaluation_score(evaluation: Evaluation) -> float:
    """The score that picks a run's best model (and a sweep's best trial): the mean PIV-ready
    share over the speeds, a crash costing half an episode."""
    sums = evaluation.summaries()
    piv = float(np.mean([s["piv_ready_share"] for s in sums]))
    crashes = sum(s["crashes"] for s in sums)
    return piv - 0.5 * crashes / sum(s["episodes"] for s in sums)


class TrainingInterrupted(Exception):
    """Training stopped by Ctrl-C; the model at the stop is saved as a checkpoint."""

    def __init__(self, run_dir: Path, checkpoint: Path) -> None:
        super().__init__(
            f"interrupted: the model at the stop is saved as {checkpoint}; continue with "
            f"python train.py --resume {run_dir}"
        )
        self.run_dir = run_dir
        self.checkpoint = checkpoint


class PivEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps: fly the evaluation episodes (the same code as
    ``python -m agents.evaluate``), log rms, PIV-ready share and crashes, and keep the best model
    on the PIV-ready share less half the crash fraction."""

    def __init__(
        self, config: TrainConfig, run_dir: Path, on_evaluation: Callable[[float, int], None] | None = None
    ) -> None:
        super().__init__()
        self.config = config
        self.run_dir = run_dir
        # called with (score, env steps) after each periodic evaluation (a sweep's pruning)
        self.on_evaluation = on_evaluation
        # the best score so far, kept across --resume (best_score.json beside best_model.zip)
        self.best = read_best_score(run_dir)
        self._last = 0
        self.eval_time_s = 0.0  # wall-clock spent in evaluations, left out of the throughput

    def _on_step(self) -> bool:
        if self.config.eval_freq and self.model.num_timesteps - self._last >= self.config.eval_freq:
            self._last = self.model.num_timesteps
            score = self.evaluate_now()
            if self.on_evaluation is not None:
                self.on_evaluation(score, int(self.model.num_timesteps))
        return True

    def evaluate_now(self) -> float:
        t0 = time.perf_counter()
        try:
            return self._evaluate()
        finally:
            self.eval_time_s += time.perf_counter() - t0

    def _evaluate(self) -> float:
        venv = self.model.get_vec_normalize_env()
        ev = evaluate(
            policy_factory(self.model, self.config),
            wind_speeds_mps=self.config.wind_speeds_mps,
            episodes=self.config.eval_episodes,
            duration_s=self.config.eval_duration_s,
            env_kwargs=self.config.env_kwargs,
            name="policy",
            progress=False,
        )
        sums = ev.summaries()
        piv = float(np.mean([s["piv_ready_share"] for s in sums]))
        crashes = sum(s["crashes"] for s in sums)
        score = evaluation_score(ev)
        self.logger.record("eval/piv_ready_share", piv)
        self.logger.record("eval/crashes", crashes)
        self.logger.record("eval/score", score)
        for axis, k in zip("xyz", range(3), strict=True):
            self.logger.record(f"eval/rms_{axis}_mm", float(np.mean([s["rms_mm"][k] for s in sums])))
        if score > self.best:
            self.best = score
            self.model.save(self.run_dir / "best_model.zip")
            if venv is not None:
                venv.save(str(self.run_dir / "best_model_vecnormalize.pkl"))
            best = {"score": score, "num_timesteps": int(self.model.num_timesteps)}
            (self.run_dir / BEST_SCORE_FILE).write_text(json.dumps(best, indent=2))
        return score


class ThroughputCallback(BaseCallback):
    """A progress bar over the run's env steps, with the training throughput beside it.

    The throughput counts the env steps this ``learn`` call made over its wall-clock time less
    the periodic evaluations' (``evaluator.eval_time_s``): collecting and learning, the figure
    ``config.json`` records as ``env_steps_per_s``. The bar's own rate includes the pauses for
    evaluation."""

    def __init__(
        self, total: int, evaluator: PivEvalCallback | None = None, max_wall_clock_s: float | None = None
    ) -> None:
        super().__init__()
        self.total = total
        self.evaluator = evaluator
        self.max_wall_clock_s = max_wall_clock_s
        self.bar = None
        self.start_steps = 0
        self.start_s = 0.0
        self._shown_s = 0.0

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.start_steps = int(self.model.num_timesteps)
        self.start_s = time.perf_counter()
        self.bar = tqdm(total=self.total, initial=self.start_steps, unit="step", desc="training")

    def stats(self) -> dict[str, float]:
        """Steps, wall-clock, evaluation time and env steps/s of this ``learn`` call so far."""
        wall = time.perf_counter() - self.start_s
        evaluating = self.evaluator.eval_time_s if self.evaluator is not None else 0.0
        steps = int(self.model.num_timesteps) - self.start_steps
        learning = max(wall - evaluating, 1e-9)
        return {
            "env_steps": steps,
            "wall_s": round(wall, 1),
            "evaluation_s": round(evaluating, 1),
            "env_steps_per_s": round(steps / learning, 1) if steps else 0.0,
        }

    def _on_step(self) -> bool:
        self.bar.update(self.model.num_timesteps - self.bar.n)
        now = time.perf_counter()
        if now - self._shown_s >= 1.0:
            self._shown_s = now
            self.bar.set_postfix_str(f"{self.stats()['env_steps_per_s']:,.0f} env steps/s learning", refresh=False)
        # a wall-clock budget: stop learning (SB3 ends learn() when a callback returns False)
        return self.max_wall_clock_s is None or now - self.start_s < self.max_wall_clock_s

    def _on_training_end(self) -> None:
        self.bar.set_postfix_str(f"{self.stats()['env_steps_per_s']:,.0f} env steps/s learning")
        self.bar.close()


# -- the run ---------------------------------------------------------------------------------------
def _build_model(config: TrainConfig, env: VecEnv, hp: dict[str, Any], tb_dir: Path | None) -> Any:
    import stable_baselines3 as sb3
    from stable_baselines3.common.noise import NormalActionNoise

    cls = getattr(sb3, config.algorithm)
    kwargs = {k: v for k, v in hp.items() if k not in _ZOO_ONLY_KEYS}
    kwargs["policy_kwargs"] = _policy_kwargs(hp.get("policy_kwargs"))
    if config.algorithm == "TD3" and hp.get("noise_type") == "normal":
        n = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), float(hp.get("noise_std", 0.1)) * np.ones(n))
    return cls(
        hp.get("policy", "MlpPolicy"),
        env,
        seed=config.seed,
        device="cpu",
        tensorboard_log=None if tb_dir is None else str(tb_dir),
        verbose=0,
        **kwargs,
    )


def usable_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def set_torch_threads(config: TrainConfig) -> int:
    """Set torch's intra-op threads as ``config`` says (default: the usable cores); returns them."""
    import torch

    threads = int(config.torch_threads or usable_cores())
    torch.set_num_threads(threads)
    return threads


def _resolved(config: TrainConfig) -> tuple[dict[str, Any], int, int]:
    hp = load_hyperparams(config.algorithm, config.hyperparams)
    n_envs = int(config.n_envs or hp.get("n_envs", 8))
    total = int(config.timesteps or hp.get("n_timesteps", 100_000))
    return hp, n_envs, total


def _write_config(
    run_dir: Path, config: TrainConfig, hp: dict[str, Any], n_envs: int, total: int, command: str | None
) -> None:
    import stable_baselines3
    import torch

    info = {
        "config": config.to_json(),
        "hyperparams": hp,
        "n_envs": n_envs,
        "timesteps": total,
        "torch_threads": torch.get_num_threads(),
        "cpu_cores": usable_cores(),
        "git_revision": git_revision(),
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
        },
        "command": command or f"agents.training.train({config!r})",
    }
    (run_dir / "config.json").write_text(json.dumps(info, indent=2, default=str))


def _learn(model: Any, config: TrainConfig, run_dir: Path, total: int, reset: bool, meter: ThroughputCallback) -> None:
    n_envs = model.get_env().num_envs
    ckpt = CheckpointCallback(
        save_freq=max(1, config.checkpoint_freq // n_envs) if config.checkpoint_freq else 10**12,
        save_path=str(run_dir / "checkpoints"),
        name_prefix="model",
        save_vecnormalize=True,
        save_replay_buffer=config.algorithm != "PPO",
    )
    remaining = max(0, total - model.num_timesteps)
    model.learn(
        remaining,
        callback=CallbackList([ckpt, meter.evaluator, meter]),
        reset_num_timesteps=reset,
        tb_log_name="tb",
    )


def _finish(model: Any, config: TrainConfig, run_dir: Path, evaluator: PivEvalCallback) -> list[Evaluation]:
    model.save(run_dir / "model.zip")
    venv = model.get_vec_normalize_env()
    if venv is not None:
        venv.save(str(run_dir / "vecnormalize.pkl"))
    if config.eval_freq:
        evaluator.evaluate_now()  # the final model competes for best too
    else:
        model.save(run_dir / "best_model.zip")
        if venv is not None:
            venv.save(str(run_dir / "best_model_vecnormalize.pkl"))
    from .policy import load_policy

    kwargs = {"wind_speeds_mps": config.wind_speeds_mps, "episodes": config.eval_episodes}
    kwargs |= {"duration_s": config.eval_duration_s, "env_kwargs": config.env_kwargs, "progress": False}
    import functools

    ev_policy = evaluate(functools.partial(load_policy, run_dir), name=f"{config.algorithm} (this run)", **kwargs)
    ev_base = evaluate(CascadeController, name="paper cascade", **kwargs)
    save_results([ev_base, ev_policy], run_dir)
    return [ev_base, ev_policy]


def train(
    config: TrainConfig, command: str | None = None, on_evaluation: Callable[[float, int], None] | None = None
) -> tuple[Path, list[Evaluation]]:
    """Train from scratch into ``config.out_dir``; returns the run directory and the final
    evaluations (baseline, policy). ``command``: the command line to record in the config.
    ``on_evaluation(score, env_steps)``: called after each periodic evaluation (an exception
    it raises, e.g. a sweep's pruning, ends the run there)."""
    run_dir = Path(config.out_dir)
    if (run_dir / "config.json").exists():
        raise ValueError(f"{run_dir} already holds a run; resume it or choose another out_dir")
    hp, n_envs, total = _resolved(config)
    model = build_model(config, tensorboard_dir=run_dir)  # bad env arguments fail here, before any folder
    run_dir.mkdir(parents=True, exist_ok=True)
    _write_config(run_dir, config, hp, n_envs, total, command)
    return run_dir, _learn_and_finish(model, config, run_dir, total, reset=True, on_evaluation=on_evaluation)


def build_model(config: TrainConfig, tensorboard_dir: Path | None = None) -> Any:
    """The untrained SB3 model of ``config`` on its training env (normalised as the
    hyperparameter file says; warm-started where ``init_from`` is set; torch's threads set), as
    :func:`train` builds it. ``tensorboard_dir``: where its logs go (None: none)."""
    set_torch_threads(config)
    hp, n_envs, _ = _resolved(config)
    env = make_train_env(config, n_envs)
    if hp.get("normalize", False):
        env = VecNormalize(env, norm_obs=True, norm_reward=config.algorithm == "PPO", gamma=hp.get("gamma", 0.99))
    model = _build_model(config, env, hp, tensorboard_dir)
    if config.init_from is not None:
        _warm_start(model, Path(config.init_from))
    return model


def _warm_start(model: Any, path: Path) -> None:
    """Load a saved model's weights into ``model`` and, if its normalisation statistics lie
    beside it (``<stem>_vecnormalize.pkl`` or ``vecnormalize.pkl``), those too."""
    import pickle

    try:
        model.set_parameters(str(path), exact_match=True, device="cpu")
    except Exception as exc:
        raise ValueError(f"cannot start from {str(path)!r}: {type(exc).__name__}: {exc}") from exc
    venv = model.get_vec_normalize_env()
    stats = normalisation_path(path)
    if venv is not None and stats is not None:
        with stats.open("rb") as f:
            saved = pickle.load(f)
        venv.obs_rms = saved.obs_rms
        venv.ret_rms = saved.ret_rms


def checkpoints(run_dir: Path) -> list[tuple[Path, int]]:
    """A run's ``model_<steps>_steps.zip`` checkpoints with their step counts, newest first."""
    found = []
    for p in (run_dir / "checkpoints").glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", p.name)
        if m:
            found.append((p, int(m.group(1))))
    return sorted(found, key=lambda c: c[1], reverse=True)


def latest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    """The newest ``model_<steps>_steps.zip`` of a run and its step count."""
    found = checkpoints(run_dir)
    return found[0] if found else None


def save_checkpoint(model: Any, run_dir: Path) -> Path:
    """Save ``model`` (with its normalisation and replay buffer) as a checkpoint of ``run_dir``
    named as :class:`CheckpointCallback` names them, so that :func:`resume` finds it."""
    steps = int(model.num_timesteps)
    folder = run_dir / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"model_{steps}_steps.zip"
    model.save(path)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        venv.save(str(folder / f"model_vecnormalize_{steps}_steps.pkl"))
    if hasattr(model, "save_replay_buffer") and getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(folder / f"model_replay_buffer_{steps}_steps.pkl")
    return path


def resume(run_dir: str | Path, timesteps: int | None = None) -> tuple[Path, list[Evaluation]]:
    """Continue an interrupted run from its newest checkpoint up to its total (or
    ``timesteps``)."""
    import stable_baselines3 as sb3

    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if not cfg_path.exists():
        raise ValueError(f"{run_dir} holds no run (no config.json)")
    info = json.loads(cfg_path.read_text())
    c = info["config"]
    c["wind_speeds_mps"] = tuple(c["wind_speeds_mps"])
    config = TrainConfig(**c)
    total = int(timesteps or info["timesteps"])
    set_torch_threads(config)
    found = checkpoints(run_dir)
    if not found:
        raise ValueError(f"{run_dir} has no checkpoint to resume from")
    normalized = bool(info.get("hyperparams", {}).get("normalize", False))
    problems = []
    for path, steps in found:  # the newest that loads whole
        stats = path.with_name(f"model_vecnormalize_{steps}_steps.pkl")
        if normalized and not stats.exists():
            problems.append(f"{path.name}: its normalisation statistics ({stats.name}) are missing")
            continue
        env = make_train_env(config, int(info["n_envs"]))
        try:
            if normalized:
                env = VecNormalize.load(str(stats), env)
            model = getattr(sb3, config.algorithm).load(path, env=env, device="cpu", tensorboard_log=str(run_dir))
        except Exception as exc:  # a truncated or damaged checkpoint
            env.close()
            problems.append(f"{path.name}: {type(exc).__name__}: {exc}")
            continue
        break
    else:
        raise ValueError(f"no checkpoint of {run_dir} loads: " + "; ".join(problems))
    for problem in problems:
        print(f"warning: skipped checkpoint {problem}", file=sys.stderr)
    buffer = path.with_name(f"model_replay_buffer_{steps}_steps.pkl")
    if buffer.exists() and hasattr(model, "load_replay_buffer"):
        model.load_replay_buffer(buffer)
    return run_dir, _learn_and_finish(model, config, run_dir, total, reset=False)


def _learn_and_finish(
    model: Any,
    config: TrainConfig,
    run_dir: Path,
    total: int,
    reset: bool,
    on_evaluation: Callable[[float, int], None] | None = None,
) -> list[Evaluation]:
    """Train up to ``total`` steps, save and evaluate, and record the session's wall-clock time
    and throughput in ``config.json``."""
    t0 = time.perf_counter()
    meter = ThroughputCallback(total, PivEvalCallback(config, run_dir, on_evaluation), config.max_wall_clock_s)
    try:
        _learn(model, config, run_dir, total, reset, meter)
    except KeyboardInterrupt:
        checkpoint = save_checkpoint(model, run_dir)
        _record_session(run_dir, time.perf_counter() - t0, meter)
        raise TrainingInterrupted(run_dir, checkpoint) from None
    learned = meter.stats() if meter.bar is not None else None
    evals = _finish(model, config, run_dir, meter.evaluator)
    _record_session(run_dir, time.perf_counter() - t0, meter, learned)
    return evals


def _record_session(
    run_dir: Path, seconds: float, meter: ThroughputCallback, learned: dict[str, float] | None = None
) -> None:
    """Append a training session (a ``train`` or a ``resume``) to ``config.json``: its whole
    wall-clock (``wall_clock_s``, with the final evaluation) and, under ``sessions``, its env
    steps, learning and evaluation times and throughput; ``env_steps_per_s`` is the latest
    session's (collecting and learning, the periodic evaluations left out)."""
    if learned is None:
        learned = meter.stats() if meter.bar is not None else {"env_steps": 0, "env_steps_per_s": 0.0}
    cfg_path = run_dir / "config.json"
    info = json.loads(cfg_path.read_text())
    info.setdefault("wall_clock_s", []).append(round(seconds, 1))
    info.setdefault("sessions", []).append(learned)
    info["env_steps_per_s"] = learned["env_steps_per_s"]
    cfg_path.write_text(json.dumps(info, indent=2, default=str))


def report(evals: list[Evaluation]) -> str:
    """The final comparison table."""
    return format_table(evals)
