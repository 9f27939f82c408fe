"""Recording episodes to .rrd with rerun: what the file holds, read back with RrdReader."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from crowdnav_pz import parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.play import play_episode
from crowdnav_pz.cli.main import main
from crowdnav_pz.shaping import make_shaper
from crowdnav_pz.shaping.subgoals import behind_human
from crowdnav_pz.viz.recorder import RecordingWrapper, agent_path
from crowdnav_pz.viz.rrd import (
    column,
    inspect_recording,
    read_columns,
    recorded_env,
    recording_file,
)
from crowdnav_pz.viz.scene import cone_polygons, robot_observations

ORCA = ORCAPolicy()


def orca_robot(observation: np.ndarray, _: np.ndarray) -> np.ndarray:
    return ORCA.act(observation)


def positions_of(entities: dict, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(step, episode, positions (N, 2))`` of a Points2D entity over the file."""
    steps = np.array(column(entities, path, "step"))
    episodes = np.array(column(entities, path, "episode"))
    points = np.array([row[0] for row in column(entities, path, "Points2D:positions")])
    return steps, episodes, points


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Two recorded DTA-annotated ORCA-robot episodes and the env's own positions."""
    path = tmp_path_factory.mktemp("rec") / "two.rrd"
    env = parallel_env()
    shaper = make_shaper("dta", gamma=0.9**0.25, num_humans=1)
    truth = []
    with recorded_env(env, path) as recording:
        for seed in (3, 4):
            states: list[np.ndarray] = []

            def robot(
                observation: np.ndarray, world: np.ndarray, seen: list = states
            ) -> np.ndarray:
                seen.append(world)
                return ORCA.act(observation)

            def annotate(values: dict[str, float]) -> None:
                recording.annotate(**values, value=0.5)

            episode = play_episode(recording, robot, ORCA, seed, shaper, annotate)
            states.append(recording.world_state)
            truth.append((episode, np.stack(states)))
    return {"path": path, "truth": truth, "entities": read_columns(path)}


def test_entity_paths(two_episodes: dict) -> None:
    entities = two_episodes["entities"]
    for path in (
        "world/robot_0",
        "world/robot_0/velocity",
        "world/robot_0/trajectory",
        "world/robot_0/goal",
        "world/humans/human_0",
        "world/humans/human_0/trajectory",
        "world/humans/human_0/goal",
        "world/cone/human_0",
        "world/arena",
        "metrics/reward/robot_0",
        "metrics/d_min",
        "metrics/shaping",
        "metrics/potential",
        "metrics/abstract_state",
        "metrics/value",
        "events",
        "episodes",
        "description",
    ):
        assert path in entities, path
    assert agent_path("human_3") == "world/humans/human_3"


def test_steps_and_positions_equal_the_env(two_episodes: dict) -> None:
    entities = two_episodes["entities"]
    steps, episodes, points = positions_of(entities, "world/robot_0")
    _, _, human = positions_of(entities, "world/humans/human_0")
    metric_episodes = np.array(column(entities, "metrics/d_min", "episode"))
    first = 0
    for number, (episode, states) in enumerate(two_episodes["truth"]):
        rows = episodes == number
        assert rows.sum() == episode.steps + 1  # the start and the end of every step
        assert (metric_episodes == number).sum() == episode.steps
        assert list(steps[rows]) == list(range(first, first + episode.steps + 1))
        first += episode.steps + 1
        np.testing.assert_array_equal(points[rows], states[:, 0, 0:2].astype(np.float32))
        np.testing.assert_array_equal(human[rows], states[:, 1, 0:2].astype(np.float32))
        d_min = [v[0] for v, e in zip(column(entities, "metrics/d_min", "Scalars:scalars"),
                                      metric_episodes, strict=True) if e == number]  # fmt: skip
        np.testing.assert_allclose(d_min, episode.d_min)
    sim_time = column(entities, "world/robot_0", "sim_time")
    assert sim_time[1].total_seconds() == pytest.approx(0.25)


def test_rewards_and_annotations(two_episodes: dict) -> None:
    entities = two_episodes["entities"]
    rewards = [v[0] for v in column(entities, "metrics/reward/robot_0", "Scalars:scalars")]
    shaping = [v[0] for v in column(entities, "metrics/shaping", "Scalars:scalars")]
    truth = two_episodes["truth"]
    np.testing.assert_allclose(rewards, np.concatenate([e.rewards for e, _ in truth]))
    np.testing.assert_allclose(shaping, np.concatenate([e.shaping for e, _ in truth]))
    values = [v[0] for v in column(entities, "metrics/value", "Scalars:scalars")]
    assert values == [0.5] * sum(e.steps for e, _ in truth)
    z = [v[0] for v in column(entities, "metrics/abstract_state", "Scalars:scalars")]
    assert set(z) <= {0.0, 1.0} and 1.0 in z  # the ORCA robot passes behind the human


def test_cone_present_and_coloured_when_achieved(two_episodes: dict) -> None:
    entities = two_episodes["entities"]
    strips = column(entities, "world/cone/human_0", "LineStrips2D:strips")
    colors = column(entities, "world/cone/human_0", "LineStrips2D:colors")
    _, states = two_episodes["truth"][0]
    rows = len(states)
    moving = (states[:, 1, 2:4] != 0).any(axis=1)
    assert [len(s) for s in strips[:rows]] == [1 if m else 0 for m in moving]
    inside = behind_human(robot_observations(states), 0)
    first = int(np.flatnonzero(inside[1:])[0]) + 1
    assert len({c[0] for c, m in zip(colors[:first], moving[:first], strict=True) if m}) == 1
    assert colors[first] != colors[0]  # coloured from the step it is achieved
    outline = np.array(strips[1][0])
    expected, _ = cone_polygons(states[1, 1, 0:2], states[1, 1, 2:4])
    np.testing.assert_allclose(outline, expected, atol=1e-5)


def test_outcome_and_events(two_episodes: dict) -> None:
    entities = two_episodes["entities"]
    texts = [t[0] for t in column(entities, "events", "TextLog:text")]
    for number, (episode, _) in enumerate(two_episodes["truth"]):
        assert f"episode {number} starts (seed {3 + number})" in texts
        assert any(t.startswith(f"episode {number}: {episode.outcome} after {episode.steps} steps")
                   for t in texts)  # fmt: skip
    assert "subgoal achieved: behind human_0" in texts
    summaries = inspect_recording(two_episodes["path"])
    assert [s.episode for s in summaries] == [0, 1]
    for summary, (episode, _) in zip(summaries, two_episodes["truth"], strict=True):
        assert summary.steps == episode.steps
        assert summary.outcome == episode.outcome
        assert summary.min_separation == pytest.approx(episode.d_min.min())
        assert summary.subgoals_achieved == 1


def test_inspect_cli(two_episodes: dict, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(two_episodes["path"])]) == 0
    out = capsys.readouterr().out.splitlines()
    episode, _ = two_episodes["truth"][1]
    assert out[2].split() == ["1", str(episode.steps), episode.outcome,
                              f"{episode.d_min.min():.3f}", "1"]  # fmt: skip
    assert out[-1] == f"2 episode(s): {episode.outcome} 2"


def test_recording_never_changes_an_episode(tmp_path: Path) -> None:
    for scenario, humans in (("paper", 1), ("circle_crossing", 3)):
        plain = play_episode(parallel_env(scenario=scenario, num_humans=humans), orca_robot,
                             ORCA, 11)  # fmt: skip
        env = parallel_env(scenario=scenario, num_humans=humans)
        with recorded_env(env, tmp_path / f"{scenario}.rrd") as recording:
            recorded = play_episode(recording, orca_robot, ORCA, 11)
        np.testing.assert_array_equal(plain.observations, recorded.observations)
        np.testing.assert_array_equal(plain.rewards, recorded.rewards)
        assert plain.outcome == recorded.outcome
        assert [s.steps for s in inspect_recording(tmp_path / f"{scenario}.rrd")] == [plain.steps]


def test_goals_static_only_for_a_fixed_layout(tmp_path: Path) -> None:
    fixed = read_columns(_record(tmp_path / "paper.rrd", parallel_env(), seeds=(0, 1)))
    assert [chunk.get("step") for chunk in fixed["world/robot_0/goal"]] == [None]  # static
    env = parallel_env(scenario="circle_crossing", num_humans=2)
    moving = read_columns(_record(tmp_path / "circle.rrd", env, seeds=(0, 1)))
    goals = column(moving, "world/humans/human_0/goal", "Points2D:positions")
    assert len(goals) == 2 and goals[0] != goals[1]  # one per episode, at its start
    assert "world/cone/human_1" in moving


def test_two_streams_in_one_process(tmp_path: Path) -> None:
    env_a, env_b = parallel_env(), parallel_env(scenario="circle_crossing", num_humans=2)
    with recorded_env(env_a, tmp_path / "a.rrd") as a, recorded_env(env_b, tmp_path / "b.rrd") as b:
        play_episode(a, orca_robot, ORCA, 0)
        play_episode(b, orca_robot, ORCA, 0)
        play_episode(a, orca_robot, ORCA, 1)
    assert len(inspect_recording(tmp_path / "a.rrd")) == 2
    assert len(inspect_recording(tmp_path / "b.rrd")) == 1
    assert "world/humans/human_1" not in read_columns(tmp_path / "a.rrd")


def test_interrupted_recording_keeps_finished_episodes(tmp_path: Path) -> None:
    path = tmp_path / "cut.rrd"
    env = parallel_env()
    calls = {"n": 0}

    def robot(observation: np.ndarray, world: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 40:  # during the second episode
            raise KeyboardInterrupt
        return ORCA.act(observation)

    with pytest.raises(KeyboardInterrupt), recorded_env(env, path) as recording:
        for seed in range(3):
            play_episode(recording, robot, ORCA, seed)
    summaries = inspect_recording(path)
    assert [s.outcome for s in summaries] == ["success", "interrupted"]
    assert not list(tmp_path.glob(".cut.rrd.*.tmp"))
    # a killed writer leaves a file without its end: it still reads up to the last whole part
    data = path.read_bytes()
    cut = tmp_path / "killed.rrd"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert "world/robot_0" in read_columns(cut)


def test_reset_mid_episode_records_it_as_abandoned(tmp_path: Path) -> None:
    env = parallel_env()
    with recorded_env(env, tmp_path / "x.rrd") as recording:
        recording.reset(seed=0)
        recording.step({"robot_0": np.zeros(2), "human_0": np.zeros(2)})
        with pytest.raises(RuntimeError, match="after step"):
            RecordingWrapper(parallel_env(), rr.RecordingStream("t")).annotate(value=1.0)
        play_episode(recording, orca_robot, ORCA, 1)
    summaries = inspect_recording(tmp_path / "x.rrd")
    assert [(s.outcome, s.steps) for s in summaries] == [("abandoned", 1), ("success", 34)]


def test_cone_geometry_matches_the_subgoal() -> None:
    outline, defined = cone_polygons(np.array([[1.0, 2.0], [0.0, 0.0]]),
                                     np.array([[0.0, 1.0], [0.0, 0.0]]))  # fmt: skip
    assert defined.tolist() == [True, False]
    np.testing.assert_allclose(outline[0, 0], [1.0, 2.0])
    middle = outline[0, 1 + outline.shape[1] // 2 - 1]
    np.testing.assert_allclose(middle, [1.0, 0.0], atol=1e-12)  # 2 m straight behind
    for point in outline[0, 1:-1]:
        observation = np.zeros(14)
        observation[0:2] = np.array([1.0, 2.0]) + 0.999 * (point - [1.0, 2.0])
        observation[9:14] = [1.0, 2.0, 0.0, 1.0, 0.3]
        assert behind_human(observation, 0)


# ---------------------------------------------------------------------------- CLI


TINY_TRAIN = ["train", "--shaping", "dta", "--seed", "4", "--il-episodes", "8", "--episodes", "5",
              "--test-episodes", "2", "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("run") / "dta"
    assert main([*TINY_TRAIN, "--out", str(run), "--record-every", "2"]) == 0
    return run


def test_train_record_every(trained: Path, tmp_path: Path) -> None:
    files = sorted(p.name for p in (trained / "recordings").iterdir())
    assert files == ["rl_episodes_000000.rrd"]  # one segment: no checkpoint in 5 episodes
    rows = (trained / "episodes.csv").read_text().splitlines()[1:]
    summaries = inspect_recording(trained / "recordings" / files[0])
    assert [s.episode for s in summaries] == [0, 2, 4]
    for summary in summaries:
        row = rows[summary.episode].split(",")
        assert row[0] == str(summary.episode)
        assert (row[1], int(row[2])) == (summary.outcome, summary.steps)
    entities = read_columns(trained / "recordings" / files[0])
    assert {"metrics/shaping", "metrics/potential", "metrics/value"} <= set(entities)
    assert len(column(entities, "description", "TextDocument:text")) == 1  # static, once
    # the same learning without recording writes the same files
    plain = tmp_path / "plain"
    assert main([*TINY_TRAIN, "--out", str(plain)]) == 0
    for name in ("episodes.csv", "evaluation.json", "config.json"):
        assert (plain / name).read_bytes() == (trained / name).read_bytes(), name


def test_record_every_writes_one_file_per_checkpoint_segment(tmp_path: Path) -> None:
    run = tmp_path / "segments"
    arguments = [*TINY_TRAIN, "--out", str(run), "--record-every", "2", "--checkpoint-every", "2"]
    assert main(arguments) == 0
    folder = run / "recordings"
    files = sorted(p.name for p in folder.iterdir())
    assert files == ["rl_episodes_000000.rrd", "rl_episodes_000002.rrd", "rl_episodes_000004.rrd"]
    assert [[s.episode for s in inspect_recording(folder / f)] for f in files] == [[0], [2], [4]]


def test_record_cli(trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "made" / "replay"  # --out is a folder, made if needed
    out = folder / "replay.rrd"
    assert main(["record", str(trained), "--episodes", "2", "--out", str(folder)]) == 0
    summaries = inspect_recording(out)
    evaluation = json.loads((trained / "evaluation.json").read_text())
    assert len(summaries) == 2
    assert {s.outcome for s in summaries} == {
        name for name in ("success", "collision", "timeout") if evaluation[f"{name}_rate"] > 0
    }
    values = [v[0] for v in column(read_columns(out), "metrics/value", "Scalars:scalars")]
    assert len(values) == sum(s.steps for s in summaries) and all(map(math.isfinite, values))
    assert "recorded 2 episode(s)" in capsys.readouterr().out
    before = out.read_bytes()
    assert main(["record", str(trained), "--episodes", "1", "--out", str(folder)]) == 2
    assert f"--out {out} exists; pass --force to replace it" in capsys.readouterr().err
    assert out.read_bytes() == before  # nothing lost
    assert main(["record", str(trained), "--episodes", "1", "--out", str(folder), "--force"]) == 0
    assert len(inspect_recording(out)) == 1
    capsys.readouterr()
    assert main(["inspect", str(folder)]) == 0  # a record folder names its recording
    assert "1 episode(s)" in capsys.readouterr().out


def test_record_out_as_a_file_name_still_works_and_warns(trained: Path, tmp_path: Path) -> None:
    out = tmp_path / "old.rrd"  # the form before 0.2
    with pytest.warns(FutureWarning, match="--out is a folder now"):
        assert main(["record", str(trained), "--episodes", "1", "--out", str(out)]) == 0
    assert len(inspect_recording(out)) == 1 and sorted(p.name for p in tmp_path.iterdir()) == [
        "old.rrd"
    ]
    with pytest.warns(FutureWarning):
        arguments = ["record", str(trained), "--episodes", "1", "--out", str(out), "--pictures"]
        assert main([*arguments, "--force"]) == 0
    assert (tmp_path / "episode_0.gif").is_file()  # next to the file


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["inspect", "{tmp}/missing.rrd"], "no such recording file"),
        (["inspect", "{tmp}/text.rrd"], "not a readable rerun recording"),
        (["inspect", "{tmp}/foreign.rrd"], "not a crowdnav-pz recording"),
        (["record", "{tmp}/nowhere", "--out", "{tmp}/x"], "no such run directory"),
        (["record", "{run}", "--out", "{tmp}/text.rrd/x"], "is not a directory"),
        (["record", "{run}", "--out", "{tmp}/text.rrd"], "exists; pass --force"),
        (["record", "{run}", "--out", "{tmp}/no/dir/x.rrd"], "does not exist"),
        (["record", "{run}", "--out", "{tmp}/x", "--episodes", "0"], "must be >= 1"),
        (["train", "--out", "{tmp}/r", "--record-every", "0"], "--record-every 0"),
    ],
)
def test_bad_input(
    arguments: list[str],
    message: str,
    trained: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    (tmp_path / "text.rrd").write_text("hello, not a recording\n")
    foreign = rr.RecordingStream("someone-else")
    foreign.save(str(tmp_path / "foreign.rrd"))
    foreign.log("points", rr.Points2D([[0, 0]]))
    foreign.flush()
    foreign.disconnect()
    arguments = [a.format(tmp=tmp_path, run=trained) for a in arguments]
    assert main(arguments) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "x").exists()


def test_output_never_overwritten_by_a_failed_recording(trained: Path, tmp_path: Path) -> None:
    out = tmp_path / "keep.rrd"
    out.write_bytes(b"precious")
    with pytest.raises(RuntimeError), recording_file(out):
        raise RuntimeError("before any episode was sent")
    assert out.read_bytes() == b"precious"
    assert not list(tmp_path.glob(".keep.rrd.*.tmp"))
    with recording_file(out) as stream:
        stream.log("points", rr.Points2D([[0, 0]]))
    assert "points" in read_columns(out)  # a recording that closes normally replaces it


def _record(path: Path, env, seeds: tuple[int, ...]) -> Path:
    with recorded_env(env, path) as recording:
        for seed in seeds:
            play_episode(recording, orca_robot, ORCA, seed)
    return path


def test_default_blueprint_is_stored(two_episodes: dict) -> None:
    from rerun.chunk import RrdReader

    reader = RrdReader(str(two_episodes["path"]))
    assert len(reader.blueprints()) == 1
    (recording,) = reader.recordings()
    assert recording.application_id == "crowdnav-pz"


def test_recording_segments_survive_a_stop_and_resume(tmp_path: Path) -> None:
    from crowdnav_pz.agents.training.settings import TrainConfig
    from crowdnav_pz.agents.training.train import Trainer, TrainingInterrupted
    from crowdnav_pz.experiment.recording import training_recorder

    config = TrainConfig(seed=4, il_episodes=3, il_epochs=1, episodes=8, test_episodes=1,
                         train_batches=2, checkpoint_every=4)  # fmt: skip
    out = tmp_path / "run"
    recorder = training_recorder(out, 1, segment=config.checkpoint_every)
    trainer = Trainer(config, out, progress=False, record=recorder)

    def stop_after_episode_5(env, episode):  # a Ctrl-C arriving during episode 5
        if episode == 5:
            trainer.request_stop()
        return recorder(env, episode)

    stop_after_episode_5.close = recorder.close  # type: ignore[attr-defined]
    trainer.record = stop_after_episode_5
    with pytest.raises(TrainingInterrupted, match="after RL episode 6"):
        trainer.run()
    resumed = Trainer(config, out, progress=False, record=training_recorder(out, 1, segment=4))
    resumed.run(resume=True)
    folder = out / "recordings"
    files = sorted(p.name for p in folder.iterdir())
    assert files == ["rl_episodes_000000.rrd", "rl_episodes_000004.rrd", "rl_episodes_000006.rrd"]
    episodes = [[s.episode for s in inspect_recording(folder / name)] for name in files]
    assert episodes == [[0, 1, 2, 3], [4, 5], [6, 7]]


def test_evaluate_and_record_replay_a_shaped_lookahead_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "lookahead"
    arguments = [*TINY_TRAIN, "--out", str(run), "--shape-lookahead"]
    assert main(arguments) == 0
    stored = json.loads((run / "evaluation.json").read_text())
    capsys.readouterr()
    assert main(["evaluate", str(run), "--no-progress"]) == 0
    text = capsys.readouterr().out
    printed = json.loads(text[: text.rindex("}") + 1])
    assert {k: printed[k] for k in printed} == {k: stored[k] for k in printed}
    out = tmp_path / "replay" / "replay.rrd"
    assert main(["record", str(run), "--episodes", "2", "--out", str(out.parent)]) == 0
    summaries = inspect_recording(out)
    assert {s.steps for s in summaries} == {round(stored["navigation_time"] / 0.25)}
    potentials = column(read_columns(out), "metrics/potential", "Scalars:scalars")
    half = len(potentials) // 2
    assert potentials[:half] == potentials[half:]  # each replay starts from the trained V


def test_training_recorder_reuses_one_stream(tmp_path: Path) -> None:
    import threading

    from crowdnav_pz.experiment.recording import training_recorder

    env = parallel_env()
    recorder = training_recorder(tmp_path / "run", 1, segment=1)
    (tmp_path / "run").mkdir()
    before = None
    for episode in range(6):
        with recorder(env, episode) as recording:
            play_episode(recording, orca_robot, ORCA, episode)
        if episode == 1:
            before = threading.active_count()
    assert threading.active_count() == before  # no threads left behind per file
    files = sorted(p.name for p in (tmp_path / "run" / "recordings").iterdir())
    assert len(files) == 6 and all(name.endswith(".rrd") for name in files)
    steps = [column(read_columns(tmp_path / "run" / "recordings" / f), "world/robot_0", "step")[0]
             for f in files]  # fmt: skip
    assert steps == [e * 101 for e in range(6)]  # a block of max_steps + 1 steps per episode


def test_spawn_without_a_display_warns_once_and_still_writes_the_file(
    trained: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    out = tmp_path / "replay.rrd"
    with pytest.warns(RuntimeWarning, match="no display for a viewer") as caught:
        code = main(
            ["record", str(trained), "--episodes", "1", "--out", str(tmp_path), "--viewer", "spawn"]
        )
    assert code == 0
    assert len(inspect_recording(out)) == 1
    from crowdnav_pz.cli.main import _one_line_warning

    shown = _one_line_warning(caught[0].message, RuntimeWarning, "x.py", 1)
    assert shown.startswith("crowdnav-pz: warning: ") and shown.count("\n") == 1


def test_spawn_with_a_display_that_leads_nowhere_warns_once_and_still_writes_the_file(
    trained: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the case: DISPLAY is set, but the viewer cannot open a window there
    import socket

    from crowdnav_pz.viz import spawn

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        monkeypatch.setattr(spawn, "VIEWER_PORT", probe.getsockname()[1])
    monkeypatch.setenv("DISPLAY", ":99")  # no X server there
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    started = time.monotonic()
    with pytest.warns(RuntimeWarning, match="no viewer") as caught:
        code = main(
            ["record", str(trained), "--episodes", "1", "--out", str(tmp_path), "--viewer", "spawn"]
        )
    assert code == 0 and len(inspect_recording(tmp_path / "replay.rrd")) == 1
    (warning,) = [w for w in caught if "viewer" in str(w.message)]
    assert "the file is still written" in str(warning.message)
    assert "\n" not in str(warning.message)
    assert time.monotonic() - started < spawn.START_TIMEOUT  # no wait for a connection


def test_record_pictures_write_a_labelled_gif_and_a_trajectory_png_per_episode(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from PIL import Image

    out, pictures = tmp_path / "replay.rrd", tmp_path  # --pictures alone: into --out
    argv = ["record", str(trained), "--episodes", "2", "--out", str(tmp_path), "--pictures"]
    assert main(argv) == 0
    summaries = inspect_recording(out)
    for k, summary in enumerate(summaries):
        with Image.open(pictures / f"episode_{k}.gif") as gif:
            assert gif.size == (480, 480)
            assert gif.n_frames == summary.steps + 1  # the start, then every step
            gif.seek(0)
            first = np.asarray(gif.convert("RGB"))
            gif.seek(gif.n_frames - 1)
            last = np.asarray(gif.convert("RGB"))
        strip = first[:34]
        assert (strip > 240).mean() > 0.8 and (strip < 80).any()  # white strip, dark text
        assert not np.array_equal(first[34:], last[34:])  # the agents moved
        png = np.asarray(Image.open(pictures / f"episode_{k}.png").convert("RGB"))
        assert png.shape == (480, 480, 3)
        assert not np.array_equal(png[:34], first[:34])  # the caption says the outcome
    assert main(argv) == 2  # the recording and the pictures exist
    assert "exists; pass --force" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0
