"""Training CADRL: imitation learning, then RL, then evaluation, in a resumable run directory.

CrowdNav's procedure as the paper ran it:

1. **Imitation**: ``il_episodes`` episodes with the robot driven by ORCA (safety space
   0.15 m), in the world's scenario or ``il_scenario``; every robot state of a success or
   collision episode goes to the replay memory with its discounted return as value target; a
   shaper that ``learns_from_demonstrations`` (DTA's option) sees every demonstration;
   ``il_epochs`` epochs of SGD (lr 0.01, momentum 0.9,
   batch 100) over the memory.
2. **RL**: ``episodes`` episodes, epsilon-greedy with epsilon linear from 0.5 to 0.4 over all
   episodes (``epsilon_schedule="authors"``: 0.5 to 0.1 over 500, the authors' code). After
   each success or collision episode its states go to the memory with TD targets
   ``r + F + gamma_step V_target(s')`` (``r + F`` at the last step), then ``train_batches``
   batches of SGD (lr 0.001); the target network is copied every ``target_update`` episodes.
   Timeout episodes are not stored, as CrowdNav (``store_timeouts=True`` stores them,
   bootstrapping at the truncation). ``value_target="monte_carlo"`` stores each state with the
   discounted return of the rest of its episode instead (no bootstrap, not even at a cut).
3. **Evaluation**: ``test_episodes`` greedy episodes, no learning
   (:func:`crowdnav_pz.agents.training.evaluation.evaluate_policy`).

**Evaluation during training** (``eval_every`` K > 0, the default 25): after imitation (RL
episode 0), after every K-th RL episode and after the last, the greedy robot plays the
``eval_episodes`` held-out scenarios of :func:`~crowdnav_pz.agents.training.settings.eval_seeds`
(the same ones at every point; seeds of phase ``PHASE_EVAL``, none equal to a training or test seed)
in lockstep (:func:`~crowdnav_pz.agents.training.evaluation.evaluate_batched`), no learning, no
exploration, learned humans greedy; one row per point goes to ``eval.csv``
(:data:`~crowdnav_pz.agents.training.rundir.EVAL_COLUMNS`), appended before the checkpoint that
records it. It uses its own policy objects on the learners' networks, its own env and no random
number: ``episodes.csv`` and ``model.pt`` are the same bytes with it on or off (tested).

Each learning agent owns a :class:`~crowdnav_pz.agents.training.learner.Learner` (network, target,
optimiser, replay memory, generator, shaper); the :class:`Trainer` plays the episodes and
hands each learner its own part of them. The files it writes, and the checks made when they
are read back, are :mod:`crowdnav_pz.agents.training.rundir`'s; a run killed at any moment and
resumed ends with the same bytes as an uninterrupted one.

Torch's thread count is the caller's: the command line and the experiment runner train
single-threaded (``torch.set_num_threads(1)``), so that parallel learnings do not fight for
cores and a run's bytes do not depend on the machine's core count.

Provenance: a run records its commit, package versions and machine type
(``torch.backends.cpu.get_cpu_capability()``) in ``provenance.json``, and a resume with other
ones adds an entry (:mod:`crowdnav_pz.agents.training.provenance`); the run's other files do not
depend on it.

Randomness: the robot's ``numpy.random.Generator`` (exploration and replay sampling) and
``torch.Generator`` (network initialisation) both come from ``seed``; each episode's env seed is
derived from ``(seed, phase, episode)``
(:func:`~crowdnav_pz.agents.training.settings.episode_seed`).

Learned humans (``humans="cadrl"``)
----------------------------------
Every human ``human_<i>`` (env agent index ``1 + i``) gets its own learner
(:meth:`Learner.human <crowdnav_pz.agents.training.learner.Learner.human>`), trained in the same
episodes as the robot, every agent acting through the parallel env on the same pre-step state:

* its own value network initialised from a ``torch.Generator`` seeded by
  ``SeedSequence([seed, 0, 1 + i])`` (the robot's is ``[seed, 0]``), its own target network,
  replay memory (same capacity), SGD optimiser (same rates and momentum), shaper, and its own
  ``numpy.random.Generator`` from ``SeedSequence([seed, 1 + i])`` for its exploration and replay
  sampling. The robot's generators are untouched, so its random stream is the one it would draw
  anyway (its *episodes* differ, since the humans do);
* its policy: :class:`~crowdnav_pz.agents.policies.cadrl.CADRLPolicy` on the human's own observation
  (the others: robot first, then the other humans), holonomic, the full circle of headings (the
  humans are holonomic; ``constrained_actions`` is the robot's), the config's ``human_model`` as its
  lookahead of the others (constant velocity by default; ``orca`` uses ``env.world_state`` and its
  ``agent_index``), epsilon-greedy on the robot's schedule during RL, greedy in tests;
* its step discount ``gamma^(dt v_pref_human)``; TD targets ``r + F + gamma_step
  V_target(s')`` over its own steps (``r + F`` at a terminal last step) with the env's
  reward *of that human*;
* **imitation**: during imitation the humans are ORCA, so each human's own ORCA trajectory is
  its demonstration: its states with their discounted returns go to its memory (same rule as
  the robot's: only episodes the human ends in ``success`` or ``collision``, unless
  ``store_timeouts``), then ``il_epochs`` epochs of SGD at ``il_learning_rate``, after the
  robot's epochs, one human after the other;
* **which RL episodes are stored**: a human's own episode
  (:class:`~crowdnav_pz.agents.training.play.AgentTrack`) ends in ``success`` (it reached its goal:
  the env parks it), ``collision`` (the robot collided with it), ``timeout`` (time limit while it
  walks) or ``truncated`` (the robot's episode terminated while it walks). As for the robot, only
  ``success`` and ``collision`` are stored, unless ``store_timeouts`` (then ``timeout`` and
  ``truncated`` are stored too, bootstrapped at the cut). Each human then trains ``train_batches``
  batches and copies its target network every ``target_update`` episodes, exactly as the robot;
* **shaping** (``human_shaping``): the same plug-in as the robot's, asked for ``F`` on the
  human's own transitions; ``truncated`` is reported to it as ``timeout``. For ``dta``/``nrs``
  the series for human ``i`` is "pass behind each other agent" (the robot first, then the
  other humans, one subgoal each, unordered for several; ``behind robot_0`` ...), the same
  cone test as the robot's subgoal applied to the human's observation: a human that gives way
  by passing behind the robot. Its options are the method's defaults (the robot's
  ``shaping_options`` are the robot's); ``shape_lookahead`` is not offered for humans.

Run files with learned humans: ``episodes.csv`` adds ``human_<i>_return`` (its discounted
unshaped return over its own steps), ``human_<i>_outcome`` and ``human_<i>_loss`` after the
robot's columns; ``model_human_<i>.pt`` next to ``model.pt``; ``checkpoint.pt`` adds
``humans`` (every learner's networks, optimiser, memory, generator, shaper);
``evaluation.json`` adds ``humans`` (per human outcome rates and total reward). With
``humans="orca"`` or ``"linear"`` none of these appear (``human_shaping`` at its default is
left out of ``config.json``).
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Generator, Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_pz import __version__, parallel_env
from crowdnav_pz.agents.policies.orca import ORCAPolicy
from crowdnav_pz.agents.training.evaluation import evaluate_batched, evaluate_policy
from crowdnav_pz.agents.training.learner import Learner
from crowdnav_pz.agents.training.play import (
    AgentActor,
    Episode,
    EpisodeCache,
    NoShaping,
    Shaper,
    play_episode,
    replay_to_shaper,
)
from crowdnav_pz.agents.training.progress import progress_bar
from crowdnav_pz.agents.training.provenance import record_start
from crowdnav_pz.agents.training.rundir import (
    CHECKPOINT_FILE,
    CHECKPOINT_FORMAT,
    CONFIG_FILE,
    EPISODES_FILE,
    EVAL_COLUMNS,
    EVAL_FILE,
    EVALUATION_FILE,
    MODEL_FILE,
    RUN_FILES,
    check_checkpoint,
    check_checkpoint_episode,
    check_episodes_csv,
    csv_columns,
    csv_text,
    episode_row,
    eval_row,
    human_model_file,
    human_row,
    one_line,
    parse_rows,
    read_evaluation,
    read_torch,
    settings_differences,
    write_torch,
)
from crowdnav_pz.agents.training.settings import (
    PHASE_IL,
    PHASE_RL,
    TrainConfig,
    episode_seed,
    eval_seeds,
    human_policy,
    make_human_policy,
    make_robot_policy,
)
from crowdnav_pz.files.atomic import (
    append_text,
    atomic_open,
    check_output_directory,
    holds_files,
    remove_stale_temporaries,
    sync,
)
from crowdnav_pz.files.checked_json import read_json, write_json
from crowdnav_pz.files.faults import fault_point


class TrainingInterrupted(Exception):  # noqa: N818 - it is a stop, not an error
    """Raised after a clean stop (SIGINT) at an episode boundary with a checkpoint written."""


class Trainer:
    """One learning in one run directory: ``Trainer(config, out).run(resume=...)``.

    ``shaper`` is the plug-in that adds ``F`` to the learner's targets; without one,
    :class:`~crowdnav_pz.agents.training.play.NoShaping` (``F = 0``, and no subgoal bookkeeping, so
    the CSV's ``subgoals`` column is 0). The CLI passes
    :func:`crowdnav_pz.experiment.shapers.build_shaper`'s, whose ``none`` method also counts the
    subgoals that plain CADRL happens to achieve. ``human_shapers`` (one per human, with
    ``humans="cadrl"``) are the learned humans' plug-ins; ``NoShaping`` for each when None (required
    for ``human_shaping != "none"``).
    """

    def __init__(
        self,
        config: TrainConfig,
        out: Path,
        *,
        shaper: Shaper | None = None,
        progress: bool = True,
        record: Callable[[Any, int], AbstractContextManager[Any] | None] | None = None,
        human_shapers: Sequence[Shaper] | None = None,
    ) -> None:
        self.config = config
        self.record = record
        self.out = Path(out)
        if shaper is None and config.shaping != "none":
            raise ValueError(
                f"shaping {config.shaping!r} needs its shaper (build it with "
                "crowdnav_pz.experiment.shapers.build_shaper from the config)"
            )
        self.shaper: Shaper = shaper if shaper is not None else NoShaping()
        learned = config.learned_humans
        if human_shapers is None and config.human_shaping != "none":
            raise ValueError(
                f"human_shaping {config.human_shaping!r} needs the humans' shapers (build them "
                "with crowdnav_pz.experiment.shapers.build_human_shapers)"
            )
        if human_shapers is not None and len(human_shapers) != len(learned):
            raise ValueError(
                f"{len(human_shapers)} human shaper(s) given for {len(learned)} learned human(s)"
            )
        self.human_learners = [
            Learner.human(config, i, human_shapers[i] if human_shapers is not None else None)
            for i in range(len(learned))
        ]
        """One learner per learned human (empty unless ``humans="cadrl"``)."""
        self.csv_columns = csv_columns(config)
        self.progress = progress
        world = config.world
        self.env = parallel_env(world)
        self.humans = human_policy(config)
        self.robot = Learner.robot(config, self.shaper)
        """The robot's learner (network, target, optimiser, memory, generator, shaper)."""
        self.policy = self.robot.policy
        if config.shaping_options.get("shape_lookahead"):
            self.policy.lookahead_shaping = self.shaper.lookahead_shaping
        self.rows: list[dict[str, str]] = []
        self.eval_rows: list[dict[str, str]] = []
        """The rows of ``eval.csv`` so far (evaluations during training)."""
        self._evaluation: tuple[Any, list[int], Any, dict[str, Any]] | None = None
        """What the evaluations during training play with (built at the first)."""
        self.phase = 0
        self._stop_requested = False

    # ------------------------------------------------------------------ files
    @property
    def paths(self) -> dict[str, Path]:
        """The run directory's files."""
        names = RUN_FILES + tuple(human_model_file(i) for i in range(len(self.human_learners)))
        names += (EVAL_FILE,) if self.config.eval_every else ()
        return {name: self.out / name for name in names}

    def _prepare_directory(self, resume: bool) -> None:
        record = {"crowdnav_pz_version": __version__, "train": self.config.to_dict()}
        # resolved: not a symbolic link, not a file; sub/../x leaves no stray sub
        self.out = check_output_directory(self.out)
        config_path = self.paths[CONFIG_FILE]
        occupied = holds_files(self.out)  # a killed writer's temporary file does not count
        if occupied and not resume:
            raise ValueError(
                f"--out {self.out} is not empty; pass --resume to continue that run, or "
                "choose another directory"
            )
        if resume and config_path.exists():
            stored = read_json(config_path)
            if not isinstance(stored, dict) or stored.get("train") != record["train"]:
                differing = settings_differences(
                    stored.get("train") if isinstance(stored, dict) else None, record["train"]
                )
                raise ValueError(
                    f"{config_path} holds another run's settings ({differing}); resume with the "
                    "same settings or choose another --out"
                )
            return
        if occupied:
            raise ValueError(f"{self.out} has no config.json: it is not a run directory")
        self.out.mkdir(parents=True, exist_ok=True)
        write_json(config_path, record)

    # ------------------------------------------------------------------ checkpoint
    def _checkpoint(self, episode: int) -> None:
        for name in (EPISODES_FILE, EVAL_FILE):  # on disk before the checkpoint records their rows
            csv_path = self.paths.get(name)
            if csv_path is not None and csv_path.exists():
                sync(csv_path)
        robot = self.robot.state_dict()
        write_torch(
            self.paths[CHECKPOINT_FILE],
            {
                "format": CHECKPOINT_FORMAT,
                "phase": self.phase,
                "episode": episode,
                **{key: robot[key] for key in ("network", "target", "learner", "memory", "rng")},
                # as text: a list of dicts pickles to other bytes after a resume (shared strings)
                "rows": csv_text(self.csv_columns, self.rows),
                "shaper": robot["shaper"],
                **(
                    {"evaluations": csv_text(EVAL_COLUMNS, self.eval_rows)}
                    if self.config.eval_every
                    else {}
                ),
                **(
                    {"humans": [h.state_dict() for h in self.human_learners]}
                    if self.human_learners
                    else {}
                ),
            },
        )

    def _restore(self) -> int:
        """Load the checkpoint if there is one; return the RL episodes already done.

        Every field is checked before use
        (:func:`~crowdnav_pz.agents.training.rundir.check_checkpoint`, ``episode`` within ``0 ..
        episodes``, as many CSV rows as episodes); anything that does not fit this run is a
        ``ValueError`` naming the file and the field.
        """
        path = self.paths[CHECKPOINT_FILE]
        if not path.exists():
            return 0
        state = read_torch(path, check_checkpoint)
        check_checkpoint_episode(path, state, self.config.episodes)
        fits = (RuntimeError, ValueError, KeyError, TypeError, AttributeError, IndexError,
                OverflowError)  # fmt: skip
        try:
            self.robot.load_training_state(state)
        except fits as error:
            raise ValueError(f"{path}: does not fit this run ({one_line(error)})") from None
        try:
            self.robot.rng.bit_generator.state = state["rng"]
        except fits as error:
            raise ValueError(
                f"{path}: rng is not this run's generator ({one_line(error)})"
            ) from None
        self.rows = parse_rows(state["rows"], path)
        if len(self.rows) != state["episode"]:
            raise ValueError(
                f"{path}: rows holds {len(self.rows)} episode row(s) for episode={state['episode']}"
            )
        check_episodes_csv(self.paths[EPISODES_FILE], self.csv_columns, self.rows, path)
        if self.config.eval_every:  # a checkpoint of an earlier version records none
            self.eval_rows = parse_rows(state.get("evaluations", ""), path)
            check_episodes_csv(
                self.paths[EVAL_FILE], EVAL_COLUMNS, self.eval_rows, path, numbered=False
            )
        try:
            self.shaper.load_state_dict(state["shaper"])
        except fits as error:
            raise ValueError(f"{path}: shaping state does not fit this run ({error})") from None
        humans = state.get("humans", [])
        if len(humans) != len(self.human_learners):
            raise ValueError(
                f"{path}: holds {len(humans)} learned human(s); this run has "
                f"{len(self.human_learners)}"
            )
        for learner, saved in zip(self.human_learners, humans, strict=True):
            try:
                learner.load_state_dict(saved)
            except fits as error:
                raise ValueError(
                    f"{path}: state of {learner.name} does not fit this run ({one_line(error)})"
                ) from None
        self.phase = int(state["phase"])
        return int(state["episode"])

    def _write_csv(self) -> None:
        with atomic_open(self.paths[EPISODES_FILE]) as handle:
            handle.write(csv_text(self.csv_columns, self.rows))
        if self.config.eval_every:
            with atomic_open(self.paths[EVAL_FILE]) as handle:
                handle.write(csv_text(EVAL_COLUMNS, self.eval_rows))

    # ------------------------------------------------------------------ phases
    def run(self, resume: bool = False) -> dict[str, Any]:
        """Imitation, RL, evaluation; returns the evaluation metrics."""
        previous = _install_sigint(self.request_stop)
        try:
            return drive(self.phases(resume))
        finally:
            _restore_sigint(previous)

    def phases(self, resume: bool = False) -> Generator[Learner, list[float], dict[str, Any]]:
        """:meth:`run` as a generator: it yields the robot's learner whenever its SGD steps
        after an RL episode are due and takes their losses back (:func:`drive` trains it
        alone; :func:`crowdnav_pz.agents.training.seeds.train_together` trains several seeds'
        learners in one batched step); it returns the evaluation metrics. Ctrl-C is the
        driver's to route to :meth:`request_stop`."""
        self._prepare_directory(resume)
        evaluation_path = self.paths[EVALUATION_FILE]
        if resume and evaluation_path.exists():
            return read_evaluation(evaluation_path)
        done = self._restore() if resume else 0
        record_start(self.out)  # provenance.json: the commit, versions, machine type
        remove_stale_temporaries(self.out)  # left by a writer killed before its rename
        try:
            if self.phase < PHASE_IL:
                self.imitate()
                self.phase = PHASE_IL
                for learner in (self.robot, *self.human_learners):
                    learner.copy_to_target()
                self._checkpoint(0)
            if self.phase < PHASE_RL:
                yield from self.reinforce_steps(start=done)
                self.phase = PHASE_RL
                write_torch(self.paths[MODEL_FILE], self.robot.network.state_dict())
                for index, human in enumerate(self.human_learners):
                    write_torch(self.paths[human_model_file(index)], human.network.state_dict())
                self._checkpoint(self.config.episodes)
            self._stop_if_requested("before evaluation; --resume runs it")
            self._close_recorder()
            metrics = self.test()
        finally:
            self._close_recorder()
        record = {"crowdnav_pz_version": __version__, **metrics}
        write_json(evaluation_path, record)
        return record

    def imitate(self) -> None:
        """Imitation learning from ORCA demonstrations (see the module docstring)."""
        config = self.config
        world = config.world
        demonstrator = ORCAPolicy(time_step=world.time_step, safety_space=config.il_safety_space)

        def robot(observation: np.ndarray, _: np.ndarray) -> np.ndarray:
            velocity = demonstrator.act(observation)
            return self.policy.to_action(velocity, observation)

        env = self.env if config.il_scenario == "same" else parallel_env(config.il_world)
        demonstrations = EpisodeCache()  # ORCA demonstrations are deterministic
        track = config.learned_humans  # the humans are ORCA here: their own demonstrations
        shaper_learns = bool(config.shaping_options.get("learn_from_demonstrations"))
        for episode in progress_bar(range(config.il_episodes), self.progress, "imitation episodes"):
            self._stop_if_requested("during imitation; --resume restarts imitation")
            seed = episode_seed(config.seed, PHASE_IL, episode)
            played = demonstrations.play(env, robot, self.humans, seed, track=track)
            if self.robot.stores(played.outcome):
                self.robot.push_returns(played.observations, played.rewards)
            if shaper_learns:
                replay_to_shaper(self.shaper, played)
            for human in self.human_learners:
                own = played.humans[human.name]
                if human.stores(own.outcome):
                    human.push_returns(own.observations, own.rewards)

        def stop() -> None:
            self._stop_if_requested("during imitation; --resume restarts imitation")

        def robot_epoch() -> None:
            fault_point("imitation.epoch")
            stop()

        self.robot.imitate(robot_epoch, self.progress, "imitation epochs")
        for human in self.human_learners:
            human.imitate(stop, self.progress, f"imitation epochs {human.name}")

    def reinforce(self, start: int = 0) -> None:
        """RL episodes ``start .. episodes - 1`` (see the module docstring)."""
        drive(self.reinforce_steps(start))

    def reinforce_steps(self, start: int = 0) -> Generator[Learner, list[float], None]:
        """:meth:`reinforce` as a generator: after storing each RL episode it yields the
        robot's learner, whose SGD steps are due, and takes their losses back."""
        config = self.config
        if start == 0:
            for learner in (self.robot, *self.human_learners):
                learner.start_reinforcement()
            self.rows = []
            self.eval_rows = []
        self.robot.sgd.learning_rate = config.rl_learning_rate
        self._write_csv()  # exactly the rows up to the checkpoint
        points = set(config.eval_points())
        if start == 0 and 0 in points:
            self.evaluate_during_training(0)
        bar = progress_bar(
            range(start, config.episodes),
            self.progress,
            "RL episodes",
            total=config.episodes,
            initial=start,
        )
        successes: list[bool] = [row["outcome"] == "success" for row in self.rows][-100:]
        for episode in bar:
            epsilon = config.epsilon(episode)

            def robot(
                observation: np.ndarray, world_state: np.ndarray, eps: float = epsilon
            ) -> np.ndarray:
                return self.policy.act(
                    observation, epsilon=eps, rng=self.robot.rng, world_state=world_state
                )

            learned = {h.name: h.actor(epsilon) for h in self.human_learners}
            played = self._play_rl(robot, episode, learned)
            self.robot.store(
                played.outcome,
                played.observations,
                played.rewards + played.shaping,
                played.final_observation,
            )
            losses = yield self.robot  # its train_due(), here or batched with other seeds
            self.robot.end_episode(episode)
            row = episode_row(episode, played, epsilon, losses, config, self.shaper.summary())
            for human in self.human_learners:
                track = played.humans[human.name]
                losses = human.learn(
                    episode,
                    track.outcome,
                    track.observations,
                    track.rewards + track.shaping,
                    track.final_observation,
                )
                row.update(human_row(human.name, human.discount, track, losses))
            fault_point("rl.episode")
            self.rows.append(row)
            append_text(self.paths[EPISODES_FILE], csv_text(self.csv_columns, [row], header=False))
            if episode + 1 in points:
                self.evaluate_during_training(episode + 1)
            successes = [*successes[-99:], played.outcome == "success"]
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(
                    eps=f"{epsilon:.3f}", success=f"{np.mean(successes):.2f}", ret=row["return"][:7]
                )
            finished = episode + 1
            if finished % config.checkpoint_every == 0 or self._stop_requested:
                self._checkpoint(finished)
            if self._stop_requested and finished < config.episodes:
                raise TrainingInterrupted(
                    f"stopped after RL episode {finished} of {config.episodes}; a checkpoint is in "
                    f"{self.paths[CHECKPOINT_FILE]}: continue with --resume"
                )

    def _play_rl(
        self,
        robot: Callable[[np.ndarray, np.ndarray], np.ndarray],
        episode: int,
        learned: dict[str, AgentActor] | None = None,
    ) -> Episode:
        """One RL episode, through the recorder when it asks for this one."""
        seed = episode_seed(self.config.seed, PHASE_RL, episode)
        recording = self.record(self.env, episode) if self.record is not None else None
        extra: dict[str, Any] = {}
        if learned:
            extra = {
                "learned": learned,
                "human_shapers": {h.name: h.shaper for h in self.human_learners},
            }
        if recording is None:
            return play_episode(self.env, robot, self.humans, seed, self.shaper, **extra)
        with recording as env:
            policy = self.policy

            def annotate(values: dict[str, float]) -> None:
                env.annotate(**values, value=policy.last_value)

            return play_episode(env, robot, self.humans, seed, self.shaper, annotate, **extra)

    def evaluate_during_training(self, episode: int) -> dict[str, str]:
        """The greedy evaluation after ``episode`` RL episodes (see the module docstring):
        its row is appended to ``eval.csv`` and :attr:`eval_rows`, and returned."""
        config = self.config
        if self._evaluation is None:
            policy = make_robot_policy(config, self.robot.network)  # its own caches, same weights
            policy.lookahead_shaping = self.policy.lookahead_shaping  # as the final test
            learned = {h.name: make_human_policy(config, h.network) for h in self.human_learners}
            self._evaluation = (policy, eval_seeds(config), human_policy(config), learned)
        policy, seeds, humans, learned = self._evaluation
        fault_point("evaluation.point")
        metrics = evaluate_batched(policy, config, seeds, humans, learned=learned)
        env_steps = sum(int(row["steps"]) for row in self.rows)
        row = eval_row(episode, env_steps, metrics)
        self.eval_rows.append(row)
        append_text(self.paths[EVAL_FILE], csv_text(EVAL_COLUMNS, [row], header=False))
        return row

    def test(self, episodes: int | None = None) -> dict[str, Any]:
        """Greedy evaluation episodes, no learning; the paper's metrics (and the humans')."""
        config = self.config
        count = config.test_episodes if episodes is None else episodes
        return evaluate_policy(
            self.policy,
            config,
            count,
            self.progress,
            self.humans,
            self.env,
            learned={h.name: h.policy for h in self.human_learners},
        )

    # ------------------------------------------------------------------ helpers
    def _close_recorder(self) -> None:
        """Let a recorder that keeps files open across episodes (``close()``) write them."""
        close = getattr(self.record, "close", None)
        if close is not None:
            close()

    def request_stop(self) -> None:
        """Stop at the next episode boundary with a checkpoint (what Ctrl-C does)."""
        self._stop_requested = True

    def _stop_if_requested(self, where: str) -> None:
        if self._stop_requested:
            raise TrainingInterrupted(f"stopped {where}")


def drive(steps: Generator[Learner, list[float], Any]) -> Any:
    """Run a :meth:`Trainer.phases` or :meth:`Trainer.reinforce_steps` generator alone: each
    yielded learner trains its due SGD steps itself; return the generator's result."""
    try:
        learner = next(steps)
        while True:
            learner = steps.send(learner.train_due())
    except StopIteration as stop:
        return stop.value


def _install_sigint(callback: Callable[[], None]) -> Any:
    try:
        return signal.signal(signal.SIGINT, lambda signum, frame: callback())
    except ValueError:  # not the main thread: no handler, SIGINT stays the default
        return None


def _restore_sigint(previous: Any) -> None:
    if previous is not None:
        signal.signal(signal.SIGINT, previous)
