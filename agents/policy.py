"""Learned controllers behind the same interface as the baseline: ``reset()`` and SB3's
``predict(observation, state, episode_start, deterministic)``."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .portable import SPEC_FILE, PortableFormatError, is_portable, load_portable
from .residual import BaseGains, CorrectionHold, base_controller, check_base, check_base_gains, combine

ALGORITHMS = ("PPO", "SAC", "TD3", "A2C", "DDPG")
MODELS_DIR = Path(__file__).parent / "models"
"""The shipped pretrained policies, one directory each (portable policy, config, card)."""
SHIPPED_POLICY = "ppo_residual"
"""The default shipped policy."""


class PolicyLoadError(ValueError):
    """A model file that is missing, not an SB3 archive, or not loadable."""


class SB3Policy:
    """A trained Stable-Baselines3 model flying the plain env.

    Args:
        model: the SB3 algorithm instance.
        obs_rms: optional ``VecNormalize`` observation statistics (``mean``, ``var``) with
            ``clip_obs`` and ``epsilon``; observations are normalised the same way as in training.
        name: a label for reports.
    """

    def __init__(
        self,
        model: Any,
        obs_mean: np.ndarray | None = None,
        obs_var: np.ndarray | None = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str = "policy",
    ) -> None:
        self.model = model
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self.obs_var = None if obs_var is None else np.asarray(obs_var, dtype=np.float64)
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.name = name

    def reset(self) -> None:
        """Nothing to forget: a feed-forward policy."""

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        if self.obs_mean is None:
            return obs.astype(np.float32)
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` on the (normalised) observation."""
        return self.model.predict(
            self.normalize(observation), state=state, episode_start=episode_start, deterministic=deterministic
        )


class ResidualPolicy:
    """A residual policy flying the plain env: a base (a cascade, the paper's or one with
    ``base_gains`` per tunnel speed; or, ``base="trim"``, each episode's trim action) plus the
    learned correction ``clip(a_base + scale * a_policy, -1, 1)``, held while the link is
    silent (see :mod:`agents.residual`)."""

    def __init__(
        self,
        policy: SB3Policy,
        env: Any,
        scale: float,
        base_gains: BaseGains | None = None,
        base: str = "cascade",
    ) -> None:
        self.policy = policy
        self.base = base_controller(env, base_gains, base)
        self.base_kind = base
        self.base_gains = base_gains
        self.scale = float(scale)
        self.name = policy.name
        self.hold = CorrectionHold(self.base.stale_after_s)

    def reset(self) -> None:
        self.base.reset()
        self.policy.reset()
        self.hold.reset()

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        base, _ = self.base.predict(observation, episode_start=episode_start)
        correction, state = self.policy.predict(observation, state, episode_start, deterministic)
        if episode_start is not None:
            self.hold.reset(np.asarray(episode_start, dtype=bool).reshape(-1))
        return combine(base, self.hold(observation, correction), self.scale), state


def _algorithm_class(name: str) -> Any:
    import stable_baselines3

    return getattr(stable_baselines3, name)


def normalisation_path(model_path: Path) -> Path | None:
    """The ``VecNormalize`` statistics saved beside a model archive ``X.zip``:
    ``X_vecnormalize.pkl``, else (a checkpoint ``P_N_steps.zip`` of SB3's
    ``CheckpointCallback``) ``P_vecnormalize_N_steps.pkl``, else ``vecnormalize.pkl``, else
    ``X/vecnormalize.pkl`` (rl-zoo3's layout: ``ENV_ID.zip`` beside the folder ``ENV_ID/``),
    else None."""
    candidates = [model_path.with_name(f"{model_path.stem}_vecnormalize.pkl")]
    checkpoint = re.fullmatch(r"(.+)_(\d+)_steps", model_path.stem)
    if checkpoint:
        candidates.append(model_path.with_name(f"{checkpoint[1]}_vecnormalize_{checkpoint[2]}_steps.pkl"))
    candidates += [model_path.with_name("vecnormalize.pkl"), model_path.with_name(model_path.stem) / "vecnormalize.pkl"]
    for stats in candidates:
        if stats.exists():
            return stats
    # rl-zoo3's run folder: ENV_ID_1/{ENV_ID.zip, best_model.zip, ENV_ID/vecnormalize.pkl}
    nested = [d / "vecnormalize.pkl" for d in model_path.parent.iterdir() if d.is_dir() and (d / "config.yml").exists()]
    nested = [f for f in nested if f.exists()]
    return nested[0] if len(nested) == 1 else None


def run_model_path(run_dir: Path) -> Path:
    """The archive a run directory stands for: its best model, else its final one, else (a run
    interrupted before either) its newest checkpoint; the final model's path where none exists."""
    for name in ("best_model.zip", "model.zip"):
        if (run_dir / name).exists():
            return run_dir / name
    steps = []
    for ckpt in (run_dir / "checkpoints").glob("*_steps.zip"):
        m = re.fullmatch(r".+_(\d+)_steps", ckpt.stem)
        if m and zipfile.is_zipfile(ckpt):  # a checkpoint cut short by a kill is skipped
            steps.append((int(m[1]), ckpt))
    return max(steps)[1] if steps else run_dir / "model.zip"


def run_config_path(model_path: Path) -> Path | None:
    """The ``config.json`` of the train.py run an archive belongs to: beside it, or one folder
    up for a checkpoint in the run's ``checkpoints/``; None where there is none."""
    for folder in (model_path.parent, model_path.parent.parent if model_path.parent.name == "checkpoints" else None):
        if folder is not None and (folder / "config.json").is_file():
            return folder / "config.json"
    return None


def _controller(policy: SB3Policy, env: Any, flying: dict[str, Any], where: Path) -> SB3Policy | ResidualPolicy:
    """The controller of a loaded network: alone, or residual on its base cascade, as ``flying``
    (a run config or a portable policy's ``flying``) says."""
    residual = bool(flying.get("residual"))
    scale = float(flying.get("residual_scale", 0.2))
    try:
        base_gains = check_base_gains(flying.get("residual_base_gains"))
        base = check_base(flying.get("residual_base", "cascade"), base_gains)
    except ValueError as exc:
        raise PolicyLoadError(f"{str(where)!r}: {exc}") from exc
    space = getattr(env, "single_observation_space", None) or getattr(env, "observation_space", None)
    if env is not None and policy.model.observation_space.shape != space.shape:
        raise PolicyLoadError(
            f"{str(where)!r} expects observations of shape {policy.model.observation_space.shape}, "
            f"the env gives {space.shape}"
        )
    actions = getattr(env, "single_action_space", None) or getattr(env, "action_space", None)
    if env is not None and policy.model.action_space.shape != actions.shape:
        raise PolicyLoadError(
            f"{str(where)!r} gives actions of shape {policy.model.action_space.shape}, the env takes {actions.shape}"
        )
    if not residual:
        return policy
    if env is None:
        raise PolicyLoadError(f"{str(where)!r} is a residual policy on the cascade baseline: pass the env it flies")
    return ResidualPolicy(policy, env, scale, base_gains, base)


def load_policy(path: str | Path, env: Any = None, algorithm: str | None = None) -> SB3Policy | ResidualPolicy:
    """Load a saved policy as a controller for ``env``.

    ``path`` is a portable policy (a directory with ``policy.json`` and ``policy.pt``, see
    :mod:`agents.portable`: loads without running code from the files; the shipped policies
    are such), an SB3 model archive (``.zip``), or a run directory of ``train.py`` (then its
    best model, else its final one). Beside an archive ``X.zip``, ``X_vecnormalize.pkl`` or
    ``vecnormalize.pkl`` hold the observation normalisation, and a ``config.json`` written by
    ``train.py`` names the algorithm and whether the policy is a residual on the cascade
    baseline (which then needs ``env``). Otherwise the algorithm is ``algorithm`` or tried in
    the order of :data:`ALGORITHMS`.

    **An SB3 archive and a normalisation pickle run code from the file when loaded** (they are
    unpickled): load them only from yourself or people you trust; pass others' policies as
    portable files (``python -m agents.portable RUN_DIR DEST`` writes one from a run).

    Raises:
        PolicyLoadError: the file is missing, not a zip archive, or no algorithm loads it; the
            message says which and why.
    """
    p = Path(path)
    if is_portable(p):
        try:
            network, spec = load_portable(p)
        except PortableFormatError as exc:
            raise PolicyLoadError(str(exc)) from exc
        d = p.parent if p.name == SPEC_FILE else p
        norm = spec.get("normalisation") or {}
        policy = SB3Policy(
            network,
            norm.get("mean"),
            norm.get("var"),
            norm.get("clip_obs", 10.0),
            norm.get("epsilon", 1e-8),
            name=d.name,
        )
        return _controller(policy, env, spec.get("flying", {}), d)
    if p.is_dir():
        p = run_model_path(p)
    if not p.exists():
        raise PolicyLoadError(f"no model file at {str(p)!r}")
    if not zipfile.is_zipfile(p):
        raise PolicyLoadError(f"{str(p)!r} is not a Stable-Baselines3 model archive (not a zip file; corrupt?)")
    config: dict[str, Any] = {}
    cfg_path = run_config_path(p)
    if cfg_path is not None:
        try:
            data = json.loads(cfg_path.read_text())
        except (OSError, ValueError) as exc:
            raise PolicyLoadError(f"could not read {str(cfg_path)!r}: {exc}") from exc
        config = data.get("config", {}) if isinstance(data, dict) else None
        if not isinstance(config, dict):
            raise PolicyLoadError(f"{str(cfg_path)!r} is not a train.py config (a JSON object with a 'config' object)")
    algorithm = algorithm or config.get("algorithm")
    names = (algorithm,) if algorithm else ALGORITHMS
    errors = []
    model = None
    for name in names:
        try:
            model = _algorithm_class(name).load(p, device="cpu")
            break
        except Exception as exc:
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
    if model is None:
        reasons = {e.split(": ", 1)[1] for e in errors}
        why = reasons.pop() if len(reasons) == 1 else "; ".join(errors)  # the same reason once
        raise PolicyLoadError(f"could not load {str(p)!r} as an SB3 model ({why})")
    obs_mean = obs_var = None
    clip_obs, eps = 10.0, 1e-8
    stats = normalisation_path(p)
    if stats is not None:
        import pickle

        try:
            with stats.open("rb") as f:
                vn = pickle.load(f)
            obs_mean, obs_var = vn.obs_rms.mean, vn.obs_rms.var
            clip_obs, eps = vn.clip_obs, vn.epsilon
        except Exception as exc:
            raise PolicyLoadError(f"could not read the normalisation statistics {str(stats)!r}: {exc}") from exc
    elif cfg_path is not None and bool((data.get("hyperparams") or {}).get("normalize")):
        raise PolicyLoadError(
            f"{str(p)!r} was trained on normalised observations ({str(cfg_path)!r} says normalize: true) but its "
            f"statistics are missing (looked for {p.stem}_vecnormalize.pkl, vecnormalize.pkl and, for a checkpoint, "
            "its _vecnormalize_<steps>_steps.pkl beside it)"
        )
    policy = SB3Policy(
        model, obs_mean, obs_var, clip_obs, eps, name=p.parent.name if p.stem in ("model", "best_model") else p.stem
    )
    return _controller(policy, env, config, p)


def shipped_policies() -> list[str]:
    """Names of the pretrained policies shipped in ``agents/models``."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(d.name for d in MODELS_DIR.iterdir() if is_portable(d))


def shipped_policy_path(name: str = SHIPPED_POLICY) -> Path:
    """The directory of a shipped policy (see its ``MODEL_CARD.md``).

    Raises:
        PolicyLoadError: no shipped policy has that name.
    """
    path = MODELS_DIR / name
    if not is_portable(path):
        raise PolicyLoadError(f"no shipped policy named {name!r}; shipped: {shipped_policies()}")
    return path


def load_shipped_policy(env: Any, name: str = SHIPPED_POLICY) -> SB3Policy | ResidualPolicy:
    """A shipped pretrained policy as a controller for ``env`` (same interface as the baseline)."""
    return load_policy(shipped_policy_path(name), env)
