"""The one service runner: what every service process does around its own wiring.

A service's ``__main__`` parses its command line into a :class:`Launch` (``cli``), then its
``main(conf)`` opens a :class:`Service` and wires its shell to it. The runner owns, once for all
five: the Zenoh session (opened from the launch's config, closed last), every declaration and its
undeclaration (one ExitStack, undone in reverse order, so the liveliness token is the first thing
peers see vanish), SIGTERM/SIGINT (common.bus.Stopper), the process's scheduling and gc policy
(:class:`Policy`, each service's own choices), the health queryable (one HealthState shape for all)
and the log publisher, and the refusal message and exit code. The pattern follows the zenoh-python
examples: ``main(conf)`` apart from argument parsing, every resource in a ``with``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import gc
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Generic, Literal, TypeVar

import zenoh
import zenoh.ext

from common import bus
from common.bus import HealthState, Log, Stopper
from common.cell import load_service
from common.config import ConfigError
from common.messages import Keys, encode

C = TypeVar("C")
E = TypeVar("E")

EXIT_OK = 0
EXIT_FAILED = 1  # the service ran but its work failed (e.g. the recorder could not write)
EXIT_REFUSED = 2  # a refused config or command line (argparse's code too): hrc up never restarts it

GcPolicy = Literal["default", "freeze", "manual"]
LINK_TIMEOUT_S = 5.0  # no Zenoh link this long after the session opened: said in the log and health
LINK_POLL_S = 0.5
GIL_SWITCH_S = 0.0005
"""A thread waiting for the GIL gets it within 0.5 ms, not Python's 5 ms: the cycle services' choice."""


class Refusal(Exception):
    """The service cannot start safely with what it was given; the message says why and where."""

    def __init__(self, reason: str, code: int = EXIT_REFUSED) -> None:
        super().__init__(reason)
        self.code = code


def refuse(prog: str, exc: Refusal) -> int:
    """Say why on stderr, in the one form every service uses, and return the exit code."""
    print(f"{prog}: refusing to start: {exc}", file=sys.stderr, flush=True)
    return exc.code


@dataclasses.dataclass(frozen=True, eq=False)
class Launch(Generic[C]):
    """What a service's ``main()`` needs, parsed and validated: its config, its cell, its Zenoh config."""

    config: C
    keys: Keys
    zenoh: zenoh.Config
    config_path: str | None = None  # the YAML file the config came from (None: the defaults)
    connect: tuple[str, ...] = ()  # --connect endpoints (as given; the config file may name others)

    def with_config(self, config: C) -> Launch[C]:
        """The same launch with a changed config (a command-line override)."""
        return dataclasses.replace(self, config=config)


def parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """An argument parser with the options every service takes (docs/ARCHITECTURE.md)."""
    p = argparse.ArgumentParser(prog=prog, description=(doc or prog).splitlines()[0])
    bus.add_common_args(p)
    return p


def launch(args: argparse.Namespace, config_type: type[C]) -> Launch[C]:
    """The Launch of parsed common arguments, or a Refusal naming the field path and the reason."""
    try:
        config = load_service(args.config, config_type, args.cell)  # with its cell spec, if it has one
    except ConfigError as exc:
        raise Refusal(str(exc)) from None
    try:
        keys = Keys(args.cell)
    except ValueError as exc:
        raise Refusal(f"--cell: {exc}") from None
    try:
        zconf = bus.zenoh_config(args.zenoh, args.connect, args.listen, args.mode)
    except (zenoh.ZError, ValueError) as exc:
        raise Refusal(f"--zenoh {args.zenoh}: {exc}") from None
    return Launch(config=config, keys=keys, zenoh=zconf, config_path=args.config,
                  connect=tuple(args.connect or ()))


@dataclasses.dataclass(frozen=True)
class Policy:
    """How a service's process is scheduled and collected: each service's own choice, written once.

    ``gc``: "default" (Python's), "freeze" (collect, then freeze what start-up made: shorter
    collections), "manual" (also disable the collector; the cycle collects in its idle slack, and
    it is enabled again on the way out).
    """

    switch_interval_s: float | None = None  # the GIL switch interval; None keeps Python's
    rt_priority: int | None = None  # SCHED_FIFO for the cycle thread; None: normal scheduling
    cpu: int = -1  # pin the cycle thread to this CPU (-1: no pinning)
    gc: GcPolicy = "default"
    nice: int = 0  # added niceness, before the session opens so that Zenoh's threads inherit it

    def __post_init__(self) -> None:
        if self.gc not in ("default", "freeze", "manual"):
            raise ValueError(f"gc policy {self.gc!r}: default, freeze or manual")

    @classmethod
    def cycle(cls, realtime: bool, rt_priority: int, *, gc: GcPolicy = "freeze", cpu: int = -1) -> Policy:
        """A cycle service's policy: the short GIL switch interval, SCHED_FIFO at ``rt_priority``
        if ``realtime`` (its config's choice), gc frozen after start-up unless told otherwise."""
        return cls(switch_interval_s=GIL_SWITCH_S, rt_priority=rt_priority if realtime else None,
                   cpu=cpu, gc=gc)


class Service:
    """One service process: session, declarations, presence, signals, scheduling, health.

    ``with Service(name, conf, policy) as svc:`` opens the session and the log publisher; the
    service declares through ``svc`` (undeclared in reverse order on the way out), calls
    :meth:`announce` when it is ready to be seen, and :meth:`enter_cycle` just before its loop.
    The Stopper is installed at construction, so a signal during start-up is not lost.
    """

    def __init__(self, name: str, conf: Launch[Any], policy: Policy = Policy()) -> None:
        self.name = name
        self.conf = conf
        self.keys = conf.keys
        self.policy = policy
        self.stopper = Stopper().install()
        self.health = HealthState(name)
        self.log = Log(name)  # stderr only until the session opens; then also on the cell's log key
        self.niceness: int | None = None
        self.realtime = False  # SCHED_FIFO granted to the cycle thread
        self._session: zenoh.Session | None = None
        self._stack = contextlib.ExitStack()
        self.health.scheduling = scheduling_now()

    @property
    def session(self) -> zenoh.Session:
        """The open session (only inside the ``with``)."""
        if self._session is None:
            raise RuntimeError(f"{self.name}: the session is not open")
        return self._session

    def __enter__(self) -> Service:
        with contextlib.ExitStack() as stack:  # on a failure here, what was opened is closed again
            if self.policy.nice:
                self.niceness = os.nice(self.policy.nice)
                self.health.scheduling = scheduling_now()
            if self.policy.switch_interval_s is not None:
                sys.setswitchinterval(self.policy.switch_interval_s)
            _zenoh_errors_to_stderr()
            self._session = stack.enter_context(zenoh.open(self.conf.zenoh))
            threading.Thread(target=self._watch_links, name="link-watch", daemon=True).start()
            stack.callback(setattr, self, "_session", None)
            log_pub = bus.declare_log_publisher(self._session, self.keys, self.name)
            stack.callback(bus.undeclare, log_pub)
            self.log.publisher = log_pub
            stack.callback(setattr, self.log, "publisher", None)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    def _watch_links(self) -> None:
        """Say, in this service's log and health, when it has no Zenoh link at all: a router that is
        unreachable or that refused this identity's credentials (a wrong password, a certificate of
        another identity) otherwise leaves a service that logs "started" and is never heard of."""
        said = False
        t0 = time.monotonic()
        while not self.stopper.wait(LINK_POLL_S):
            session = self._session
            if session is None:
                return
            try:
                linked = bool(list(session.info.routers_zid()) or list(session.info.peers_zid()))
            except zenoh.ZError:
                return  # the session is closing
            if not linked and not said and time.monotonic() - t0 >= LINK_TIMEOUT_S:
                where = ", ".join(self.conf.connect) or "the endpoints of its Zenoh config"
                message = (f"no Zenoh link after {LINK_TIMEOUT_S:.0f} s to {where}: the router is "
                           "unreachable or refused this identity's credentials (user, password, "
                           "certificate); Zenoh's own error lines are above")
                self.health.last_error = message
                self.log("error", "no_link", detail=message)
                said = True
            elif linked and said:
                self.health.last_error = ""
                self.log("info", "linked", after_s=round(time.monotonic() - t0, 2))
                said = False

    # -- declarations: each one undeclared on the way out, in reverse order ------------------------
    def declare(self, entity: E) -> E:
        """Undeclare ``entity`` on the way out (for declarations made elsewhere)."""
        self._stack.callback(bus.undeclare, entity)
        return entity

    def on_exit(self, callback: Callable[[], object]) -> None:
        """Run ``callback`` on the way out, before what was declared before it is undeclared."""
        self._stack.callback(callback)

    def publisher(self, key: str, *, rate_hz: float, **qos: Any) -> zenoh.ext.AdvancedPublisher:
        """A publisher that keeps its last seconds for late joiners (common.bus.declare_history_publisher)."""
        return self.declare(bus.declare_history_publisher(self.session, key, rate_hz=rate_hz, **qos))

    def subscriber(self, key: str, callback: Callable[[zenoh.Sample], None], *,
                   inline: bool = True) -> zenoh.Subscriber:
        """A subscriber; ``inline`` runs the callback on Zenoh's own thread (common.bus.inline).
        Its CPU time is in the health answer's ``cpu_s`` under the callback's name."""
        callback = self.health.timed(callback_name(callback), callback)
        handler = bus.inline(callback) if inline else callback
        return self.declare(self.session.declare_subscriber(key, handler))

    def liveliness_subscriber(self, key: str, callback: Callable[[zenoh.Sample], None], *,
                              inline: bool = True, history: bool = True) -> zenoh.Subscriber:
        """A liveliness subscriber (with the tokens already alive, unless ``history`` is False)."""
        handler = bus.inline(callback) if inline else callback
        return self.declare(self.session.liveliness().declare_subscriber(key, handler, history=history))

    def queryable(self, key: str, handler: Callable[[zenoh.Query], None]) -> zenoh.Queryable:
        """A queryable (its handler runs on a Zenoh thread)."""
        return self.declare(self.session.declare_queryable(key, handler))

    def announce(self) -> None:
        """Become visible: the health queryable, then the liveliness token (so that whoever sees the
        token can ask for health); on the way out the token goes first."""

        def on_health(query: zenoh.Query) -> None:
            query.reply(self.keys.health(self.name), encode(self.health.snapshot()))

        self.queryable(self.keys.health(self.name), on_health)
        self.declare(self.session.liveliness().declare_token(self.keys.alive(self.name)))

    # -- the process around the cycle ------------------------------------------------------------
    def enter_cycle(self) -> str:
        """Scheduling and gc policy, just before the loop; returns what happened, for the log."""
        p = self.policy
        note = "normal scheduling"
        if p.rt_priority is not None or p.cpu >= 0:
            note = bus.enter_realtime(p.rt_priority, p.cpu)
            self.realtime = p.rt_priority is not None and _fifo()
        self.health.scheduling = scheduling_now(p.rt_priority)
        if p.gc in ("freeze", "manual"):
            gc.collect()
            gc.freeze()  # what start-up made is never scanned again: shorter collections
        if p.gc == "manual":
            gc.disable()
            self.on_exit(gc.enable)
        return note

    def keep_realtime(self) -> None:
        """Put threads Zenoh started since one step below the cycle thread (only where FIFO was granted)."""
        if self.realtime and self.policy.rt_priority is not None:
            bus.realtime_helpers(self.policy.rt_priority - 1)

    def wait(self, period_s: float) -> bool:
        """Sleep ``period_s`` or until stopped; True once stopped."""
        return self.stopper.wait(period_s)

    @property
    def stopped(self) -> bool:
        """True once SIGTERM or SIGINT came."""
        return self.stopper.stopped


_POLICY_NAMES = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR",
                 os.SCHED_BATCH: "SCHED_BATCH", os.SCHED_IDLE: "SCHED_IDLE"}


def callback_name(callback: Callable[..., object]) -> str:
    """A callback's name for the health answer: ``Class.method`` (the shells' bound methods)."""
    return str(getattr(callback, "__qualname__", None) or type(callback).__name__)


def scheduling_now(asked: int | None = None) -> str:
    """The calling thread's scheduling as the OS reports it, for health: "SCHED_FIFO 40", or
    "SCHED_OTHER nice 0", followed by " (SCHED_FIFO 40 asked: not permitted)" where ``asked``
    (a SCHED_FIFO priority) was not granted."""
    try:
        policy = os.sched_getscheduler(0)
        priority = os.sched_getparam(0).sched_priority
    except (OSError, AttributeError) as exc:
        return f"unknown ({exc})"
    name = _POLICY_NAMES.get(policy, f"policy {policy}")
    text = f"{name} {priority}" if policy in (os.SCHED_FIFO, os.SCHED_RR) else f"{name} nice {os.nice(0)}"
    if asked is not None and (policy != os.SCHED_FIFO or priority != asked):
        text += f" (SCHED_FIFO {asked} asked: not permitted)"
    return text


@functools.cache
def _zenoh_errors_to_stderr() -> None:
    """Zenoh's own error lines (a refused handshake, a failed link) on stderr, once per process;
    RUST_LOG still chooses another level."""
    zenoh.init_log_from_env_or("error")


def _fifo() -> bool:
    try:
        return os.sched_getscheduler(0) == os.SCHED_FIFO
    except (OSError, AttributeError):
        return False
