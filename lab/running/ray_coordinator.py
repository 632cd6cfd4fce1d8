"""The Ray actor between a sweep and its tasks, in a module of its own that imports nothing: the
actor's process (on the sweep's machine) loads this file alone, not torch and the engine that the
tasks need, so a sweep's start waits on one import of those per task, not one more for the actor."""

from __future__ import annotations


class Coordinator:
    """A Ray actor between the sweep and its tasks: progress goes up, a stop request goes down."""

    def __init__(self) -> None:
        self.stop, self.progress = False, []

    def report(self, steps: int, returns: list[float]) -> None:
        self.progress.append((steps, returns))

    def drain(self) -> list[tuple[int, list[float]]]:
        progress, self.progress = self.progress, []
        return progress

    def request_stop(self) -> None:
        self.stop = True

    def stop_requested(self) -> bool:
        return self.stop
