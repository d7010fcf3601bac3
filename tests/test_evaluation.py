"""One evaluation path for the baseline and learned policies; reports and figures."""

import json
import math
import re

import gymnasium as gym
import numpy as np
import pytest

from agents import PolicyLoadError, load_policy
from agents.evaluate import main as evaluate_main
from agents.evaluate import step_metrics
from baselines import CascadeController
from delfly_gym import ENV_ID
from delfly_gym.evaluation import (
    BatchEnvView,
    Evaluation,
    FlightRecord,
    calibration_checks,
    commands_of,
    evaluate,
    fly_batch,
    fly_episode,
    format_comparison,
    format_table,
    make_batch_env,
    paper_row,
    save_results,
    steady_state_table,
)
from delfly_gym.metrics import score_flight
from delfly_gym.paper import PAPER
from delfly_gym.parallel import run_jobs
from delfly_gym.plots import (
    comparison_figure,
    moving_average,
    steady_state_figure,
    step_response_figure,
    throttle_creep_figure,
    throttle_trend,
    trace_comparison_figure,
)

DT = 1.0 / 30.0


def test_evaluation_metrics_equal_the_metrics_module_on_the_same_trajectory():
    ev = evaluate(
        CascadeController, wind_speeds_mps=[1.2], episodes=1, seed=5, settle_s=3.0, duration_s=7.0, progress=False
    )
    # fly the same seeded episode by hand and score it with the metrics module
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=10.0)
    c = CascadeController(env)
    obs, _ = env.reset(seed=5)
    errors, throttle = [], []
    done = False
    while not done:
        a, _ = c.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        errors.append(info["position_error_m"])
        throttle.append(info["throttle_pct"])
        done = term or trunc
    n = int(round(3.0 / DT))
    expected = score_flight(np.array(errors[n:]), np.array(throttle[n:]), DT)
    assert ev.speeds[0].scores[0] == expected
    rec = ev.speeds[0].records[0]
    np.testing.assert_array_equal(rec.error_m, np.array(errors))
    np.testing.assert_allclose(rec.throttle_pct, throttle, atol=1e-9)


def test_parallel_and_serial_evaluations_agree():
    kw = dict(wind_speeds_mps=[0.8, 2.0], episodes=2, settle_s=2.0, duration_s=3.0, progress=False)
    serial = evaluate(CascadeController, workers=1, **kw)
    parallel = evaluate(CascadeController, workers=2, **kw)
    assert serial.summaries() == parallel.summaries()


def test_sb3_model_and_baseline_go_through_the_same_function(tmp_path):
    from stable_baselines3 import PPO

    env = gym.make(ENV_ID)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    model.save(tmp_path / "model.zip")
    policy = load_policy(tmp_path / "model.zip", env)
    obs, _ = env.reset(seed=0)
    a, _ = policy.predict(obs)
    assert env.action_space.contains(a)

    import functools

    kw = dict(wind_speeds_mps=[1.2], episodes=1, settle_s=1.0, duration_s=2.0, progress=False)
    ev_policy = evaluate(functools.partial(load_policy, tmp_path / "model.zip"), name="ppo", **kw)
    ev_base = evaluate(CascadeController, name="baseline", **kw)
    assert ev_policy.summaries()[0].keys() == ev_base.summaries()[0].keys()
    table = format_table([ev_base, ev_policy])
    assert "ppo" in table and "baseline" in table


def _assert_same_record(a: FlightRecord, b: FlightRecord) -> None:
    for name in FlightRecord.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y), name
        else:
            assert x == y, name


# a test section so small that most of these flights leave it, at different times (seed 2 stays in)
EARLY_END = {"wind_speed_mps": 2.4, "episode_duration_s": 6.0, "safety_box_m": (0.15, 0.15, 0.15)}
EARLY_SEEDS = [0, 1, 2, 3]


@pytest.mark.parametrize("autoreset_mode", ["NextStep", "SameStep"])
def test_the_batched_rollout_flies_each_seed_as_the_single_env(autoreset_mode):
    venv = make_batch_env(ENV_ID, len(EARLY_SEEDS), {**EARLY_END, "autoreset_mode": autoreset_mode})
    batch = fly_batch(venv, CascadeController(BatchEnvView(venv)), EARLY_SEEDS, settle_s=0.5)
    venv.close()
    single = []
    for s in EARLY_SEEDS:
        env = gym.make(ENV_ID, **EARLY_END)
        single.append(fly_episode(env, CascadeController(env), s, settle_s=0.5))
        env.close()
    ended_early = [r.terminated for r in single]
    assert any(ended_early) and not all(ended_early)  # rows that end early beside one flying on
    assert len({len(r.time_s) for r in single}) == len(single)
    for a, b in zip(single, batch, strict=True):
        _assert_same_record(a, b)
    # and evaluate() scores the same records
    ev = evaluate(
        CascadeController,
        wind_speeds_mps=[2.4],
        episodes=4,
        seed=EARLY_SEEDS[0],
        settle_s=0.5,
        duration_s=5.5,
        env_kwargs={"safety_box_m": EARLY_END["safety_box_m"]},
        keep_records=4,
        progress=False,
    )
    assert ev.speeds[0].scores == [r.score() for r in single]
    for a, b in zip(single, ev.speeds[0].records, strict=True):
        _assert_same_record(a, b)
    assert ev.summaries()[0]["crashes"] == sum(ended_early)


def test_batch_env_view_gives_one_rows_spaces_and_the_vector_envs_conversions():
    venv = make_batch_env(ENV_ID, 3, {"wind_speed_mps": 0.8})
    view = BatchEnvView(venv)
    assert view.unwrapped is venv and view.num_envs == 3
    assert view.observation_space == venv.single_observation_space
    assert view.action_space == venv.single_action_space
    assert view.unwrapped.config.wind_speed_mps == 0.8
    with pytest.raises(ValueError, match="one seed per row"):
        fly_batch(venv, CascadeController(view), [1, 2])
    venv.close()


@pytest.mark.parametrize("action_mode", ["attitude", "actuator"])
def test_commands_of_equals_action_to_command(action_mode):
    env = gym.make(ENV_ID, action_mode=action_mode)
    actions = np.random.default_rng(0).uniform(-1.3, 1.3, size=(50, 3)).astype(np.float32)
    expected = np.array([list(env.unwrapped.action_to_command(a).values()) for a in actions])
    assert np.array_equal(commands_of(env, actions), expected)
    assert np.array_equal(commands_of(env, actions.reshape(5, 10, 3)), expected.reshape(5, 10, 3))
    env.close()


def test_paper_rows_are_read_by_column_name():
    raw = json.loads(json.dumps(PAPER.raw))
    table = raw["table_steady_state"]
    expected = {v: paper_row(v) for v in (0.8, 1.2, 2.0, 2.4)}
    assert expected[2.0] == {
        "rms_mm": [75, 45, 44],
        "piv_ready_share": 0.03,
        "attitude_mean_deg": [1.5, 33.8, -3.4],
        "attitude_std_deg": [2.7, 1.4, 1.5],
    }
    # the same table with its columns in another order gives the same rows
    order = list(reversed(range(len(table["columns"]))))
    table["columns"] = [table["columns"][k] for k in order]
    table["rows"] = [[r[k] for k in order] for r in table["rows"]]
    assert {v: paper_row(v, raw) for v in expected} == expected
    assert steady_state_table(raw)[1.2]["pitch_deg"] == [50.5, 0.8]
    table["columns"] = [c if c != "pitch_deg" else "theta" for c in table["columns"]]
    with pytest.raises(ValueError, match="pitch_deg"):
        paper_row(1.2, raw)


def test_run_jobs_counts_job_sizes():
    assert run_jobs(abs, [-1, 2, -3], sizes=[10, 10, 10], progress=True) == [1, 2, 3]
    with pytest.raises(ValueError, match="sizes"):
        run_jobs(abs, [-1, 2], sizes=[1])


def test_load_policy_errors_are_readable(tmp_path):
    with pytest.raises(PolicyLoadError, match="no model file"):
        load_policy(tmp_path / "missing.zip")
    bad = tmp_path / "corrupt.zip"
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(PolicyLoadError, match="not a Stable-Baselines3 model archive"):
        load_policy(bad)
    import zipfile

    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "not a model")
    with pytest.raises(PolicyLoadError, match="could not load"):
        load_policy(other)


def test_calibration_checks_and_paper_rows():
    p = paper_row(1.2)
    assert p["rms_mm"] == [15, 25, 11] and p["piv_ready_share"] == 0.65
    assert paper_row(1.0) is None
    good = {
        "wind_speed_mps": 1.2,
        "rms_mm": [15 * 1.3, 25, 11 + 4.9],
        "piv_ready_share": 0.52,
        "attitude_mean_deg": [2.0, 51.9, -3.0],
        "crashes": 0,
    }
    assert all(calibration_checks(good).values())
    assert not calibration_checks({**good, "rms_mm": [15 * 1.4, 25, 11]})["rms"]
    assert not calibration_checks({**good, "piv_ready_share": 0.49})["piv_ready"]
    assert not calibration_checks({**good, "attitude_mean_deg": [0, 53.0, 0]})["pitch"]
    high = {**good, "wind_speed_mps": 2.0, "rms_mm": [75, 45, 44]}
    assert calibration_checks({**high, "piv_ready_share": 0.14})["piv_ready"]
    assert not calibration_checks({**high, "piv_ready_share": 0.16})["piv_ready"]


def test_results_files(tmp_path):
    ev = evaluate(CascadeController, wind_speeds_mps=[2.4], episodes=2, settle_s=1.0, duration_s=3.0, progress=False)
    jpath, cpath = save_results([ev], tmp_path)
    data = json.loads(jpath.read_text())
    assert data[0]["summary"][0]["wind_speed_mps"] == 2.4
    assert len(data[0]["episodes"]["2.4"]) == 2
    assert data[0]["paper"]["2.4"]["rms_mm"] == [65, 43, 42]
    rows = cpath.read_text().strip().splitlines()
    assert len(rows) == 2 and rows[1].startswith("controller,2.4,2,")
    back = Evaluation.from_json(data[0])  # read back: the same summaries and tables
    assert back.summaries() == ev.summaries()
    assert format_table([back]) == format_table([ev])


def test_comparison_table_by_hand():
    from dataclasses import replace

    ev = evaluate(CascadeController, wind_speeds_mps=[1.2], episodes=1, settle_s=1.0, duration_s=3.0, progress=False)
    base = Evaluation.from_json(ev.to_json())
    base.speeds[0].scores = [replace(sc, piv_ready_share=0.2, throttle_std_pct=1.0) for sc in base.speeds[0].scores]
    better = Evaluation.from_json(ev.to_json())
    better.name = "better"
    better.speeds[0].scores = [replace(sc, piv_ready_share=0.7, throttle_std_pct=1.5) for sc in better.speeds[0].scores]
    text = format_comparison([base, better], reference=ev.name)
    assert f"| 1.2 | {ev.name} | 20.0 | - | - | 0/1 | 1.00 | - |" in text
    assert "| 1.2 | better | 70.0 | +50.0 | 3.5 | 0/1 | 1.50 | 1.50 |" in text
    with pytest.raises(ValueError, match="reference"):
        format_comparison([ev], reference="nobody")


def _synthetic_record(n=600):
    t = np.arange(1, n + 1) * DT
    err = np.zeros((n, 3))
    err[: n // 2, 0] = 0.05 * np.sin(t[: n // 2])  # not ready in the first half
    sp = np.zeros((n, 3))
    sp[n // 2 :, 0] = 0.2
    err[n // 2 :, 0] = -0.2 * np.exp(-(t[n // 2 :] - t[n // 2]) / 1.5)
    cmd = np.column_stack([np.full(n, 50.0), np.zeros(n), 70 + 0.01 * t])
    return FlightRecord(1.2, 0, DT, 30, t, err, sp, np.zeros((n, 3)), cmd, 3.9 - 0.001 * t, np.full(n, 13.0), False)


def test_figures_are_written(tmp_path):
    rec = _synthetic_record()
    for f in (
        steady_state_figure(rec, tmp_path / "ss.png"),
        step_response_figure(rec, tmp_path / "step.png"),
        throttle_creep_figure(rec, tmp_path / "creep.png", start_s=0.0),
        trace_comparison_figure([("a", rec), ("b", rec)], tmp_path / "traces.png"),
    ):
        assert f.stat().st_size > 10_000
    ev = evaluate(CascadeController, wind_speeds_mps=[1.2], episodes=1, settle_s=1.0, duration_s=2.0, progress=False)
    assert comparison_figure([ev], tmp_path / "bars.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="flights"):
        trace_comparison_figure([], tmp_path / "none.png")


def test_throttle_trend_and_step_metrics_by_hand():
    rec = _synthetic_record()
    slope, drop = throttle_trend(rec, 0.0)
    assert slope == pytest.approx(0.6)  # 0.01 %/s
    assert drop == pytest.approx(0.001 * (rec.time_s[-1] - rec.time_s[0]))
    m = step_metrics(rec, rec.time_s[300], axis=0, amplitude_m=0.2, start_m=0.0)
    # position 0.2 (1 - exp(-t / 1.5)): 10 % -> 90 % takes 1.5 ln 9
    assert m["rise_time_s"] == pytest.approx(1.5 * math.log(9.0), abs=2 * DT)
    assert m["overshoot_pct"] == pytest.approx(0.0)
    np.testing.assert_allclose(moving_average(np.arange(5.0), 3), [0.5, 1, 2, 3, 3.5])


def test_fly_episode_applies_the_set_point_schedule():
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=3.0)
    rec = fly_episode(env, CascadeController(env), seed=0, settle_s=0.0, set_point_schedule=[(1.0, (0.1, 0, 0))])
    before = rec.time_s <= 1.0
    assert np.all(rec.set_point_m[before] == 0.0)
    assert np.all(rec.set_point_m[~before] == [0.1, 0, 0])


def _short_run(out_dir, speed, *extra):
    """Arguments of a one-episode, few-second evaluation run."""
    args = ["--speeds", speed, "--episodes", "1", "--settle", "1", "--duration", "2", "--workers", "1"]
    return [*args, "--no-progress", "--out", str(out_dir), *extra]


def test_command_line_writes_the_table_and_files(tmp_path, capsys):
    rc = evaluate_main(_short_run(tmp_path, "1.2", "--no-extra"))
    assert rc == 0
    out = capsys.readouterr().out
    assert "| paper cascade | 1.2 |" in out and "15 / 25 / 11" in out
    assert (tmp_path / "evaluation.json").exists() and (tmp_path / "comparison.png").exists()
    assert evaluate_main(["-c", str(tmp_path / "nope.zip"), "--no-progress"]) == 2
    assert "no model file" in capsys.readouterr().err


def test_command_line_default_compares_both_cascades_and_the_shipped_policy(tmp_path, capsys):
    assert evaluate_main(_short_run(tmp_path, "2.0", "--no-extra")) == 0
    out = capsys.readouterr().out
    for row in ("| paper cascade | 2.0 |", "| tuned cascade | 2.0 |", "| ppo_residual (shipped) | 2.0 |"):
        assert row in out, out
    assert "PIV-ready share against the paper's cascade" in out and "| 2.0 | ppo_residual (shipped) |" in out
    assert (tmp_path / "traces_2.0.png").stat().st_size > 10_000


def test_command_line_step_response_and_throttle_creep(tmp_path, capsys):
    rc = evaluate_main(_short_run(tmp_path, "2.0", "-c", "baseline"))
    assert rc == 0
    out = capsys.readouterr().out
    # the paper's controller at 1.2 m/s: 3-6 s rise times, throttle creeping up as the battery sags
    rise = [float(x) for x in re.findall(r"rise ([0-9.]+) s", out)]
    assert len(rise) == 3 and all(1.5 < r < 7.0 for r in rise), out
    slope = float(re.search(r"throttle ([+-][0-9.]+) %/min", out).group(1))
    assert slope > 0.2, out
    for name in ("step_response_paper_cascade.png", "throttle_creep_paper_cascade.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_results_are_strict_json_and_read_back(tmp_path):
    """``evaluation.json`` holds no Infinity/NaN tokens (strict parsers reject them): a
    never-ready flight's infinite mean wait is null and reads back as inf."""
    import json
    import math
    from pathlib import Path

    from delfly_gym.evaluation import Evaluation, evaluate, save_results

    ev = evaluate(CascadeController, wind_speeds_mps=(2.4,), episodes=2, settle_s=1.0, duration_s=3.0, progress=False)
    assert any(math.isinf(sc.mean_wait_s) for sc in ev.speeds[0].scores)  # 3 s at 2.4 m/s: never ready
    jpath, _ = save_results([ev], tmp_path)

    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    data = json.loads(jpath.read_text(), parse_constant=refuse)
    back = Evaluation.from_json(data[0])
    assert [sc.mean_wait_s for sc in back.speeds[0].scores] == [sc.mean_wait_s for sc in ev.speeds[0].scores]
    np.testing.assert_array_equal(back.speeds[0].attitude_mean_deg, ev.speeds[0].attitude_mean_deg)
    for shipped in Path(__file__).resolve().parents[1].glob("agents/models/*/evaluation*.json"):
        json.loads(shipped.read_text(), parse_constant=refuse)


def test_an_unwritable_out_folder_fails_before_flying(tmp_path, capsys, monkeypatch):
    import agents.evaluate as command

    def fly(*args, **kwargs):
        raise AssertionError("flew before checking --out")

    monkeypatch.setattr(command, "evaluate", fly)
    blocked = tmp_path / "a_file"
    blocked.write_text("not a folder")
    assert command.main(["-c", "baseline", "--out", str(blocked / "sub"), "--no-progress"]) == 2
    assert "is not a writable folder" in capsys.readouterr().err


def test_a_speed_a_controller_refuses_fails_before_flying(tmp_path, capsys, monkeypatch):
    """The cascades hold 0.7-2.6 m/s: asked for 0.5 m/s beside another controller, the command
    says so (naming the controller) before anything flies and writes no folder."""
    import agents.evaluate as command

    def fly(*args, **kwargs):
        raise AssertionError("flew before checking the controllers")

    monkeypatch.setattr(command, "evaluate", fly)
    for spec in ("baseline", "tuned"):
        out = tmp_path / spec
        argv = ["-c", spec, "--speeds", "1.2", "0.5", "--out", str(out), "--no-progress"]
        assert command.main(argv) == 2
        err = capsys.readouterr().err
        assert "cannot be built for 0.5 m/s" in err and "0.7-2.6 m/s" in err
        assert not out.exists()


def test_load_policy_states_a_shared_reason_once_and_checks_the_action_shape(tmp_path):
    import json
    import zipfile

    from stable_baselines3 import PPO

    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "not a model")
    with pytest.raises(PolicyLoadError) as err:
        load_policy(other)
    assert str(err.value).count("No data found") <= 1  # once, not once per algorithm tried
    run = tmp_path / "run"
    run.mkdir()
    env = gym.make(ENV_ID)
    PPO("MlpPolicy", gym.make("Pendulum-v1"), device="cpu").save(run / "model.zip")  # other spaces
    with pytest.raises(PolicyLoadError, match="expects observations of shape"):
        load_policy(run, env)
    (run / "config.json").write_text(json.dumps([1, 2]))
    with pytest.raises(PolicyLoadError, match=r"is not a train\.py config"):
        load_policy(run, env)
    from gymnasium import spaces

    class TwoActions(gym.Wrapper):
        action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    (run / "config.json").unlink()
    PPO("MlpPolicy", TwoActions(gym.make(ENV_ID)), device="cpu").save(run / "model.zip")
    with pytest.raises(PolicyLoadError, match="gives actions of shape \\(2,\\), the env takes \\(3,\\)"):
        load_policy(run, env)


def test_a_second_evaluation_does_not_overwrite_the_first(tmp_path, capsys, monkeypatch):
    import agents.evaluate as command

    args = _short_run(tmp_path, "2.0", "--no-extra", "--no-plots")
    assert command.main(args) == 0
    first = (tmp_path / "evaluation.json").read_text()
    assert command.main(args) == 2  # refused, the first kept
    assert "already holds an evaluation" in capsys.readouterr().err
    assert (tmp_path / "evaluation.json").read_text() == first
    assert command.main([*args, "--overwrite"]) == 0
    assert not list(tmp_path.glob("*.part"))  # written whole, then renamed
    monkeypatch.chdir(tmp_path)  # the default: a new folder per run
    a, b = command.new_run_folder(tmp_path / "r"), None
    a.mkdir(parents=True)
    b = command.new_run_folder(tmp_path / "r")
    assert a != b and b.name.startswith(a.name)


def test_figure_percentages_are_the_scores():
    """The PIV-ready share a figure prints is the one evaluation.json holds for that flight."""
    from delfly_gym.plots import _covered

    ev = evaluate(
        CascadeController,
        wind_speeds_mps=(1.2,),
        episodes=2,
        settle_s=10,
        duration_s=20,
        progress=False,
        keep_records=2,
    )
    s = ev.speeds[0]
    shares = [_covered(r)[3] for r in s.records]
    assert shares == [sc.piv_ready_share for sc in s.scores]
    assert any(0.0 < x < 1.0 for x in shares)  # a flight with ready and unready stretches


def test_competition_checks_by_hand():
    from dataclasses import replace

    from delfly_gym.evaluation import beats_the_paper, competition_checks

    ev = evaluate(
        CascadeController, wind_speeds_mps=[1.2, 2.0], episodes=1, settle_s=1.0, duration_s=2.0, progress=False
    )

    def scored(piv_by_speed, throttle_by_speed, crashed=False):
        out = Evaluation.from_json(ev.to_json())
        for s in out.speeds:
            v = s.wind_speed_mps
            s.scores = [
                replace(sc, piv_ready_share=piv_by_speed[v], throttle_std_pct=throttle_by_speed[v], crashed=crashed)
                for sc in s.scores
            ]
        return out

    ref = scored({1.2: 0.50, 2.0: 0.05}, {1.2: 1.0, 2.0: 1.0})
    # low speed: + 15 points; high speed: 3 x; throttle std at most 1.5 x; no more crashes
    good = scored({1.2: 0.65, 2.0: 0.15}, {1.2: 1.5, 2.0: 1.5})
    checks = competition_checks(good, ref)
    assert all(c["all"] for c in checks.values()) and beats_the_paper(good, ref)
    assert checks[1.2]["piv_ready_needed"] == pytest.approx(0.65) and checks[2.0]["piv_ready_needed"] == pytest.approx(
        0.15
    )
    short = scored({1.2: 0.64, 2.0: 0.15}, {1.2: 1.0, 2.0: 1.0})
    assert not competition_checks(short, ref)[1.2]["piv_ready"] and competition_checks(short, ref)[2.0]["all"]
    assert not beats_the_paper(short, ref)
    shaky = scored({1.2: 0.9, 2.0: 0.5}, {1.2: 1.0, 2.0: 1.51})
    assert [c["throttle_std"] for c in competition_checks(shaky, ref).values()] == [True, False]
    crashing = scored({1.2: 0.9, 2.0: 0.5}, {1.2: 1.0, 2.0: 1.0}, crashed=True)
    assert not any(c["crashes"] for c in competition_checks(crashing, ref).values())
    assert not beats_the_paper(good, Evaluation(ev.name, {}, []))  # no speed in common: nothing beaten


def test_a_controller_named_module_factory_flies_beside_the_others(tmp_path, capsys):
    # the baseline's class is itself a factory env -> controller: named so, it flies as -c baseline
    args = ["--speeds", "1.2", "--episodes", "1", "--settle", "1", "--duration", "2", "--no-extra", "--no-progress"]
    assert (
        evaluate_main([*args, "-c", "baseline", "-c", "baselines.cascade:CascadeController", "--out", str(tmp_path)])
        == 0
    )
    evals = [Evaluation.from_json(d) for d in json.loads((tmp_path / "evaluation.json").read_text())]
    assert [ev.name for ev in evals] == ["paper cascade", "baselines.cascade:CascadeController"]
    assert evals[0].summaries() == evals[1].summaries()
    for spec, message in (
        ("nosuchmodule_xyz:factory", "cannot import"),
        ("baselines.cascade:NoSuchFactory", "has no"),
        ("math:pi", "not callable"),
        ("builtins:repr", "no reset"),
        ("builtins:dict", "failed on an env"),
    ):
        assert evaluate_main([*args, "-c", spec, "--out", str(tmp_path / "bad")]) == 2, spec
        assert message in capsys.readouterr().err, spec


def test_an_injected_tracking_outage_changes_the_flight_from_mid_window():
    kwargs = {"wind_speeds_mps": [1.2], "episodes": 2, "settle_s": 1.0, "duration_s": 4.0, "progress": False}
    nominal = evaluate(CascadeController, keep_records=2, **kwargs)
    outage = evaluate(CascadeController, keep_records=2, tracking_outage_s=1.5, **kwargs)
    assert outage.settings["tracking_outage_s"] == 1.5 and nominal.settings["tracking_outage_s"] is None
    for a, b in zip(nominal.speeds[0].records, outage.speeds[0].records, strict=True):
        # identical until the outage starts at 1 + 4 / 2 = 3 s of flight, different after it
        before = a.time_s < 3.0 - 1e-9
        np.testing.assert_array_equal(a.error_m[before], b.error_m[before])
        assert not np.array_equal(a.error_m[~before], b.error_m[~before])
    with pytest.raises(ValueError, match="tracking_outage_s"):
        evaluate(CascadeController, tracking_outage_s=-1.0, **kwargs)


def test_command_line_robustness_conditions(tmp_path, capsys):
    args = _short_run(tmp_path, "1.2", "--no-extra", "-c", "baseline", "--no-plots")
    extra = ["--tracking-outage", "0.5", "--sensor-noise", "3", "--latency-scale", "2", "--turbulence-scale", "2"]
    assert evaluate_main([*args, *extra]) == 0
    out = capsys.readouterr().out
    assert "tracking outage 0.5 s mid-window, sensor noise x3, link latency x2, turbulence x2" in out
    assert "within targets" not in out  # no calibration verdict off the nominal tunnel
    (ev,) = [Evaluation.from_json(d) for d in json.loads((tmp_path / "evaluation.json").read_text())]
    assert ev.settings["turbulence_scale"] == 2 and ev.settings["env_kwargs"]["sensor_noise"] == 3
    assert evaluate_main([*args, "--overwrite", "--tracking-outage", "5"]) == 2  # past the 2 s window's end
    assert "--tracking-outage" in capsys.readouterr().err
    # a plant parameter changed: flown, named, recorded; a wrong one refused by name
    assert evaluate_main([*args, "--overwrite", "--set", "aero.rock_pitch_phase_rad=-1.5"]) == 0
    assert "plant aero.rock_pitch_phase_rad=-1.5" in capsys.readouterr().out
    (ev,) = [Evaluation.from_json(d) for d in json.loads((tmp_path / "evaluation.json").read_text())]
    assert "rock_pitch_phase_rad=-1.5" in ev.settings["env_kwargs"]["aero"]
    assert evaluate_main([*args, "--overwrite", "--set", "aero.no_such=1"]) == 2
    assert "no numeric field 'no_such'" in capsys.readouterr().err


def test_episodes_that_crashed_before_scoring_count_as_crashes_and_leave_the_rms_alone():
    from dataclasses import replace

    ev = evaluate(CascadeController, wind_speeds_mps=[1.2], episodes=2, settle_s=1.0, duration_s=2.0, progress=False)
    both = ev.summaries()[0]
    first = ev.speeds[0].scores[0]
    early = replace(
        first, duration_s=0.0, rms_mm=(math.nan,) * 3, piv_ready_share=0.0, throttle_std_pct=0.0, crashed=True
    )
    one = Evaluation.from_json(ev.to_json())
    one.speeds[0].scores[1] = early
    one.speeds[0].attitude_mean_deg[1] = (math.nan,) * 3
    s = one.summaries()[0]
    assert s["rms_mm"] == pytest.approx(list(first.rms_mm)) and s["crashes"] == 1
    assert s["throttle_std_pct"] == pytest.approx(first.throttle_std_pct)
    assert s["piv_ready_share"] == pytest.approx(first.piv_ready_share / 2)
    assert all(math.isfinite(v) for v in s["attitude_mean_deg"]) and both["crashes"] == 0
    none = Evaluation.from_json(one.to_json())
    none.speeds[0].scores[0] = early
    none.speeds[0].attitude_mean_deg[0] = (math.nan,) * 3
    row = next(line for line in format_table([none]).splitlines() if "| 1.2 |" in line)
    assert "nan" not in row and "| - / - / - |" in row and "| 2/2 |" in row
