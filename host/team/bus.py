"""The message bus between agents: a small interface and its in-process implementation.

Semantics any implementation must keep:

* ``publish`` during tick k; ``deliver`` at the end of the tick makes everything published since
  the previous ``deliver`` visible at once, so every agent acts on the same information at tick
  k + 1 whatever order the agents run in;
* error messages go to the robots that subscribed to the sender (``subscribe_errors``), status
  messages to every subscriber, the sender included (so every agent's team clock sees the same ζ);
* ``errors(robot)`` is a mailbox: the newest ErrorMessage per sender; ``status(robot)`` the newest
  StatusMessage per sender (retained); ``status_events(robot)`` the status messages delivered by the
  latest ``deliver`` only.

A deployment over a pub/sub engine (retained status topic, per-robot error topics) implements the
same calls.  ``drop`` (optional) lets tests lose messages deterministically.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Protocol

from host.errors import BusError
from host.team.messages import AgentMessage, ErrorMessage, StatusMessage


class Bus(Protocol):
    def subscribe_errors(self, robot: int, senders: Iterable[int]) -> None: ...

    def publish(self, msg: AgentMessage) -> None: ...

    def deliver(self) -> None: ...

    def errors(self, robot: int) -> Mapping[int, ErrorMessage]: ...

    def status(self, robot: int) -> Mapping[int, StatusMessage]: ...

    def status_events(self, robot: int) -> Sequence[StatusMessage]: ...


class InProcessBus:
    """Deterministic in-process bus; see the module docstring."""

    def __init__(self, subscribers: Iterable[int]) -> None:
        ids = list(subscribers)
        self._error_boxes: dict[int, dict[int, ErrorMessage]] = {r: {} for r in ids}
        self._status_boxes: dict[int, dict[int, StatusMessage]] = {r: {} for r in ids}
        self._events: dict[int, list[StatusMessage]] = {r: [] for r in ids}
        self._routes: dict[int, list[int]] = {r: [] for r in ids}  # sender -> error subscribers
        self._pending: list[AgentMessage] = []
        self.published = 0
        self.dropped = 0
        self.drop: Callable[[AgentMessage, int], bool] | None = None  # True: lose msg for receiver

    def _check(self, robot: int) -> None:
        if robot not in self._error_boxes:
            raise BusError(f"robot {robot} is not a subscriber of this bus")

    def subscribe_errors(self, robot: int, senders: Iterable[int]) -> None:
        self._check(robot)
        for s in senders:
            self._check(s)
            if robot not in self._routes[s]:
                self._routes[s].append(robot)

    def publish(self, msg: AgentMessage) -> None:
        self._check(msg.sender)
        self._pending.append(msg)
        self.published += 1

    def deliver(self) -> None:
        pending, self._pending = self._pending, []
        for events in self._events.values():
            events.clear()
        drop = self.drop
        for msg in pending:
            if isinstance(msg, ErrorMessage):
                for robot in self._routes[msg.sender]:
                    if drop is not None and drop(msg, robot):
                        self.dropped += 1
                        continue
                    self._error_boxes[robot][msg.sender] = msg
            else:
                for robot, box in self._status_boxes.items():
                    if drop is not None and drop(msg, robot):
                        self.dropped += 1
                        continue
                    box[msg.sender] = msg
                    self._events[robot].append(msg)

    def errors(self, robot: int) -> Mapping[int, ErrorMessage]:
        self._check(robot)
        return self._error_boxes[robot]

    def status(self, robot: int) -> Mapping[int, StatusMessage]:
        self._check(robot)
        return self._status_boxes[robot]

    def status_events(self, robot: int) -> Sequence[StatusMessage]:
        self._check(robot)
        return self._events[robot]
