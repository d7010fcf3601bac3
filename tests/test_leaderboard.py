"""python -m agents.leaderboard: learners at equal wall-clock budgets beside both cascades."""

import json

import pytest

from agents.leaderboard import ENTRIES, main, table
from agents.training import TrainConfig
from baselines import CascadeController
from delfly_gym.evaluation import Evaluation, evaluate


def test_a_tiny_leaderboard_trains_each_entry_for_its_budget_and_tabulates(tmp_path, capsys, monkeypatch):
    argv = ["--entries", "ppo_scratch", "sac_residual", "--seeds", "0", "--budget", "3", "--episodes", "1"]
    assert main([*argv, "--duration", "2", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "leaderboard.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ")][1:]
    assert [r.split(" | ")[0] for r in rows] == [
        "| paper cascade",
        "| tuned cascade",
        f"| {ENTRIES['sac_residual'].description} (1 seeds)",
        f"| {ENTRIES['ppo_scratch'].description} (1 seeds)",
    ]  # in the leaderboard's order
    assert main(["--rewrite", "--out", str(tmp_path)]) == 0  # the same table again from the JSON
    assert (tmp_path / "leaderboard.md").read_text() == text
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    for name in ("ppo_scratch", "sac_residual"):
        (run,) = data["entries"][name]
        assert run["env_steps"] > 0 and 0 < run["learning_s"] < 3.0 + 5.0  # stopped near its budget
        info = json.loads((tmp_path / name / "seed_0" / "config.json").read_text())
        assert info["config"]["max_wall_clock_s"] == 3.0 and info["config"]["residual"]
        assert info["config"]["residual_base"] == ("trim" if name == "ppo_scratch" else "cascade")
    # one entry again: refused before flying while its old runs are in the way, then the other
    # entry is kept from the earlier leaderboard with the same settings
    assert main(["--entries", "ppo_scratch", *argv[3:], "--duration", "2", "--out", str(tmp_path)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert data["entries"]["sac_residual"][0]["config"] == ENTRIES["sac_residual"].config
    (tmp_path / "ppo_scratch").rename(tmp_path / "ppo_scratch_before")
    assert main(["--entries", "ppo_scratch", *argv[3:], "--duration", "2", "--out", str(tmp_path)]) == 0
    again = json.loads((tmp_path / "leaderboard.json").read_text())
    assert again["entries"]["sac_residual"] == data["entries"]["sac_residual"]
    assert again["entries"]["ppo_scratch"] != data["entries"]["ppo_scratch"]
    assert "kept from" in capsys.readouterr().out
    # an entry trained as it is no longer defined is not kept
    from agents import leaderboard

    changed = leaderboard.Entry("SAC, another recipe", {"algorithm": "SAC", "throttle_smoothing": 0.2})
    monkeypatch.setitem(leaderboard.ENTRIES, "sac_residual", changed)
    args = leaderboard.parse_args(["--entries", "ppo_scratch", *argv[3:], "--duration", "2", "--out", str(tmp_path)])
    assert leaderboard.previous_entries(tmp_path, args) == {}
    monkeypatch.undo()
    # with other settings nothing is kept
    (tmp_path / "ppo_scratch").rename(tmp_path / "ppo_scratch_again")
    assert main(["--entries", "ppo_scratch", *argv[3:], "--duration", "3", "--out", str(tmp_path)]) == 0
    assert set(json.loads((tmp_path / "leaderboard.json").read_text())["entries"]) == {"ppo_scratch"}


def test_the_table_gives_mean_and_spread_over_seeds():
    from dataclasses import replace

    ev = evaluate(CascadeController, wind_speeds_mps=[1.2], episodes=1, settle_s=1.0, duration_s=2.0, progress=False)

    def with_share(share):
        out = Evaluation.from_json(ev.to_json())
        out.speeds[0].scores = [replace(out.speeds[0].scores[0], piv_ready_share=share)]
        return out

    runs = [
        (with_share(0.5), {"env_steps": 100, "learning_s": 10.0}),
        (with_share(0.7), {"env_steps": 300, "learning_s": 12.0}),
    ]
    text = table([ev], {"ppo_residual": runs})
    assert f"| {ENTRIES['ppo_residual'].description} (2 seeds) | 60.0 +- 10.0 | 0/2 |" in text
    assert text.rstrip().endswith("| 11 s | 200 |")


def test_a_wall_clock_budget_is_checked():
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="max_wall_clock_s"):
            TrainConfig(max_wall_clock_s=bad)
