"""A policy file format that loads without running code from the file.

An SB3 model archive (``.zip``) and a ``VecNormalize`` pickle are unpickled when loaded, and
unpickling runs whatever code the file's author put in it: load them only from yourself or
people you trust. The project's own policies ship as two plain files instead:

* ``policy.pt``: the policy network's weights, a ``state_dict`` of tensors, read with
  ``torch.load(weights_only=True)`` (tensors and containers only, no code);
* ``policy.json``: everything else as data: the algorithm and policy class (from a fixed list),
  the network's constructor arguments (activation functions by name, from ``torch.nn``), the
  observation and action spaces, the observation normalisation (mean, variance, clip, epsilon)
  and how the policy flies (residual on the cascade, its scale).

:func:`export_policy` writes them from a trained SB3 model; :func:`load_portable` rebuilds the
policy network from the classes named in the JSON and the weights.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "delfly-gym-policy/1"
WEIGHTS_FILE = "policy.pt"
SPEC_FILE = "policy.json"
# the SB3 policy classes a portable file may name, by algorithm
_POLICY_CLASSES = {
    "ActorCriticPolicy": "stable_baselines3.common.policies",
    "SACPolicy": "stable_baselines3.sac.policies",
    "TD3Policy": "stable_baselines3.td3.policies",
}
# constructor arguments that are not part of the network (rebuilt or irrelevant for inference)
_SKIPPED = ("observation_space", "action_space", "lr_schedule", "optimizer_class", "optimizer_kwargs")


class PortableFormatError(ValueError):
    """A portable policy that is incomplete, inconsistent or names something not allowed."""


def _box(space: Any) -> dict[str, Any]:
    return {
        "shape": list(space.shape),
        "low": np.asarray(space.low, dtype=np.float64).ravel().tolist(),
        "high": np.asarray(space.high, dtype=np.float64).ravel().tolist(),
    }


def _encode(name: str, value: Any) -> Any:
    import torch

    if isinstance(value, type) and issubclass(value, torch.nn.Module):
        if getattr(torch.nn, value.__name__, None) is not value:
            raise PortableFormatError(f"the policy's {name!r} ({value!r}) is not a torch.nn module")
        return {"torch.nn": value.__name__}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_encode(name, v) for v in value]
    if isinstance(value, dict):
        return {str(k): _encode(name, v) for k, v in value.items()}
    raise PortableFormatError(f"cannot write the policy's {name!r} ({value!r}) as data")


def _decode(value: Any) -> Any:
    import torch

    if isinstance(value, dict) and set(value) == {"torch.nn"}:
        cls = getattr(torch.nn, str(value["torch.nn"]), None)
        if not (isinstance(cls, type) and issubclass(cls, torch.nn.Module)):
            raise PortableFormatError(f"{value['torch.nn']!r} is not a torch.nn module")
        return cls
    if isinstance(value, list):
        return [_decode(v) for v in value]
    if isinstance(value, dict):
        return {k: _decode(v) for k, v in value.items()}
    return value


def export_policy(
    model: Any,
    dest: str | Path,
    normalisation: tuple[np.ndarray, np.ndarray, float, float] | None = None,
    flying: dict[str, Any] | None = None,
) -> Path:
    """Write ``model``'s policy (an SB3 algorithm instance) as ``policy.pt`` + ``policy.json``
    into ``dest``; ``normalisation`` = (mean, var, clip_obs, epsilon) of its observations;
    ``flying``: how it flies (``{"residual": True, "residual_scale": 0.2}``, and
    ``"residual_base_gains"`` where its base is another cascade than the paper's,
    ``"residual_base": "trim"`` where it is the trim alone). Returns ``dest``.

    Raises:
        PortableFormatError: the policy has parts that are not plain data (a custom feature
            extractor or activation).
    """
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    name = type(policy).__name__
    if name not in _POLICY_CLASSES:
        raise PortableFormatError(f"policy class {name} is not one of {sorted(_POLICY_CLASSES)}")
    params = policy._get_constructor_parameters()
    if params.get("features_extractor_class", FlattenExtractor) is not FlattenExtractor:
        raise PortableFormatError("only the default FlattenExtractor can be written")
    if params.get("features_extractor_kwargs"):
        raise PortableFormatError("features_extractor_kwargs cannot be written")
    kwargs = {
        k: _encode(k, v)
        for k, v in params.items()
        if k not in _SKIPPED and k not in ("features_extractor_class", "features_extractor_kwargs")
    }
    spec: dict[str, Any] = {
        "format": FORMAT,
        "algorithm": type(model).__name__,
        "policy_class": name,
        "policy_kwargs": kwargs,
        "observation_space": _box(policy.observation_space),
        "action_space": _box(policy.action_space),
        "normalisation": None,
        "flying": dict(flying or {}),
    }
    if normalisation is not None:
        mean, var, clip, eps = normalisation
        spec["normalisation"] = {
            "mean": np.asarray(mean, dtype=np.float64).tolist(),
            "var": np.asarray(var, dtype=np.float64).tolist(),
            "clip_obs": float(clip),
            "epsilon": float(eps),
        }
    out = Path(dest)
    out.mkdir(parents=True, exist_ok=True)
    torch.save({k: v.detach().cpu() for k, v in policy.state_dict().items()}, out / WEIGHTS_FILE)
    (out / SPEC_FILE).write_text(json.dumps(spec, indent=2, allow_nan=False))
    return out


def is_portable(path: str | Path) -> bool:
    """Whether ``path`` is a directory holding a portable policy (or its ``policy.json``)."""
    p = Path(path)
    d = p.parent if p.name == SPEC_FILE else p
    return (d / SPEC_FILE).is_file() and (d / WEIGHTS_FILE).is_file()


def load_portable(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """The policy network (an SB3 ``BasePolicy`` in evaluation mode, with SB3's ``predict``)
    and the spec of a portable policy in directory ``path`` (or at its ``policy.json``). Runs
    no code from the files.

    Raises:
        PortableFormatError: a file is missing, unreadable or inconsistent; the message says which.
    """
    import importlib

    import torch
    from gymnasium import spaces

    p = Path(path)
    d = p.parent if p.name == SPEC_FILE else p
    try:
        spec = json.loads((d / SPEC_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise PortableFormatError(f"could not read {str(d / SPEC_FILE)!r}: {exc}") from exc
    if not isinstance(spec, dict) or spec.get("format") != FORMAT:
        raise PortableFormatError(f"{str(d / SPEC_FILE)!r} is not a {FORMAT} file")
    try:
        module = _POLICY_CLASSES[spec["policy_class"]]
        cls = getattr(importlib.import_module(module), spec["policy_class"])
        boxes = [
            spaces.Box(
                np.array(s["low"], dtype=np.float32).reshape(s["shape"]),
                np.array(s["high"], dtype=np.float32).reshape(s["shape"]),
                dtype=np.float32,
            )
            for s in (spec["observation_space"], spec["action_space"])
        ]
        policy = cls(boxes[0], boxes[1], lambda _: 0.0, **_decode(spec["policy_kwargs"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise PortableFormatError(f"{str(d / SPEC_FILE)!r} does not describe a policy: {exc!r}") from exc
    try:
        weights = torch.load(d / WEIGHTS_FILE, map_location="cpu", weights_only=True)
        policy.load_state_dict(weights)
    except Exception as exc:  # unreadable, truncated, or weights of another network
        raise PortableFormatError(f"could not load the weights {str(d / WEIGHTS_FILE)!r}: {exc}") from exc
    policy.set_training_mode(False)
    return policy, spec


def export_run(source: str | Path, dest: str | Path) -> Path:
    """A portable policy from a model archive or a run directory of ``train.py`` (its best
    model, else its final one, with the normalisation and the residual setting of the run).
    Unpickles the archive: only for your own runs or trusted files."""
    import pickle

    from .policy import PolicyLoadError, _algorithm_class, normalisation_path, run_config_path, run_model_path

    src = Path(source)
    if src.is_dir():
        src = run_model_path(src)
    if not src.is_file():
        raise PolicyLoadError(f"no model archive at {str(src)!r}")
    config: dict[str, Any] = {}
    cfg_path = run_config_path(src)
    if cfg_path is not None:
        config = json.loads(cfg_path.read_text()).get("config", {})
    model = _algorithm_class(config.get("algorithm", "PPO")).load(src, device="cpu")
    normalisation = None
    stats = normalisation_path(src)
    if stats is not None:
        with stats.open("rb") as f:
            vn = pickle.load(f)
        normalisation = (vn.obs_rms.mean, vn.obs_rms.var, vn.clip_obs, vn.epsilon)
    flying = {"residual": bool(config.get("residual")), "residual_scale": float(config.get("residual_scale", 0.2))}
    if config.get("residual_base_gains") is not None:
        flying["residual_base_gains"] = config["residual_base_gains"]
    if config.get("residual_base", "cascade") != "cascade":
        flying["residual_base"] = config["residual_base"]
    return export_policy(model, dest, normalisation, flying)


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m agents.portable",
        description="Write a model archive or train.py run as a portable policy (policy.json + policy.pt).",
    )
    parser.add_argument("source", help="a model .zip or a train.py run directory (your own: it is unpickled)")
    parser.add_argument("dest", help="the directory to write policy.json and policy.pt into")
    args = parser.parse_args(argv)
    print(export_run(args.source, args.dest))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
