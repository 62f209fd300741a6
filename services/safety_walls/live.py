"""safety_walls' live limits and walls on Zenoh: param/get for anyone, param/set for the operator only.

Kept out of the shell's per-cycle path: the shell only creates this (:class:`LiveParams`) and calls
:meth:`LiveParams.beat` from its heartbeat loop (the rest watch samples the newest robot state there,
at the heartbeat's rate). A change swaps the supervisor's whole ``params`` under the shell's lock,
the lock every command is judged under, so a command sees either the old parameters or the new,
never a mix. The rule (names, bounds, at rest, pose inside the new walls) is
services/safety_walls/params.py; the ACL (hrc/zenohcfg.py) lets only the operator ask param/set.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import msgspec
import zenoh

from common.messages import encode
from services.safety_walls import params

if TYPE_CHECKING:
    from services.safety_walls.shell import SafetyShell

REQUEST_MAX_BYTES = 4096  # a request is a name and a number: anything longer is refused unread


class LiveParams:
    """The supervisor's param/get and param/set queryables, its change records and its rest watch."""

    def __init__(self, shell: SafetyShell) -> None:
        self.shell = shell
        svc = shell.svc
        self.keys = svc.keys
        self.log = svc.log
        sp = shell.sup.params
        self.rest = params.RestWatch(sp.cycle_s, sp.state_timeout)
        self.rest_lock = threading.Lock()  # the heartbeat thread observes, a Zenoh thread asks
        self.changes = 0
        self.pub = svc.publisher(self.keys.safety_param_change, rate_hz=1.0)  # every accepted change
        svc.queryable(self.keys.safety_param_get, self._on_get)
        svc.queryable(self.keys.safety_param_set, self._on_set)  # the ACL lets only the operator ask

    def beat(self) -> None:
        """One heartbeat: the rest watch's look at the newest robot state (never per cycle)."""
        state, n, t = self.shell.state_box.get()
        now = time.monotonic_ns()
        with self.rest_lock:
            self.rest.observe(state if n else None, now - t, now)

    def _on_get(self, query: zenoh.Query) -> None:
        with self.shell.lock:
            values = params.names(self.shell.sup.params)
        query.reply(self.keys.safety_param_get, msgspec.json.encode({"ok": True, "params": values}))

    def _refuse(self, query: zenoh.Query, detail: str, **fields: object) -> None:
        self.log("warn", "param_refused", detail=detail, **fields)
        query.reply(self.keys.safety_param_set, msgspec.json.encode({"ok": False, "detail": detail}))

    def _on_set(self, query: zenoh.Query) -> None:
        """{"name": ..., "value": ..., "by": ...} -> the change, or why not (bounds, motion, walls)."""
        try:
            raw = query.payload.to_bytes() if query.payload else b""
            if len(raw) > REQUEST_MAX_BYTES:
                raise ValueError("too long")
            req = msgspec.json.decode(raw)
            name, value, by = str(req["name"]), req["value"], str(req.get("by", ""))[:64]
        except Exception:  # a parser on the network's edge: whatever arrives, a refusal, never a crash
            self._refuse(query, 'want {"name": NAME, "value": VALUE}')
            return
        shell = self.shell
        try:
            with shell.lock:  # the lock every command is judged under: the swap is atomic for it
                sup = shell.sup
                new = params.with_value(sup.params, name, value)
                state, n, t = shell.state_box.get()
                now = time.monotonic_ns()
                with self.rest_lock:
                    why = self.rest.why_not(state if n else None, now - t, now, sup.last_delta)
                axis = params.wall_axis(name)
                if not why and state is not None and axis is not None:
                    why = params.outside(new.walls, state.pose, axis, sup.params.walls)
                if why:
                    raise params.ParamError(why)
                old = params.names(sup.params)[name]
                sup.params = new
                rec = params.change(name, old, params.names(new)[name], time.time_ns(), by)
        except params.ParamError as exc:
            self._refuse(query, str(exc), name=name, value=str(value)[:32], by=by)
            return
        self.changes += 1
        self.pub.put(encode(rec))  # recorded (an MCAP channel), listed by hrc up, shown by the monitor
        self.log("warn", "param_changed", **msgspec.to_builtins(rec))
        query.reply(self.keys.safety_param_set, msgspec.json.encode({"ok": True, "change": rec}))
