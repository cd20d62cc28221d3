"""An agent flown by an external ROS 2 node: ``vgai agent --ids I --controller ros2``.

A ROS 2 node (any stack, any language, over rmw_zenoh) publishes ``geometry_msgs/msg/Twist`` on
``/vgai/drone_<i>/cmd``; this agent process subscribes to that topic's rmw_zenoh key
(``runtime.ros2``), with its own liveliness tokens (node ``vgai_agent``, one ``MS`` per drone),
and turns the latest command into the drone's action. Everything else is an ordinary agent: it
gets its observation and inbox from the world, answers on its own keys with its own
credentials, and the world's deadline and fallback apply to it like to any agent.

Command semantics (docs/ROS2.md): ``linear.x``, ``linear.y`` are a velocity setpoint in m/s in
the world frame (``linear.z`` and ``angular`` are ignored: the drones fly at one altitude and do
not rotate). The action is the acceleration that closes the gap in ``tau`` seconds,
u = (v_cmd - v) / tau, saturated at the plant's limit: what a drone's velocity controller
does with a Twist. The latest command holds (zero-order hold) until a newer one arrives; a
command older than ``stale`` wall seconds is no command: the step raises
``PolicyUnavailable`` and the world applies its fallback (counted ``policy_error``). The agent
broadcasts what the position-based controller broadcasts, its state (r, v, u), so its
neighbours see it where it is; neighbours running another controller get a message not theirs.
The agent declares itself to the world only once a first command has arrived.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np
import zenoh

from vgai_agent.neighbour_state import STATE_LEN, encode_state
from vgai_world.core.constants import U_MAX
from vgai_world.core.controller import AgentObs, Message, PolicyUnavailable
from vgai_world.core.dynamics import saturate
from vgai_world.runtime import ros2
from vgai_world.runtime import ros2_cdr as cdr
from vgai_world.runtime.declarations import undeclare_all

log = logging.getLogger(__name__)

TAU_S = 0.1
"""Velocity-tracking time constant: 10 steps of T_s, fast against the flock's motion (seconds)
yet well inside the plant's saturation for setpoints of a few m/s."""
STALE_S = 1.0
"""A command older than this (wall seconds) no longer flies the drone: ten times the 10 Hz at
which teleoperation and planners usually publish Twist."""
NODE = "vgai_agent"


class Ros2Commands:
    """The latest Twist per drone from ``/vgai/drone_<i>/cmd``; a context manager over the
    subscriptions and their liveliness tokens. Thread-safe; a payload that is not a Twist is
    dropped and counted (``malformed``), logged once per drone."""

    def __init__(self, session: zenoh.Session, ids: Sequence[int],
                 domain: int = ros2.DEFAULT_DOMAIN,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.session, self.ids, self.domain = session, list(ids), ros2.check_domain(domain)
        self.clock = clock
        self._latest: dict[int, tuple[np.ndarray, float]] = {}
        self._lock = threading.Lock()
        self._first = threading.Event()
        self.received = dict.fromkeys(self.ids, 0)
        self.malformed = dict.fromkeys(self.ids, 0)
        self._decls: list = []

    def __enter__(self) -> Ros2Commands:
        zid = str(self.session.zid())
        self._decls.append(self.session.liveliness().declare_token(
            ros2.node_token(self.domain, zid, 0, NODE)))
        for eid, i in enumerate(self.ids, start=1):
            topic = ros2.cmd_topic(i)
            self._decls.append(self.session.declare_subscriber(
                ros2.topic_key(self.domain, topic, ros2.TWIST), self._on_cmd(i)))
            self._decls.append(self.session.liveliness().declare_token(ros2.entity_token(
                self.domain, zid, 0, eid, "MS", NODE, topic, ros2.TWIST)))
        return self

    def __exit__(self, *exc: object) -> None:
        undeclare_all(reversed(self._decls))

    def _on_cmd(self, i: int) -> Callable[[zenoh.Sample], None]:
        def on_cmd(sample: zenoh.Sample) -> None:
            try:
                linear, _ = cdr.read_twist(sample.payload.to_bytes())
            except cdr.CdrError as e:
                with self._lock:
                    self.malformed[i] += 1
                    first = self.malformed[i] == 1
                if first:
                    log.warning("drone %d: dropped a command that is not a Twist (%s); "
                                "further ones are only counted", i, e)
                return
            with self._lock:
                self._latest[i] = (linear[:2].copy(), self.clock())
                self.received[i] += 1
            self._first.set()
        return on_cmd

    def set(self, i: int, linear_xy: np.ndarray) -> None:
        """Record a command for drone i as if it had arrived now (tests, other front-ends)."""
        with self._lock:
            self._latest[i] = (np.asarray(linear_xy, float)[:2].copy(), self.clock())
            self.received[i] = self.received.get(i, 0) + 1
        self._first.set()

    def latest(self, i: int) -> tuple[np.ndarray, float] | None:
        """(velocity setpoint (2,), its age in seconds) of drone i, None before the first."""
        with self._lock:
            got = self._latest.get(i)
        return None if got is None else (got[0], self.clock() - got[1])

    def wait_first(self, timeout: float) -> bool:
        """Whether any command arrived within ``timeout`` seconds."""
        return self._first.wait(timeout)


class Ros2CmdAgent:
    """Drone i's per-agent policy (module docstring)."""

    def __init__(self, i: int, commands: Ros2Commands, tau: float = TAU_S,
                 stale: float = STALE_S, u_limit: float = U_MAX) -> None:
        self.i, self.commands, self.tau, self.stale, self.u_limit = (
            i, commands, tau, stale, u_limit)

    def reset(self) -> None:
        pass

    def step(self, obs: AgentObs, inbox: Sequence[Message]) -> tuple[np.ndarray, np.ndarray]:
        got = self.commands.latest(self.i)
        if got is None or got[1] > self.stale:
            why = "none yet" if got is None else f"the last is {got[1]:.1f} s old"
            raise PolicyUnavailable(f"drone {self.i}: no command on {ros2.cmd_topic(self.i)} "
                                    f"within {self.stale:g} s ({why})")
        u = saturate((got[0] - obs.velocity) / self.tau, self.u_limit)
        return u, encode_state(obs.position, obs.velocity, u)


class Ros2CmdController:
    """The ``ros2`` controller of ``vgai agent``: every hosted drone flown from ROS 2."""

    name = "ros2"
    needs_images = False
    decentralized = True
    payload_nbytes = STATE_LEN * 8

    def __init__(self, commands: Ros2Commands, tau: float = TAU_S, stale: float = STALE_S,
                 u_limit: float = U_MAX) -> None:
        self.commands, self.tau, self.stale, self.u_limit = commands, tau, stale, u_limit

    @classmethod
    def from_config(cls, cfg, commands: Ros2Commands, stale: float = STALE_S
                    ) -> Ros2CmdController:  # cfg: FlockConfig
        return cls(commands, stale=stale, u_limit=cfg.u_limit)

    def reset(self, n: int) -> None:
        pass

    def agent_policy(self, i: int) -> Ros2CmdAgent:
        return Ros2CmdAgent(i, self.commands, self.tau, self.stale, self.u_limit)


__all__ = ["STALE_S", "TAU_S", "Ros2CmdAgent", "Ros2CmdController", "Ros2Commands"]
