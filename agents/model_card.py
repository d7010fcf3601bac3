"""Ship a trained policy: copy it into ``agents/models/<name>``, evaluate it beside the
paper's cascade and the tuned cascade (nominal and domain-randomised airframes), and write its
model card from the measured figures.

    python -m agents.model_card runs/ppo_residual_mix --name ppo_residual
    python -m agents.model_card --name ppo_residual --card-only   # rewrite the card only
    python -m agents.model_card --name ppo_residual --reevaluate  # measure it again on the current plant

The card (``MODEL_CARD.md``) gives the training command, seed, steps, wall-clock time and
versions from the run's ``config.json``, and the evaluation tables as measured here; the
evaluations go to ``evaluation.json`` (nominal), ``evaluation_randomized.json`` and
``evaluation_stress.json`` (tracking outages of 2 and 5 s, sensor noise x3, turbulence x2, link
latency x2) beside it,
the figures (error traces of the same flight, comparison bars) to ``--figures``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from baselines import CascadeController, tuned_cascade
from delfly_gym.evaluation import (
    DEFAULT_DURATION_S,
    DEFAULT_SETTLE_S,
    EVALUATION_SEED,
    PAPER_SPEEDS_MPS,
    Evaluation,
    evaluate,
    format_comparison,
    format_table,
    json_ready,
)

from .policy import MODELS_DIR, PolicyLoadError, load_policy
from .portable import export_run, is_portable

RANDOMIZATION_SCALE = 1.0
#: the robustness checks of the card: (label, evaluate() options, env settings, turbulence scale)
STRESS_CONDITIONS: tuple[tuple[str, dict[str, Any], dict[str, Any], float | None], ...] = (
    ("tracking outage 2 s", {"tracking_outage_s": 2.0}, {}, None),
    ("tracking outage 5 s", {"tracking_outage_s": 5.0}, {}, None),
    ("sensor noise x3", {}, {"sensor_noise": 3.0}, None),
    ("turbulence x2", {}, {}, 2.0),
    ("link latency x2", {}, {"link_latency_scale": 2.0}, None),
)


def install(run_dir: Path, dest: Path, use_final: bool = False) -> Path:
    """Write a run's best (or final) model with its normalisation as a portable policy
    (:mod:`agents.portable`: loads without unpickling) into ``dest``, with the run's config."""
    stem = "model" if use_final else "best_model"
    model = run_dir / f"{stem}.zip"
    if not model.exists():
        raise PolicyLoadError(f"{run_dir} has no {model.name}")
    dest.mkdir(parents=True, exist_ok=True)
    export_run(model, dest)
    info = json.loads((run_dir / "config.json").read_text())
    info["shipped_from"] = {"run_dir": str(run_dir), "model": model.name}
    (dest / "config.json").write_text(json.dumps(info, indent=2, default=str))
    return dest


def controllers(dest: Path, name: str) -> list[tuple[str, Any]]:
    """(name, factory) of the card's three controllers: both cascades and the installed policy."""
    import functools

    return [
        ("paper cascade", CascadeController),
        ("tuned cascade", tuned_cascade),
        (name, functools.partial(load_policy, dest)),
    ]


def evaluate_all(dest: Path, name: str, episodes: int, workers: int, randomize: float) -> list[Evaluation]:
    """The paper's cascade, the tuned cascade and the shipped policy on the same seeded flights."""
    env_kwargs = {"domain_randomization": randomize} if randomize else {}
    common: dict[str, Any] = {
        "wind_speeds_mps": PAPER_SPEEDS_MPS,
        "episodes": episodes,
        "seed": EVALUATION_SEED,
        "settle_s": DEFAULT_SETTLE_S,
        "duration_s": DEFAULT_DURATION_S,
        "env_kwargs": env_kwargs,
        "workers": workers,
    }
    return [evaluate(factory, name=who, **common) for who, factory in controllers(dest, name)]


def evaluate_stress(dest: Path, name: str, episodes: int, workers: int) -> dict[str, list[Evaluation]]:
    """The three controllers on the same seeded flights under each of :data:`STRESS_CONDITIONS`
    (nominal airframes)."""
    from .evaluate import evaluate_in_conditions

    flights: dict[str, Any] = {"episodes": episodes, "seed": EVALUATION_SEED, "settle_s": DEFAULT_SETTLE_S}
    flights |= {"duration_s": DEFAULT_DURATION_S, "workers": workers, "progress": False}
    out = {}
    for label, options, env_kwargs, turbulence in STRESS_CONDITIONS:
        out[label] = [
            evaluate_in_conditions(factory, who, PAPER_SPEEDS_MPS, env_kwargs, turbulence, {**flights, **options})
            for who, factory in controllers(dest, name)
        ]
    return out


def stress_table(stress: dict[str, list[Evaluation]]) -> str:
    """Per condition and speed: each controller's PIV-ready share and the share of its flights
    that stayed in the test section (no crash)."""
    names = [e.name for e in next(iter(stress.values()))]
    head = f"| condition | V_W m/s | PIV-ready %: {' / '.join(names)} | stayed in the section: {' / '.join(names)} |"
    lines = [head, "|---|---|---|---|"]
    for label, evals in stress.items():
        rows = [e.summaries() for e in evals]
        for k, s0 in enumerate(rows[0]):
            piv = " / ".join(f"{100 * r[k]['piv_ready_share']:.1f}" for r in rows)
            stayed = " / ".join(f"{r[k]['episodes'] - r[k]['crashes']}/{r[k]['episodes']}" for r in rows)
            lines.append(f"| {label} | {s0['wind_speed_mps']:.1f} | {piv} | {stayed} |")
    return "\n".join(lines)


def _fmt_seconds(s: float) -> str:
    return f"{s / 60:.0f} min" if s >= 90 else f"{s:.0f} s"


def _stages(info: dict[str, Any]) -> list[dict[str, Any]]:
    """The run and the runs it was warm-started from (``init_from``), first stage first."""
    chain = [info]
    while chain[0]["config"].get("init_from"):
        parent = Path(chain[0]["config"]["init_from"]).parent / "config.json"
        if not parent.exists() or len(chain) > 10:
            break
        chain.insert(0, json.loads(parent.read_text()))
    return chain


def _stage_lines(info: dict[str, Any]) -> list[str]:
    stages = _stages(info)
    out = []
    for k, st in enumerate(stages):
        c = st["config"]
        speeds = ", ".join(f"{v:g}" for v in c["wind_speeds_mps"])
        wall = " + ".join(_fmt_seconds(w) for w in st.get("wall_clock_s", [])) or "not recorded"
        head = f"- Stage {k + 1} of {len(stages)}: " if len(stages) > 1 else "- "
        out.append(f"{head}`{st.get('command', 'python train.py')}`")
        out.append(
            f"  (seed {c['seed']}, {st['timesteps']:,} env steps, {st['n_envs']} sub-envs of the native vector env, "
            f"tunnel speeds {speeds} m/s mixed, {c['episode_duration_s']:g} s episodes, throttle-smoothing weight "
            f"{c.get('throttle_smoothing', 0.0):g}"
            + (f", domain randomisation {c['env_kwargs']['domain_randomization']:g}" if c.get("env_kwargs") else "")
            + (f", warm-started from `{c['init_from']}`" if c.get("init_from") else "")
            + f"; {wall}; git revision {st.get('git_revision', 'unknown')})"
        )
    return out


def _throttle_caveats(evaluations: list[Evaluation], limit: float = 1.5) -> list[str]:
    """A line per speed where the policy's throttle std exceeds ``limit`` x the paper's cascade's."""
    base = {s["wind_speed_mps"]: s for s in evaluations[0].summaries()}
    out = []
    for s in evaluations[-1].summaries():
        b = base.get(s["wind_speed_mps"])
        if b and b["throttle_std_pct"] > 0 and s["throttle_std_pct"] > limit * b["throttle_std_pct"]:
            out.append(
                f"- On domain-randomised airframes at {s['wind_speed_mps']:.1f} m/s its throttle std is "
                f"{s['throttle_std_pct']:.2f} %, {s['throttle_std_pct'] / b['throttle_std_pct']:.1f}x the paper's "
                f"cascade's ({b['throttle_std_pct']:.2f} %, which crashed in {b['crashes']} of {b['episodes']} of "
                "those flights)."
            )
    return out


def card_text(
    name: str,
    info: dict[str, Any],
    nominal: list[Evaluation],
    randomized: list[Evaluation],
    stress: dict[str, list[Evaluation]] | None = None,
) -> str:
    """The model card (markdown) from the run's config and the measured evaluations."""
    c = info["config"]
    hp = info.get("hyperparams", {})
    ev = nominal[0].settings
    lines = [
        f"# Model card: `{name}`",
        "",
        f"A {c['algorithm']} policy for `DelFly-PositionHold-v0`"
        + (
            f" on the whole action, centred on each episode's trim (the trim pitch, zero heading and the trim "
            f"throttle at the start voltage, `agents.residual.TrimBase`): it commands the trim plus up to "
            f"{c['residual_scale']:g} action units, with no controller beneath it."
            if c.get("residual") and c.get("residual_base") == "trim"
            else f" in residual mode: it adds a correction bounded by {c['residual_scale']:g} (action units) to the "
            + (
                "tuned cascade's action (the gain table of `baselines/data/tuned_gains.json` at training time, "
                "recorded in `policy.json`)"
                if c.get("residual_base_gains")
                else "paper's cascade controller's action"
            )
            + ", and holds its last fresh correction while the tracking link is silent (`agents/residual.py`)."
            if c.get("residual")
            else ", flying the whole action."
        ),
        "",
        "Load it with `agents.load_shipped_policy(env)` (or `agents.load_policy(path, env)`); it has the "
        "baseline's `reset()` / `predict(...)`, normalisation and residual wrapper inside. Evaluate it with "
        "`python -m agents.evaluate` (the default compares it with both cascades).",
        "",
        "## Training",
        "",
        *_stage_lines(info),
        f"- Wall-clock in all: {_fmt_seconds(sum(sum(i.get('wall_clock_s', [])) for i in _stages(info)))} on the "
        "2-core development machine (no GPU)"
        + (f"; {info['wall_clock_note']}" if info.get("wall_clock_note") else "")
        + ".",
        "- Shipped model: "
        + (
            "the run's `best_model.zip` (best periodic evaluation on the PIV-ready share less half the crash fraction)."
            if info.get("shipped_from", {}).get("model") == "best_model.zip"
            else "the run's final `model.zip`."
        )
        + " It ships as a portable policy (`policy.json` + `policy.pt`), which loads without unpickling"
        " (an SB3 `.zip` or `vecnormalize.pkl` runs its author's code when loaded: take those only from"
        " people you trust).",
        "- Versions: " + ", ".join(f"{k} {v}" for k, v in info.get("versions", {}).items()) + ".",
        "- Hyperparameters (`agents/hyperparams/ppo.yml` plus overrides): "
        + ", ".join(f"{k}={v}" for k, v in hp.items() if k not in ("n_envs", "n_timesteps"))
        + ".",
        "",
        "## Evaluation",
        "",
        f"`python -m agents.model_card` ran the evaluation of `python -m agents.evaluate`: {ev['episodes']} "
        f"episodes per speed, seeds {ev['seed']}..{ev['seed'] + ev['episodes'] - 1} (disjoint from training "
        f"and tuning seeds), {ev['settle_s']:g} s settling then {ev['duration_s']:g} s scored, every disturbance "
        "on. PIV-ready: the next 2 s stay below 25 mm rms in every axis."
        + (f" {info['evaluation_note']}" if info.get("evaluation_note") else ""),
        "",
        "### Nominal airframe",
        "",
        format_comparison(nominal),
        "",
        "### Domain-randomised airframes (scale 1: aero coefficients +-10 %, mass +-5 %, trims, lags)",
        "",
        format_comparison(randomized),
        "",
        *(
            [
                "### Robustness (nominal airframes, the same flights under harder conditions)",
                "",
                "Tracking outages start in the middle of each scored window (at 90 s of the 150 s flight); sensor "
                "noise scales every sensor's noise, turbulence the tunnel's calibrated intensity, latency the "
                "link's network delay.",
                "",
                stress_table(stress),
                "",
            ]
            if stress
            else []
        ),
        "### Full table (nominal), beside the paper's real flights",
        "",
        format_table(nominal),
        "",
        "## Limitations",
        "",
        "- Trained and evaluated in simulation only; the plant is calibrated to the paper's baseline flights "
        "and re-identified on the July 2016 flight logs of the paper's controller, not on flights of a learned "
        'policy. The policy may exploit the model where it is wrong (README, "Against real flights": the '
        "logged flights wander more in x, y and heading than the simulated ones).",
        "- It expects the env's observation (18 entries, the default attitude action mode) and the tunnel "
        "speeds it saw (0.8-2.4 m/s); outside them it is untested.",
        *_throttle_caveats(randomized),
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m agents.model_card", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("run_dir", nargs="?", default="", help="a train.py run directory")
    p.add_argument("--name", required=True, help="the shipped policy's name (agents/models/<name>)")
    p.add_argument("--final", action="store_true", help="ship the final model instead of the best")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--figures", default="docs/figures", help="where the README's figures go")
    p.add_argument("--note", default="", help="a note on the wall-clock time (e.g. what ran beside it)")
    p.add_argument(
        "--card-only", action="store_true", help="rewrite the card from the stored evaluations of an installed policy"
    )
    p.add_argument(
        "--reevaluate",
        action="store_true",
        help="evaluate the installed policy again on the current plant (no run directory) and rewrite its card",
    )
    p.add_argument("--evaluation-note", default="", help="a note on the evaluation, written into the card")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    dest = MODELS_DIR / args.name
    if args.card_only:
        from delfly_gym.evaluation import Evaluation

        try:
            info = json.loads((dest / "config.json").read_text())
            nominal = [Evaluation.from_json(e) for e in json.loads((dest / "evaluation.json").read_text())]
            randomized = [
                Evaluation.from_json(e) for e in json.loads((dest / "evaluation_randomized.json").read_text())
            ]
            stress = None
            if (dest / "evaluation_stress.json").is_file():
                raw = json.loads((dest / "evaluation_stress.json").read_text())
                stress = {k: [Evaluation.from_json(e) for e in v] for k, v in raw.items()}
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: {args.name!r} has no stored evaluation to write a card from: {exc}", file=sys.stderr)
            return 2
        (dest / "MODEL_CARD.md").write_text(card_text(args.name, info, nominal, randomized, stress))
        print(f"wrote {dest / 'MODEL_CARD.md'}")
        return 0
    if args.reevaluate:
        if not is_portable(dest) or not (dest / "config.json").is_file():
            print(f"error: no installed policy {args.name!r} in {dest}", file=sys.stderr)
            return 2
    else:
        try:
            dest = install(Path(args.run_dir), dest, use_final=args.final)
        except (PolicyLoadError, OSError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    info = json.loads((dest / "config.json").read_text())
    if args.note or args.evaluation_note:
        if args.note:
            info["wall_clock_note"] = args.note
        if args.evaluation_note:
            info["evaluation_note"] = args.evaluation_note
        (dest / "config.json").write_text(json.dumps(info, indent=2, default=str))
    nominal = evaluate_all(dest, args.name, args.episodes, args.workers, 0.0)
    randomized = evaluate_all(dest, args.name, args.episodes, args.workers, RANDOMIZATION_SCALE)
    (dest / "evaluation.json").write_text(
        json.dumps(json_ready([e.to_json() for e in nominal]), indent=2, allow_nan=False)
    )
    (dest / "evaluation_randomized.json").write_text(
        json.dumps(json_ready([e.to_json() for e in randomized]), indent=2, allow_nan=False)
    )
    stress = evaluate_stress(dest, args.name, args.episodes, args.workers)
    (dest / "evaluation_stress.json").write_text(
        json.dumps(json_ready({k: [e.to_json() for e in v] for k, v in stress.items()}), indent=2, allow_nan=False)
    )
    card = card_text(args.name, info, nominal, randomized, stress)
    (dest / "MODEL_CARD.md").write_text(card)
    print(card)
    from delfly_gym.plots import comparison_figure, trace_comparison_figure

    figures = Path(args.figures)
    comparison_figure(nominal, figures / f"comparison_{args.name}.png")
    for k, s in enumerate(nominal[0].speeds):
        flights = [(e.name, e.speeds[k].records[0]) for e in (nominal[0], nominal[2]) if e.speeds[k].records]
        trace_comparison_figure(flights, figures / f"traces_{args.name}_{s.wind_speed_mps:.1f}.png")
    print(f"\nwrote {dest} and figures in {figures} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
