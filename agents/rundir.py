"""The run directory: its files, their formats, and the checks made when they are read back.

==================  =========================================================================
file                holds
==================  =========================================================================
config.json         every setting (``{"crowdnav_pz_version", "train"}``) with a sha256 checksum
episodes.csv        one row per RL episode (:data:`CSV_COLUMNS`, then the learned humans');
                    an append-only log, synced before each checkpoint
eval.csv            one row per greedy evaluation during training (:data:`EVAL_COLUMNS`), at
                    RL episodes 0, K, 2K, ... and the last; append-only like episodes.csv
                    (absent with ``eval_every=0``)
checkpoint.pt       everything to continue exactly (format :data:`CHECKPOINT_FORMAT`): phase,
                    episode, networks, optimiser, replay memory, generator, the CSV rows as
                    text (and eval.csv's), shaper state, the learned humans' learners
model.pt            the final value network (state dict)
model_human_<i>.pt  learned human ``i``'s final value network
evaluation.json     the greedy test metrics, with a checksum
==================  =========================================================================

Every file but ``episodes.csv`` and ``eval.csv`` is written atomically
(:mod:`crowdnav_pz.files.atomic`).
Reading checks integrity and names the file on any problem: JSON files carry a checksum
(:mod:`crowdnav_pz.files.checked_json`), torch files are zip archives whose every member's
CRC-32 is checked before ``torch.load`` (weights only), ``episodes.csv`` and ``eval.csv`` must
begin with exactly the rows their checkpoint records.
"""

from __future__ import annotations

import csv
import io
import json
import re
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowdnav_pz.agents.cadrl import CADRLPolicy, ValueNetwork
from crowdnav_pz.agents.config import TrainConfig, make_human_policy, make_policy
from crowdnav_pz.agents.episodes import AgentTrack, Episode, discounted
from crowdnav_pz.files.atomic import atomic_open
from crowdnav_pz.files.checked_json import read_json

CONFIG_FILE = "config.json"
EPISODES_FILE = "episodes.csv"
CHECKPOINT_FILE = "checkpoint.pt"
MODEL_FILE = "model.pt"
EVALUATION_FILE = "evaluation.json"
EVAL_FILE = "eval.csv"
RUN_FILES: tuple[str, ...] = (CONFIG_FILE, EPISODES_FILE, CHECKPOINT_FILE, MODEL_FILE,
                              EVALUATION_FILE)  # fmt: skip
"""A run's files (without the learned humans' models, :func:`human_model_file`)."""

HUMAN_CSV_FIELDS: tuple[str, ...] = ("return", "outcome", "loss")
"""Per learned human ``i``, ``episodes.csv`` adds ``human_<i>_<field>`` for each of these."""
CSV_COLUMNS: tuple[str, ...] = (
    "episode",
    "outcome",
    "steps",
    "navigation_time",
    "return",
    "epsilon",
    "loss",
    "min_separation",
    "shaping_return",
    "subgoals",
    "potentials",
)
"""Columns of ``episodes.csv``: ``return`` is the unshaped discounted total reward;
``shaping_return`` the sum of the shaping terms F, ``subgoals`` the subgoals achieved and
``potentials`` the shaper's potential table after the episode (JSON; empty without shaping)."""
EVAL_COLUMNS: tuple[str, ...] = (
    "episode",
    "env_steps",
    "success",
    "collision",
    "timeout",
    "nav_time",
    "nav_time_success",
    "total_reward",
)
"""Columns of ``eval.csv``, one row per evaluation during training: ``episode`` the RL
episodes done, ``env_steps`` the RL environment steps done (the sum of ``episodes.csv``'s
``steps``; imitation's not counted), then over the ``eval_episodes`` greedy episodes: the
shares of ``success``, ``collision`` and ``timeout``, ``nav_time`` the mean episode length
(s, a timeout counts the whole time limit, as the paper), ``nav_time_success`` the mean over
successes (empty without one), ``total_reward`` the mean discounted unshaped return."""
CHECKPOINT_FORMAT = 2
"""Version of ``checkpoint.pt``'s layout (2: the episode rows as CSV text)."""


def write_torch(path: Path, data: Any) -> None:
    """``torch.save(data)`` atomically."""
    with atomic_open(path, "wb") as handle:
        torch.save(data, handle)


def read_torch(path: Path, check: Callable[[Any], str | None] | None = None) -> Any:
    """``torch.load`` (weights only) with a ``ValueError`` naming the file on any problem.

    The zip archive's CRC-32s are checked first: a truncated or damaged file is refused.

    ``check`` returns an error text for a loaded object of the wrong structure.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (IsADirectoryError, NotADirectoryError):
        raise ValueError(f"{path}: not a file") from None
    except OSError as error:  # the machine or the permissions, not the file's contents
        raise OSError(error.errno, f"could not read {path} ({error.strerror})") from None
    except Exception as error:  # zipfile raises several kinds for a damaged archive
        problem = f"damaged or truncated (not a whole torch file: {error})"
        raise ValueError(f"{path}: {problem}") from None
    if damaged is not None:
        raise ValueError(f"{path}: damaged (CRC-32 mismatch in {damaged})")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except Exception as error:  # torch raises many kinds for a damaged file
        text = re.sub(r"\x1b\[[0-9;]*m", "", " ".join(str(error).split()))  # one plain line
        raise ValueError(
            f"{path}: not a readable checkpoint ({type(error).__name__}: {text[:300]})"
        ) from None
    problem = check(data) if check is not None else None
    if problem:
        raise ValueError(f"{path}: {problem}")
    return data


def human_model_file(index: int) -> str:
    """The file name of learned human ``index``'s value network: ``model_human_<i>.pt``."""
    return f"model_human_{index}.pt"


def csv_columns(config: TrainConfig) -> tuple[str, ...]:
    """The columns of a run's ``episodes.csv``: :data:`CSV_COLUMNS`, then per learned human
    ``human_<i>_return``, ``human_<i>_outcome``, ``human_<i>_loss``."""
    extra = tuple(f"{name}_{k}" for name in config.learned_humans for k in HUMAN_CSV_FIELDS)
    return CSV_COLUMNS + extra


def human_row(name: str, discount: float, track: AgentTrack, losses: list[float]) -> dict[str, str]:
    """The ``episodes.csv`` fields of learned human ``name`` in one RL episode."""
    return {
        f"{name}_return": repr(discounted(track.rewards, discount)),
        f"{name}_outcome": track.outcome,
        f"{name}_loss": repr(float(np.mean(losses))) if losses else "",
    }


def episode_row(
    episode: int,
    played: Episode,
    epsilon: float,
    losses: list[float],
    config: TrainConfig,
    shaping: dict[str, Any],
) -> dict[str, str]:
    """The robot's ``episodes.csv`` fields of RL episode ``episode`` (:data:`CSV_COLUMNS`)."""
    world = config.world
    return {
        "episode": str(episode),
        "outcome": played.outcome,
        "steps": str(played.steps),
        "navigation_time": repr(played.steps * world.time_step),
        "return": repr(discounted(played.rewards, config.step_discount)),
        "epsilon": repr(epsilon),
        "loss": repr(float(np.mean(losses))) if losses else "",
        "min_separation": repr(float(played.d_min.min())),
        "shaping_return": repr(float(played.shaping.sum())),
        "subgoals": str(int(shaping.get("subgoals", 0))),
        "potentials": json.dumps([float(v) for v in shaping.get("values", [])]),
    }


def eval_row(episode: int, env_steps: int, metrics: dict[str, Any]) -> dict[str, str]:
    """The ``eval.csv`` row (:data:`EVAL_COLUMNS`) of an evaluation after ``episode`` RL episodes
    and ``env_steps`` RL env steps, from :func:`~crowdnav_pz.agents.episodes.summarise`'s
    ``metrics``."""
    success_time = metrics["navigation_time_success"]
    return {
        "episode": str(episode),
        "env_steps": str(env_steps),
        "success": repr(metrics["success_rate"]),
        "collision": repr(metrics["collision_rate"]),
        "timeout": repr(metrics["timeout_rate"]),
        "nav_time": repr(metrics["navigation_time"]),
        "nav_time_success": "" if success_time is None else repr(success_time),
        "total_reward": repr(metrics["total_reward"]),
    }


def csv_text(columns: Sequence[str], rows: Sequence[dict[str, str]], *, header: bool = True) -> str:
    """``episodes.csv`` holding ``rows`` under the header ``columns`` (``header=False``: the
    rows only, to append)."""
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    if header:
        writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def parse_rows(text: str, source: Path) -> list[dict[str, str]]:
    """The rows of :func:`csv_text` output, as dicts of strings; a ``ValueError`` naming
    ``source`` when they are not CSV."""
    try:
        return list(csv.DictReader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise ValueError(f"{source}: its episode rows are not CSV ({error})") from None


def check_episodes_csv(
    path: Path,
    columns: Sequence[str],
    rows: Sequence[dict[str, str]],
    checkpoint: Path,
    *,
    numbered: bool = True,
) -> None:
    """Refuse, with a ``ValueError`` naming ``path``, an ``episodes.csv`` (or ``eval.csv``) that
    does not begin with exactly the ``rows`` that ``checkpoint`` records.

    After them it may hold whole rows of the episodes after the checkpoint (a resume replays
    and rewrites those; ``numbered``: each row's first field is its episode, counting on from
    the recorded rows) and a cut-off last line. A missing file is fine: the resume rewrites it
    from the checkpoint. The file is never changed here.
    """
    if not path.exists():
        return
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ValueError(f"{path}: not readable ({error})") from None
    expected = csv_text(columns, rows)
    remedy = f"it is left as it is; move it away and --resume rewrites it from {checkpoint.name}"
    if not text.startswith(expected):
        lines, wanted = text.split("\n"), expected.split("\n")
        line = next(
            (i for i, (a, b) in enumerate(zip(lines, wanted, strict=False)) if a != b),
            min(len(lines), len(wanted)) - 1,
        )
        where = "its header" if line == 0 else f"line {line + 1}"
        raise ValueError(
            f"{path}: {where} differs from the {len(rows)} row(s) recorded in {checkpoint} "
            f"(the file is truncated, damaged or edited); {remedy}"
        )
    *whole, _ = text[len(expected) :].split("\n")  # the last piece: "" or a cut-off row
    try:
        parsed = list(csv.reader(whole))
    except csv.Error as error:
        raise ValueError(
            f"{path}: not CSV after the checkpoint's rows ({error}); {remedy}"
        ) from None
    for offset, line in enumerate(parsed):
        episode = str(len(rows) + offset)
        if len(line) != len(columns) or (numbered and line[0] != episode):
            what = f"the row of episode {episode}" if numbered else "a whole row"
            raise ValueError(
                f"{path}: line {len(rows) + offset + 2} is not {what} "
                f"(the file is damaged or edited); {remedy}"
            )


def read_episodes(run_dir: Path) -> list[dict[str, str]]:
    """The rows of a finished run's ``episodes.csv``, checked against its ``checkpoint.pt``
    (which records every row): a ``ValueError`` naming the file on any difference."""
    run_dir = Path(run_dir)
    path, checkpoint = run_dir / EPISODES_FILE, run_dir / CHECKPOINT_FILE
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    config, _ = load_run_config(run_dir)
    columns = csv_columns(config)
    rows = parse_rows(read_torch(checkpoint, check_checkpoint)["rows"], checkpoint)
    check_episodes_csv(path, columns, rows, checkpoint)
    if path.stat().st_size != len(csv_text(columns, rows).encode("utf-8")):
        raise ValueError(
            f"{path}: holds rows after the {len(rows)} recorded in {checkpoint}: the run is not "
            "finished, or the file was edited"
        )
    return rows


def read_eval_csv(run_dir: Path) -> list[dict[str, str]]:
    """The rows of a finished run's ``eval.csv`` (:data:`EVAL_COLUMNS`), checked against its
    ``checkpoint.pt`` (which records every row): a ``ValueError`` naming the file on any
    difference, or when the run has no evaluations during training."""
    run_dir = Path(run_dir)
    path, checkpoint = run_dir / EVAL_FILE, run_dir / CHECKPOINT_FILE
    if not path.exists():
        raise ValueError(f"{path}: no such file (a run with eval_every=0 has none)")
    load_run_config(run_dir)  # a run directory, its settings checked
    rows = parse_rows(read_torch(checkpoint, check_checkpoint).get("evaluations", ""), checkpoint)
    check_episodes_csv(path, EVAL_COLUMNS, rows, checkpoint, numbered=False)
    if path.stat().st_size != len(csv_text(EVAL_COLUMNS, rows).encode("utf-8")):
        raise ValueError(
            f"{path}: holds rows after the {len(rows)} recorded in {checkpoint}: the run is not "
            "finished, or the file was edited"
        )
    return rows


def check_checkpoint(data: Any) -> str | None:
    """Why ``data`` is not a checkpoint of this format (None when it is)."""
    keys = {
        "format",
        "phase",
        "episode",
        "network",
        "target",
        "learner",
        "memory",
        "rng",
        "rows",
        "shaper",
    }
    if not isinstance(data, dict) or not keys <= set(data):
        return "not a crowdnav-pz training checkpoint (missing fields)"
    if data["format"] != CHECKPOINT_FORMAT:
        return (
            f"checkpoint format {data['format']!r} is not supported (expected {CHECKPOINT_FORMAT})"
        )
    if not isinstance(data["rows"], str):
        return "its episode rows are not CSV text"
    if not isinstance(data.get("evaluations", ""), str):
        return "its evaluation rows are not CSV text"
    return None


def check_model(data: Any) -> str | None:
    """Why ``data`` is not a value network's state dict (None when it is)."""
    if not isinstance(data, dict) or not all(isinstance(v, torch.Tensor) for v in data.values()):
        return "not a value-network state dict"
    return None


def one_line(error: BaseException) -> str:
    """``error``'s text on one line (torch's state-dict errors span several)."""
    return " ".join(str(error).split())


def settings_differences(stored: Any, wanted: dict[str, Any]) -> str:
    """The first three settings in which ``stored`` differs from ``wanted``, as text."""
    if not isinstance(stored, dict):
        return "no settings"
    keys = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    return ", ".join(f"{k}: {stored.get(k)!r} there, {wanted.get(k)!r} here" for k in keys[:3])


def load_run(run_dir: Path) -> tuple[TrainConfig, CADRLPolicy]:
    """The settings and the trained greedy policy of a finished run directory."""
    run_dir = Path(run_dir)
    config, _ = load_run_config(run_dir)
    network = ValueNetwork()
    state = read_torch(run_dir / MODEL_FILE, check_model)
    try:
        network.load_state_dict(state)
    except RuntimeError as error:
        raise ValueError(
            f"{run_dir / MODEL_FILE}: does not fit the value network ({one_line(error)})"
        ) from None
    return config, make_policy(config, network)


def load_run_config(run_dir: Path) -> tuple[TrainConfig, dict[str, Any]]:
    """The settings of a run directory and its whole ``config.json`` record (checksum checked)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such run directory")
    path = run_dir / CONFIG_FILE
    if not path.exists():
        raise ValueError(
            f"{run_dir} is not a run directory (it has no {CONFIG_FILE}); give the --out "
            "directory of a crowdnav-pz train"
        )
    record = read_json(path)
    if "train" not in record:
        raise ValueError(f"{path}: not a crowdnav-pz run configuration")
    try:
        return TrainConfig.from_dict(record["train"]), record
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: bad settings ({error})") from None


def load_human_policies(run_dir: Path, config: TrainConfig) -> dict[str, CADRLPolicy]:
    """The learned humans' greedy policies of a finished run, by name (empty without)."""
    policies: dict[str, CADRLPolicy] = {}
    for index, name in enumerate(config.learned_humans):
        path = Path(run_dir) / human_model_file(index)
        network = ValueNetwork()
        try:
            network.load_state_dict(read_torch(path, check_model))
        except RuntimeError as error:
            raise ValueError(
                f"{path}: does not fit the value network ({one_line(error)})"
            ) from None
        policies[name] = make_human_policy(config, network)
    return policies
