"""Behaviours around worker jobs (planning) and the scene they were planned for."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import py_trees

from pps_bt.behaviors.base import ContextBehaviour, ContextDecorator, Status
from pps_bt.behaviors.conditions import find_object, held_objects
from pps_bt.behaviors.context import GoalInputs
from pps_bt.behaviors.errors import GoalUnavailable
from pps_bt.behaviors.idioms import feedback
from pps_bt.behaviors.params import fill, task_params
from pps_bt.errors import PPSBTError
from pps_bt.skills.worker import Job, JobStatus

__all__ = ["RunJob", "SceneUnchanged", "scene_positions"]


class RunJob(ContextBehaviour):
    """Run a job in the context's worker: RUNNING until its declared sim time, then
    ``on_done(value)`` decides (None: SUCCESS; a message: FAILURE with it).

    Args:
        make: builds, from the OPC and task parameters, the function the worker runs (it
            should copy what it needs: it runs off the tick); raise
            :class:`GoalUnavailable` when there is nothing to plan for now.
        latency_s: simulated time the job takes [s] (its result is visible then).
        on_done: receives the value (store the plan somewhere the next behaviour reads).

    A job that raises a :class:`~pps_bt.errors.PPSBTError` is a FAILURE with its message;
    any other exception is a bug and is raised from ``update``. Preempted, the job is
    cancelled.
    """

    def __init__(self, name: str, make: Callable[[GoalInputs], Callable[[], Any]],
                 latency_s: float, on_done: Callable[[Any], str | None]) -> None:
        super().__init__(name)
        self.make, self.latency_s, self.on_done = make, latency_s, on_done
        self.job: Job[Any] | None = None
        self._no_job: str | None = None

    def initialise(self) -> None:
        """Submit the job."""
        context = self.context
        self._no_job, self.job = None, None
        try:
            fn = self.make(GoalInputs(context, task_params(), context.now))
        except GoalUnavailable as error:
            self._no_job = str(error)
            return
        assert context.worker is not None
        self.job = context.worker.submit(fn, self.latency_s, name=self.name)

    def update(self) -> Status:
        """Poll the job."""
        if self.job is None:
            self.feedback_message = f"nothing to run: {self._no_job}"
            return Status.FAILURE
        status = self.job.poll(self.context.now)
        if status is JobStatus.RUNNING:
            self.feedback_message = f"running until t = {self.job.ready_s:.2f} s"
            return Status.RUNNING
        if status is JobStatus.FAILED:
            error = self.job.error
            if not isinstance(error, PPSBTError):
                raise error if error is not None else RuntimeError("job failed")
            self.feedback_message = f"{self.name} failed: {error}"
            return Status.FAILURE
        if status is JobStatus.CANCELLED:
            self.feedback_message = f"{self.name} cancelled"
            return Status.FAILURE
        verdict = self.on_done(self.job.value)
        if verdict is not None:
            self.feedback_message = verdict
            return Status.FAILURE
        self.feedback_message = f"{self.name} done"
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        """Cancel a job still running when preempted."""
        if new_status is Status.INVALID and self.job is not None:
            self.job.cancel()


def scene_positions(opc: Any) -> dict[str, np.ndarray]:
    """``object name -> position`` [m, root frame] of every present, localised object."""
    return {o.name: np.asarray(o.position) for o in opc.objects()
            if o.present and o.position is not None}


class SceneUnchanged(ContextDecorator):
    """Fail the child when the scene changes under it: an object appears, disappears, or
    moves more than ``tolerance_m`` [m] from where it was when the child started (the
    plan is then stale and a parent re-plans). Objects the robot or the partner holds
    (:func:`~pps_bt.behaviors.conditions.held_objects`) move with the hand and are
    ignored, and so is ``ignore`` (a template: the object the child itself grasps, which
    its hand covers and lifts before the robot notes it holds it, and any second track
    perception makes of it under the hand: an object with its label)."""

    def __init__(self, child: py_trees.behaviour.Behaviour, tolerance_m: float = 0.05,
                 name: str = "Scene unchanged", ignore: str | None = None) -> None:
        super().__init__(name, child)
        self.tolerance_m = tolerance_m
        self.ignore = ignore
        self._scene: dict[str, np.ndarray] = {}

    def _now(self) -> tuple[dict[str, np.ndarray], set[str]]:
        opc = self.context.opc
        held = held_objects(opc)
        if self.ignore is not None:
            name = fill(self.ignore)
            found = find_object(opc, name)
            held.add(found.name if found is not None else name)
            label = found.label if found is not None and found.label else name
            held.update(o.name for o in opc.objects() if o.label in (name, label))
        return {k: v for k, v in scene_positions(opc).items() if k not in held}, held

    def initialise(self) -> None:
        """Remember the scene."""
        self._scene = self._now()[0]

    def update(self) -> Status:
        """The child's status, or FAILURE naming what changed."""
        now, held = self._now()
        changed = sorted((set(now) ^ set(self._scene)) - held)
        changed += sorted(k for k in set(now) & set(self._scene)
                          if np.linalg.norm(now[k] - self._scene[k]) > self.tolerance_m)
        if changed and self.decorated.status is Status.RUNNING:
            self.feedback_message = f"scene changed ({', '.join(changed)}): re-plan"
            return Status.FAILURE
        self.feedback_message = feedback(self.decorated)
        return self.decorated.status
