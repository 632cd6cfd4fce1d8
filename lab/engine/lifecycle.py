"""A batch's runs from start to end: each run's files opened as it starts, a checkpoint at episode 0,
and after every update the health checks, the rows written, the evaluations that are due, and each
run completed or checkpointed; how a run ends (completed, interrupted, failed), and what a stop, a
second signal or a crash of the script leaves."""

from __future__ import annotations

from lab.engine.batch import Batch
from lab.engine.checkpoints import Checkpointer, serialised
from lab.engine.evaluation_schedule import EvaluationSchedule
from lab.engine.health import Health
from lab.engine.ledger import Ledger, Played
from lab.engine.logbook import Logbook
from lab.engine.provenance import process_state, run_info
from lab.engine.reporting import ProgressReport, Report
from lab.engine.sinks import Sinks
from lab.engine.tracked import Tracked
from lab.envs import EnvPool
from lab.files.writing import RunFileError

from collections.abc import Callable

from torch import nn

OnEnd = Callable[[int, str, "str | None"], None]  # (job index, status, error) when a run ends
KEPT = "; its checkpoint and rows are kept, and the same command resumes it once that is mended"


class Lifecycle:
    """The lifecycle of the runs of ``batch``, which play in ``envs``, are counted in the ``ledger``
    and have their ended episodes in the ``logbook``. It makes the parts that act between two
    updates, and is the only one to use them: ``health``, ``evaluations`` (the schedule),
    ``checkpoints``, ``sinks`` (the rows' files) and ``progress`` (what goes to ``report``).
    ``parts`` hold a piece of each run's checkpoint (the caller's join them: a rollout's episodes
    under way); a resumed run's pieces are handed back as the batch is made. ``tracked`` is what
    the script registers (``track``)."""

    def __init__(self, batch: Batch, envs: EnvPool, ledger: Ledger, logbook: Logbook, report: Report,
                 on_end: OnEnd | None, parts: dict[str, object]) -> None:
        jobs, self.args = batch.jobs, batch.args
        self.envs, self.ledger, self.logbook = envs, ledger, logbook
        self.health, self.evaluations = Health(self.args, batch.size), EvaluationSchedule(jobs, self.args)
        self.checkpoints = Checkpointer(jobs)
        self.parts = {"ledger": ledger, "streams": batch, "envs": envs, "evaluation": self.evaluations,
                      "health": self.health, **parts}  # each holds a piece of a run's checkpoint
        self.checkpoints.restore_resumed(self.parts)
        state = process_state()
        resumed = [None if c is None else ledger.last_row(k) for k, c in enumerate(self.checkpoints.loaded)]
        self.sinks = Sinks(jobs, [run_info(j, state) for j in jobs], resumed, self.evaluations.done.tolist())
        self.progress = ProgressReport(report, self.args.total_steps, ledger.env_steps)
        self.tracked: Tracked | None = None
        self._on_end = on_end

    def track(self, actor: nn.Module | None, others: dict[str, object]) -> None:
        """Hold what the script learns (``runs.track``): from now on checkpointed with each run, its
        networks checked after every update. Each resumed run gets its piece back; one whose piece
        does not fit fails."""
        self.tracked = self.parts["learned"] = Tracked(actor, others)
        self.health.watch(actor)
        for k in self.checkpoints.restore_resumed({"learned": self.tracked}):
            self.end(k, "failed", self.checkpoints.load_errors[k])

    def start(self) -> None:
        """Check what each resumed run needs, its checkpoint loaded and the rows it counts; a run
        whose resume fails fails alone, its files as they were. Nothing is written yet."""
        self.ledger.start_clock()
        self.sinks.open_boards(self.ledger.env_steps.tolist())
        for k in range(len(self.ledger.env_steps)):
            try:
                if self.checkpoints.load_errors[k]:
                    raise RunFileError(self.checkpoints.load_errors[k])
                self.sinks[k].check()
            except RunFileError as exc:
                self.resume_failed(k, str(exc))

    def begin(self) -> None:
        """Before the first step, once the script has registered what it learns (and so each resumed
        run's checkpoint is restored whole): each run writes its JSON (``running``) and opens its
        CSVs, a resumed run's cut back to its checkpoint; each new run saves a checkpoint at episode
        0, so that a killed run always has one to resume from. A run whose files fail fails alone."""
        if self.tracked is None:
            raise RuntimeError("the script must call runs.track() before it steps the runs")
        for k in self.ledger.going():
            try:
                self.sinks[k].start(**self.ledger.counters(k))
            except RunFileError as exc:
                self.end(k, "failed", str(exc))
        for k in self.ledger.going():
            if not self.checkpoints.begun(k) and self.checkpoints.due(k):
                self.save_checkpoint(k)

    def episodes_ended(self, runs: list[int]) -> None:
        """After an update: check it for non-finite values, then write the rows of each run's
        episodes since its last update; a run that has its steps (or whose gradient stays small,
        with ``--stop-grad-norm``) completes, one with a non-finite value or whose rows cannot be
        written (a full disk) fails."""
        finite = self.health.finite_parameters(self.tracked.parameters)
        for k in runs:
            self._write_rows(k, self.logbook.take(k), finite[k])
        for k, error in self.sinks.flush_if_due(self.ledger.going()):
            self.end(k, "failed", error)
        going = [k for k in runs if self.ledger.running(k)]
        self.health.check_gradient_norms(going, self.tracked.actor)
        completing = [k for k in going
                      if self.ledger.env_steps[k] >= self.args.total_steps[k] or self.health.stop_reason[k]]
        self._evaluate([k for k in going if k not in completing
                        and self.evaluations.due(k, self.ledger.env_steps[k])])
        self._evaluate([k for k in completing if self.args.final_eval_episodes[k]], final=True)
        for k in [k for k in going if self.ledger.running(k)]:  # not one whose evaluation row failed
            if k in completing:
                self._save_model(k)
                if self.ledger.running(k):
                    self.end(k, "completed", None)
            elif self.checkpoints.due(k):
                self.save_checkpoint(k)
        self.progress.flush_if_due()

    def _write_rows(self, run: int, rows: list[tuple[Played, dict]], finite: bool) -> None:
        """The rows of a run's episodes since its last update, unless a value is not finite: then
        the run fails, and none of the update's rows from there on is written."""
        for (episode, env_steps, episode_return, length), metrics in rows:
            bad = self.health.bad_metric(metrics)
            if bad:
                self.end(run, "failed", f"{bad} at episode {episode} (env step {env_steps})")
                return
            if not finite:
                last, last_steps = rows[-1][0][:2]
                self.end(run, "failed", "a network parameter is not finite after the update of "
                         f"episode {last} (env step {last_steps})")
                return
            try:
                self.sinks.row(run, episode, env_steps, episode_return, length, metrics,
                                 self.ledger.wall_seconds(run))
            except RunFileError as exc:  # a full disk: this run fails, the others go on
                self.end(run, "failed", str(exc))
                return
            self.ledger.wrote(run, episode, env_steps)
            self.progress.episode(run, episode_return, env_steps)

    def _evaluate(self, runs: list[int], final: bool = False) -> None:
        """Evaluate the runs' current policies together, and write each run's evaluation row."""
        if not runs:
            return
        if self.tracked.actor is None:
            raise RuntimeError("evaluation needs the acting network: runs.track(actor=...)")
        for k, summary in self.evaluations.evaluate(runs, final, self.tracked.actor, self.envs.continuous,
                                                    self.ledger.env_steps):
            try:
                self.sinks.eval_row(k, int(self.ledger.env_steps[k]), summary, final)
            except RunFileError as exc:
                self.end(k, "failed", str(exc))

    def save_checkpoint(self, run: int) -> bool:
        """Save the run's checkpoint, its rows on the disk first; a run whose checkpoint cannot be
        written fails. Whether it was."""
        try:
            self.sinks[run].sync()
            self.checkpoints.save(run, self.checkpoints.state(run, self.parts), self.sinks[run])
        except RunFileError as exc:
            self.end(run, "failed", str(exc))
            return False
        return True

    def _save_model(self, run: int) -> None:
        """``seed_<s>.pt``: the run's final networks, written atomically as the run completes."""
        model = self.checkpoints.model(run, self.tracked, int(self.ledger.env_steps[run]))
        if model is None:
            return
        try:
            self.sinks[run].save_model(serialised(model))
        except RunFileError as exc:
            self.end(run, "failed", str(exc))

    def end(self, run: int, status: str, error: str | None) -> None:
        """Record how a run ended; if its files cannot be finished (a full disk), it failed. A
        resumed run that fails before its files are opened failed to resume: it keeps them."""
        record = self.sinks[run]
        if status == "failed" and record.resumed is not None and not record.started:
            self.resume_failed(run, error)
            return
        counters = self.ledger.counters(run)
        if status == "completed" and self.health.stop_reason[run]:
            counters["stop_reason"] = self.health.stop_reason[run]
        self._ended(run, *self.sinks.finish(run, status, error, counters))

    def resume_failed(self, run: int, error: str) -> None:
        """A run could not be resumed (its checkpoint damaged or unfit, its CSV short of rows): it
        fails, and its files stay as they were, to resume once the cause is mended."""
        error += KEPT
        self.sinks.keep_for_resume(run, error)
        self._ended(run, "failed", error)

    def _ended(self, run: int, status: str, error: str | None) -> None:
        self.ledger.ended(run, status, error)
        if self._on_end is not None:
            self.progress.flush()
            self._on_end(run, status, error)

    def abort(self, error: str) -> None:
        """The batch as a whole failed (an exception in the script): every run still going fails."""
        for k in self.ledger.going():
            self.end(k, "failed", error)

    def stop_now(self) -> None:
        """A second stop signal, mid-episode: each run still going closes its CSV (whole rows) and
        is ``interrupted``, to resume from its last checkpoint (its later rows are cut back then)."""
        for k in self.ledger.going():
            self.ledger.rewind(k)  # to the rows on disk
            self.end(k, "interrupted", None)
        self.progress.flush()

    def close(self) -> None:
        """End the runs still going: interrupted if a stop was requested (each saves its
        checkpoint), else the script ended early, which is a fault."""
        for k in self.ledger.going():
            if self.ledger.stopped and not self.ledger.in_episode[k]:
                if self.save_checkpoint(k):
                    self.end(k, "interrupted", None)
            else:
                self.end(k, "failed", "the training loop ended before the run's --total-steps")
        self.progress.flush()

    def release(self) -> None:
        """Close the environments, the evaluation's included, however the batch ended."""
        self.envs.close()
        self.evaluations.close()
