"""The runtime: one multi-rate loop in simulated time over a :class:`RobotBackend`.

Each control period (``backend.control_dt``, 20 ms for the sim), in this order:

1. the worker publishes the jobs due at this time (:class:`~pps_bt.skills.worker.Worker`);
2. the perception callbacks due at this time (each at its own period);
3. the tree, when a tick is due (every ``tree_period_s``, 10 Hz by default): the speech
   channel is polled once, the tree ticked once, its cost timed; a stop requested during
   the tick is carried out before the period goes on;
4. one observation (:meth:`Observation.from_backend`), every reactive callback (the
   reactive arm's controller step), every active skill's ``step(obs)``;
5. ``backend.step()``.

The tree runs *between* periods and only polls: a tick never waits for a planner (jobs
run in the worker) and the reactive path (4) runs every period whatever the tree does.
Everything is scheduled on the simulated clock, so a run is deterministic by seed.

``stop()`` (the API, or a "stop" the tree routes through the context) cancels every
active skill, calls the stop hooks (the reactive arm's hold) and commands every arm and
torso joint to its measured position, all before the next ``backend.step()``: the arm
holds within one control period. The run then ends with the outcome ``"stopped"``.
"""

from __future__ import annotations

import threading
import time as _time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import py_trees

from pps_bt.behaviors.context import SkillSet, SpeechChannel, TaskContext
from pps_bt.behaviors.errors import BehaviorConfigError
from pps_bt.knowledge import OPC
from pps_bt.robot.backend import RobotBackend
from pps_bt.skills.skill import Observation
from pps_bt.skills.worker import Worker

__all__ = ["ReactiveArmLike", "RunResult", "Runtime", "TickStats", "TraceEntry"]

_EPS = 1e-9
Status = py_trees.common.Status


@dataclass(frozen=True)
class TraceEntry:
    """A node's status change, seen after a tick.

    Attributes:
        time_s: simulated time of the tick [s].
        node: the node's name.
        status: its new status (``"SUCCESS"``, ``"FAILURE"``, ``"RUNNING"``, ``"INVALID"``).
        message: its feedback message then.
    """

    time_s: float
    node: str
    status: str
    message: str


@dataclass(frozen=True)
class TickStats:
    """Cost of the tree's ticks [s].

    The cost is the CPU time of the thread that ticks (what the tick computes); the wall
    time of a tick also counts waiting: for the interpreter lock while a worker thread
    plans, and for the cores other processes use. Both are kept.

    Attributes:
        count: ticks.
        p50_s, p99_s, max_s: median, 99th percentile and worst tick cost, CPU time [s].
        wall_p50_s, wall_p99_s: median and 99th percentile of the ticks' wall time [s].
    """

    count: int
    p50_s: float
    p99_s: float
    max_s: float
    wall_p50_s: float = 0.0
    wall_p99_s: float = 0.0

    @classmethod
    def of(cls, costs: Iterable[float], walls: Iterable[float] | None = None) -> TickStats:
        """Stats of the ticks' CPU costs [s] (and their wall times [s], when given)."""
        arr = np.asarray(list(costs), dtype=float)
        if arr.size == 0:
            return cls(0, 0.0, 0.0, 0.0)
        wall = np.asarray(list(walls), dtype=float) if walls is not None else arr
        if wall.size != arr.size:
            raise BehaviorConfigError(f"{wall.size} wall times for {arr.size} tick costs")
        return cls(int(arr.size), float(np.percentile(arr, 50)), float(np.percentile(arr, 99)),
                   float(arr.max()), float(np.percentile(wall, 50)),
                   float(np.percentile(wall, 99)))


@dataclass(frozen=True)
class RunResult:
    """How a run ended.

    Attributes:
        outcome: ``"success"``, ``"failure"``, ``"stopped"`` or ``"time_limit"``.
        status: the root's last status.
        message: the root's (or the stop's) last feedback.
        start_s, end_s: simulated times of the first and last period [s].
        periods: control periods run.
        ticks: tree ticks.
        tick_stats: cost of the ticks (CPU time of the ticking thread, and wall time).
        trace: every node status change, in order (deterministic by seed).
        transcript: ``(time_s, speaker, text)`` of the lines said and heard.
        tick_record: ``(time_s, cost_s)`` of every tick: its simulated time [s] and its
            CPU cost [s] (for the bench; not deterministic).
    """

    outcome: str
    status: str
    message: str
    start_s: float
    end_s: float
    periods: int
    ticks: int
    tick_stats: TickStats
    trace: tuple[TraceEntry, ...]
    transcript: tuple[tuple[float, str, str], ...]
    tick_record: tuple[tuple[float, float], ...] = ()

    def outcomes(self, *nodes: str) -> dict[str, str]:
        """The last SUCCESS/FAILURE of each named node (``"not run"`` if none):
        the sub-task table of §4.3.3 (``result.outcomes("Detect", "Plan", ...)``)."""
        out = {n: "not run" for n in nodes}
        for entry in self.trace:
            if entry.node in out and entry.status in ("SUCCESS", "FAILURE"):
                out[entry.node] = entry.status
        return out


class ReactiveArmLike(Protocol):
    """What :meth:`Runtime.add_arm` needs of an arm's reactive path (the skills'
    ``ReactiveArm`` fits): ``step()`` once per control period, ``hold()`` on a stop."""

    def step(self) -> object: ...

    def hold(self) -> None: ...


@dataclass
class _Periodic:
    name: str
    call: Callable[[float], Any]
    period_s: float | None
    next_due: float = 0.0
    calls: int = 0


@dataclass
class _Reactive:
    name: str
    step: Callable[[Observation], Any]
    on_stop: Callable[[], Any] | None
    calls: int = 0


@dataclass
class _Counters:
    periods: int = 0
    ticks: int = 0
    tick_costs: list[float] = field(default_factory=list)
    tick_walls: list[float] = field(default_factory=list)
    tick_times: list[float] = field(default_factory=list)


class Runtime:
    """The multi-rate loop (see the module docstring).

    Args:
        backend: the robot (sim, bag playback, real).
        opc: the robot's working memory.
        speech: the speech channel, or None.
        tree_period_s: period of the tree's ticks [s] (10 Hz); at least one control period.
        worker_threads: threads of the worker (0: jobs run inline; same results).
        hold_joints: the joints ``stop()`` holds at their measured positions; None: every
            joint of the backend except the neck's (the gaze owns those).
        robot_name, partner_name: agent names in the OPC.

    Register what runs in the loop before :meth:`run`:

    * :meth:`add_reactive` ``(step(obs), name, on_stop)`` — every control period
      (:meth:`add_arm` ``(arm, name)`` for a ``ReactiveArm``: ``arm.step()``, ``arm.hold()``);
    * :meth:`add_perception` ``(tick(now_s), name, period_s)`` — at its period;
    * skills: started by the tree's :class:`~pps_bt.behaviors.SkillBehaviour`\\ s and
      stepped through :attr:`skills` (a script may :meth:`SkillSet.activate` its own);
    * the tree: :meth:`run` ``(root or BehaviourTree, time_limit_s)``.
    """

    def __init__(self, backend: RobotBackend, opc: OPC, *, speech: SpeechChannel | None = None,
                 tree_period_s: float = 0.1, worker_threads: int = 1,
                 hold_joints: Iterable[str] | None = None, robot_name: str = "icub",
                 partner_name: str = "partner") -> None:
        dt = float(backend.control_dt)
        if not dt > 0:
            raise BehaviorConfigError(f"backend.control_dt = {dt} must be > 0 [s]")
        if not tree_period_s >= dt - _EPS:
            raise BehaviorConfigError(
                f"tree_period_s = {tree_period_s} is shorter than one control period ({dt} s)")
        self.backend = backend
        self.opc = opc
        self.tree_period_s = float(tree_period_s)
        self.worker = Worker(lambda: float(backend.time), threads=worker_threads)
        self.skills = SkillSet()
        names = tuple(backend.joint_names) if hold_joints is None else tuple(hold_joints)
        self.hold_joints = tuple(n for n in names if hold_joints is not None or "neck" not in n)
        self.context = TaskContext(
            opc=opc, clock=lambda: float(backend.time), skills=self.skills, worker=self.worker,
            gaze=backend, speech=speech, robot_name=robot_name, partner_name=partner_name,
            request_stop=self._request_stop)
        self._perception: list[_Periodic] = []
        self._reactive: list[_Reactive] = []
        self._stop_reason: str | None = None
        self._halted = False
        self.stopped_at_s: float | None = None
        self.cancelled: list[str] = []
        self._loop_thread: int | None = None

    # ------------------------------------------------------------------ registration
    def add_reactive(self, step: Callable[[Observation], Any], *, name: str,
                     on_stop: Callable[[], Any] | None = None) -> None:
        """Call ``step(obs)`` every control period, before the skills (the reactive arm);
        ``on_stop()`` on a stop (hold the arm)."""
        if any(r.name == name for r in self._reactive):
            raise BehaviorConfigError(f"a reactive callback named {name!r} is registered")
        self._reactive.append(_Reactive(name, step, on_stop))

    def add_arm(self, arm: ReactiveArmLike, *, name: str) -> None:
        """Step an arm's reactive path every control period (``arm.step()``, before the
        skills) and hold it on a stop (``arm.hold()``)."""
        self.add_reactive(lambda obs: arm.step(), name=name, on_stop=arm.hold)

    def add_perception(self, tick: Callable[[float], Any], *, name: str,
                       period_s: float | None = None) -> None:
        """Call ``tick(now_s)`` on the first period at or after each multiple of
        ``period_s`` [s] (None: every period; :meth:`PerceptionNode.tick` gates its own
        stages, so it can be registered with None)."""
        if period_s is not None and not (period_s > 0 and np.isfinite(period_s)):
            raise BehaviorConfigError(f"period_s = {period_s} must be a finite time > 0 [s]")
        if any(p.name == name for p in self._perception):
            raise BehaviorConfigError(f"a perception callback named {name!r} is registered")
        self._perception.append(_Periodic(name, tick, period_s))

    def calls(self, name: str) -> int:
        """How often the reactive or perception callback ``name`` ran."""
        for r in self._reactive:
            if r.name == name:
                return r.calls
        for p in self._perception:
            if p.name == name:
                return p.calls
        raise BehaviorConfigError(
            f"no callback {name!r}; registered: "
            f"{[r.name for r in self._reactive] + [p.name for p in self._perception]}")

    # ------------------------------------------------------------------ stop
    def _request_stop(self, reason: str) -> None:
        if self._stop_reason is None:
            self._stop_reason = reason

    def stop(self, reason: str = "stop requested") -> None:
        """Cancel every skill and hold the arm before the next control period.

        From the loop's own thread (a callback, a behaviour) it halts at once; from
        another thread (an operator's console) it only flags the stop, which the loop
        carries out at the start of its next period, so the backend is only ever
        commanded from the loop's thread.
        """
        self._request_stop(reason)
        if self._loop_thread is None or self._loop_thread == threading.get_ident():
            self._halt()

    def _halt(self) -> None:
        if self._halted:
            return
        self._halted = True
        self.stopped_at_s = float(self.backend.time)
        self.cancelled = self.skills.cancel_all()
        self.worker.cancel_all()
        for r in self._reactive:
            if r.on_stop is not None:
                r.on_stop()
        if self.hold_joints:
            q = self.backend.joint_positions(self.hold_joints)
            self.backend.set_joint_references(q)

    # ------------------------------------------------------------------ the loop
    def run(self, tree: py_trees.behaviour.Behaviour | py_trees.trees.BehaviourTree, *,
            time_limit_s: float) -> RunResult:
        """Run until the tree succeeds or fails, a stop, or ``time_limit_s`` [s] of
        simulated time have passed (the tree is then interrupted: its skills cancelled).

        The tree is set up here with ``setup(context=self.context)``. A runtime can run
        several trees one after the other (a stop applies to the run it happens in).
        """
        if not time_limit_s > 0:
            raise BehaviorConfigError(f"time_limit_s = {time_limit_s} must be > 0 [s]")
        bt = tree if isinstance(tree, py_trees.trees.BehaviourTree) else \
            py_trees.trees.BehaviourTree(tree)
        self._stop_reason, self._halted, self.stopped_at_s = None, False, None
        self.context.stop_requested = None
        bt.setup(context=self.context)
        self._loop_thread = threading.get_ident()
        try:
            return self._loop(bt, time_limit_s)
        finally:
            self._loop_thread = None

    def _loop(self, bt: py_trees.trees.BehaviourTree, time_limit_s: float) -> RunResult:
        backend = self.backend
        said_before = len(self.context.transcript)
        start = float(backend.time)
        end = start + time_limit_s
        next_tick = start
        counters = _Counters()
        trace: list[TraceEntry] = []
        last: dict[Any, str] = {}
        outcome = "time_limit"
        for p in self._perception:
            p.next_due = start
        while True:
            now = float(backend.time)
            self.worker.poll(now)
            for p in self._perception:
                if p.period_s is None or now >= p.next_due - _EPS:
                    p.call(now)
                    p.calls += 1
                    if p.period_s is not None:
                        while p.next_due <= now + _EPS:
                            p.next_due += p.period_s
            if self._stop_reason is None and now >= next_tick - _EPS:
                self.context.listen()
                t0, c0 = _time.perf_counter(), _time.thread_time()
                bt.tick()
                counters.tick_costs.append(_time.thread_time() - c0)
                counters.tick_walls.append(_time.perf_counter() - t0)
                counters.tick_times.append(now)
                counters.ticks += 1
                next_tick += self.tree_period_s
                self._record(bt.root, now, last, trace)
                root = bt.root.status
                if root in (Status.SUCCESS, Status.FAILURE) and self._stop_reason is None:
                    outcome = "success" if root is Status.SUCCESS else "failure"
                    break
            if self._stop_reason is not None:
                self._halt()
                bt.interrupt()
                self._record(bt.root, now, last, trace)
                outcome = "stopped"
                break
            if now >= end - _EPS:
                bt.interrupt()
                self.skills.cancel_all()
                self._record(bt.root, now, last, trace)
                break
            obs = Observation.from_backend(backend)
            for r in self._reactive:
                r.step(obs)
                r.calls += 1
            self.skills.step(obs)
            backend.step()
            counters.periods += 1
        if outcome == "stopped":
            # one more period applies the hold (the stop's "within one control period")
            backend.step()
            counters.periods += 1
        message = self._stop_reason if outcome == "stopped" else _outcome_message(bt.root)
        return RunResult(
            outcome=outcome, status=bt.root.status.name, message=message or "",
            start_s=start, end_s=float(backend.time), periods=counters.periods,
            ticks=counters.ticks, tick_stats=TickStats.of(counters.tick_costs, counters.tick_walls),
            trace=tuple(trace), transcript=tuple(self.context.transcript[said_before:]),
            tick_record=tuple(zip(counters.tick_times, counters.tick_costs, strict=True)))

    @staticmethod
    def _record(root: py_trees.behaviour.Behaviour, now: float, last: dict[Any, str],
                trace: list[TraceEntry]) -> None:
        for node in root.iterate():
            status = node.status.name
            if last.get(node.id) != status:
                last[node.id] = status
                trace.append(TraceEntry(now, node.name, status, node.feedback_message))

    def close(self) -> None:
        """Stop the worker's threads."""
        self.worker.shutdown()


def _outcome_message(root: py_trees.behaviour.Behaviour) -> str:
    """The first feedback on the way down from ``root`` through the running or last
    child of each composite (a guard or a sequence says nothing itself: the decorator
    or leaf that decided does)."""
    node: py_trees.behaviour.Behaviour | None = root
    while node is not None:
        if node.feedback_message:
            return str(node.feedback_message)
        if isinstance(node, py_trees.decorators.Decorator):
            node = node.decorated
        elif isinstance(node, py_trees.composites.Composite):
            node = node.current_child
        else:
            node = None
    return ""
