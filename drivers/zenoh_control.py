"""Introspection and control over Zenoh queryables, plus a liveliness token.

| key              | get, no payload                | get with a JSON payload                          |
|------------------|--------------------------------|--------------------------------------------------|
| `semnav/status`  | the status JSON (`status_fn`)  | (same)                                           |
| `semnav/prompts` | {"classes": [..], "template"}  | the same shape sets them (`set_prompts_fn`)      |
| `semnav/goal`    | {"goal": {...} or null}        | {"x", "y"} (odom) or {"lat", "lon"} sets it      |
| `semnav/alive`   | liveliness token while running |                                                  |

A set that passes validation gets an ok reply `{"ok": true, ...}`; a refused one gets an error
reply (`Query.reply_err`) with `{"ok": false, "errors": [one line per reason]}`, and the running
state stays as it was (RELIABILITY #14). Keys get the namespace prefix like every other key.

Threading: the zenoh callback (called on zenoh's thread, `direct_callback`) only hands the query to a small pool of reply threads (or, over
`max_in_flight` queries, refuses it at once). On a reply thread, `status_fn` / `get_*_fn` are called
directly (they must be thread-safe: return a snapshot), while a set is parsed and validated there,
then run ON THE EVENT LOOP with `asyncio.run_coroutine_threadsafe`; the reply thread waits at most
`zenoh.control_timeout_s` for the verdict and replies "timeout" otherwise. Zenoh's own threads
never block and never wait for the loop.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import inspect
import json
import math
import threading
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np
import zenoh

from drivers.zenoh_session import direct_callback, key
from semnav.config.schema import ZenohConfig
from semnav.log import get_logger
from semnav.messages import GoalPose, GpsGoal, MessageError, validate_goal, validate_gps_goal

StatusFn = Callable[[], dict]  # any thread: a snapshot
# any thread: [{"name": str, "cost": float}, ...], or a dict holding "classes" (and e.g. "template")
GetPromptsFn = Callable[[], "list[dict] | dict"]
# on the loop: {"classes": [...], "template"?: str} -> errors, [] = ok
SetPromptsFn = Callable[[dict], "list[str] | Awaitable[list[str]]"]
GetGoalFn = Callable[[], "dict | None"]  # any thread
SetGoalFn = Callable[[GoalPose | GpsGoal], "list[str] | Awaitable[list[str]]"]  # on the loop: errors

MAX_REQUEST_BYTES = 64 * 1024
MAX_CLASSES = 64


def to_json(obj: Any) -> Any:
    """A JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): to_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json(obj.tolist())
    if isinstance(obj, np.generic):
        return to_json(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    return str(obj)


def dumps(obj: Any) -> bytes:
    return json.dumps(to_json(obj), separators=(",", ":"), allow_nan=False).encode()


# --------------------------------------------------------------------------------------------------
# Request parsing (pure functions: tested without zenoh)
# --------------------------------------------------------------------------------------------------
def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def parse_json_request(payload: bytes) -> tuple[Any, list[str]]:
    if len(payload) > MAX_REQUEST_BYTES:
        return None, [f"payload: {len(payload)} bytes, limit {MAX_REQUEST_BYTES}"]
    try:
        return json.loads(payload.decode("utf-8")), []
    except (UnicodeDecodeError, ValueError) as exc:
        return None, [f"payload: not JSON ({exc})"]


def parse_prompts_request(payload: bytes) -> tuple[dict, list[str]]:
    """`{"classes": [{"name": str, "cost": number}, ...], "template"?: str}` -> (request, errors).

    The shape a get answers, so a get's output is a valid set. Shape and types only; the runtime's
    `set_prompts_fn` applies the config's rules (unique names, cost range, template, keep-out
    classes) and may refuse for its own reasons. On errors the request is {}.
    """
    req, errs = parse_json_request(payload)
    if errs:
        return {}, errs
    if not isinstance(req, dict) or not {"classes"} <= set(req) <= {"classes", "template"}:
        return {}, ['payload: expected {"classes": [{"name": ..., "cost": ...}, ...], "template"?: str}']
    if "template" in req and not isinstance(req["template"], str):
        return {}, [f"template: expected a string, got {json.dumps(req['template'])[:80]}"]
    classes = req["classes"]
    if not isinstance(classes, list) or not classes:
        return {}, ["classes: expected a non-empty list"]
    if len(classes) > MAX_CLASSES:
        return {}, [f"classes: {len(classes)} classes, limit {MAX_CLASSES}"]
    out: list[dict] = []
    for i, c in enumerate(classes):
        if not isinstance(c, dict) or set(c) != {"name", "cost"}:
            errs.append(f'classes[{i}]: expected {{"name": str, "cost": number}}, got {json.dumps(c)[:80]}')
            continue
        if not isinstance(c["name"], str) or not c["name"].strip():
            errs.append(f"classes[{i}].name: expected a non-empty string")
        if not _number(c["cost"]) or not math.isfinite(c["cost"]):
            errs.append(f"classes[{i}].cost: expected a finite number, got {json.dumps(c['cost'])}")
        out.append({"name": c["name"], "cost": float(c["cost"]) if _number(c["cost"]) else c["cost"]})
    if errs:
        return {}, errs
    return ({"classes": out, "template": req["template"]} if "template" in req else {"classes": out}), []


def parse_goal_request(
    payload: bytes, max_range_m: float = 10_000.0
) -> tuple[GoalPose | GpsGoal | None, list[str]]:
    """`{"x": m, "y": m}` (odom frame; optional "frame": "odom"), `{"route": [[x, y], ...]}` (odom
    frame, optional "frame": "odom"; the last point is the goal, semnav.route) or
    `{"lat": deg, "lon": deg}`."""
    req, errs = parse_json_request(payload)
    if errs:
        return None, errs
    if not isinstance(req, dict):
        return None, ['payload: expected {"x": ..., "y": ...} or {"lat": ..., "lon": ...}']
    keys = set(req)
    try:
        if keys in ({"x", "y"}, {"x", "y", "frame"}):
            frame = req.get("frame", "odom")
            if frame != "odom":
                return None, [f"frame: only 'odom' goals are accepted, got {frame!r}"]
            if not (_number(req["x"]) and _number(req["y"])):
                return None, ["x, y: expected numbers [m]"]
            return validate_goal(GoalPose(float(req["x"]), float(req["y"]), "odom"), max_range_m), []
        if keys in ({"route"}, {"route", "frame"}):
            frame = req.get("frame", "odom")
            if frame != "odom":
                return None, [f"frame: only 'odom' routes are accepted, got {frame!r}"]
            pts = req["route"]
            if not (
                isinstance(pts, list)
                and pts
                and all(isinstance(p, list) and len(p) == 2 and _number(p[0]) and _number(p[1]) for p in pts)
            ):
                return None, ["route: expected a list of [x, y] number pairs [m]"]
            route = tuple((float(p[0]), float(p[1])) for p in pts)
            return validate_goal(GoalPose(route[-1][0], route[-1][1], "odom", route), max_range_m), []
        if keys == {"lat", "lon"}:
            if not (_number(req["lat"]) and _number(req["lon"])):
                return None, ["lat, lon: expected numbers [deg]"]
            return validate_gps_goal(GpsGoal(float(req["lat"]), float(req["lon"]))), []
    except MessageError as err:
        return None, [f"goal: {err}"]
    except OverflowError as exc:  # ints too large for a float
        return None, [f"goal: {exc}"]
    return None, [f'payload: expected {{"x", "y"}}, {{"route"}} or {{"lat", "lon"}}, got keys {sorted(keys)}']


# --------------------------------------------------------------------------------------------------
# The queryables
# --------------------------------------------------------------------------------------------------
class ZenohControl:
    """Declares the queryables and the liveliness token on an open session; `close()` undeclares."""

    def __init__(
        self,
        session: Any,
        cfg: ZenohConfig,
        loop: asyncio.AbstractEventLoop,
        *,
        status_fn: StatusFn,
        get_prompts_fn: GetPromptsFn,
        set_prompts_fn: SetPromptsFn,
        get_goal_fn: GetGoalFn,
        set_goal_fn: SetGoalFn,
        max_goal_range_m: float = 10_000.0,
        max_in_flight: int = 16,
    ):
        k = cfg.keys
        self.keys = {
            "status": key(k, k.status),
            "prompts": key(k, k.prompts),
            "goal": key(k, k.goal_control),
            "alive": key(k, k.alive),
        }
        self._loop = loop
        self._status_fn, self._get_prompts, self._set_prompts = status_fn, get_prompts_fn, set_prompts_fn
        self._get_goal, self._set_goal = get_goal_fn, set_goal_fn
        self._timeout_s = cfg.control_timeout_s
        self._max_range_m = max_goal_range_m
        self._max_in_flight = max_in_flight
        self._in_flight = 0
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {
            "status": 0,
            "prompts": 0,
            "goal": 0,
            "refused": 0,
            "busy": 0,
            "timeout": 0,
        }
        self._log = get_logger("drivers.zenoh_control")
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=2, thread_name_prefix="semnav-control")
        handlers = {"status": self._handle_status, "prompts": self._handle_prompts, "goal": self._handle_goal}
        self._queryables = [
            session.declare_queryable(
                self.keys[name], direct_callback(self._callback(name, fn)), complete=True
            )
            for name, fn in handlers.items()
        ]
        self._token = session.liveliness().declare_token(self.keys["alive"])
        self._closed = False
        self._log.info("control ready", keys=self.keys)

    # ---- zenoh thread --------------------------------------------------------------------------
    def _callback(self, name: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        def on_query(query: Any) -> None:
            with self._lock:
                busy = self._closed or self._in_flight >= self._max_in_flight
                if not busy:
                    self._in_flight += 1
            if busy:
                self._count("busy")
                self._finish(query, name, err={"ok": False, "errors": ["busy: too many queries in flight"]})
                return
            try:
                self._pool.submit(self._run, name, handler, query)
            except RuntimeError:  # pool shut down
                with self._lock:
                    self._in_flight -= 1
                self._finish(query, name, err={"ok": False, "errors": ["closing"]})

        return on_query

    # ---- reply threads -------------------------------------------------------------------------
    def _run(self, name: str, handler: Callable[[Any], None], query: Any) -> None:
        try:
            self._count(name)
            handler(query)
        except Exception as exc:
            self._log.exception("query handler failed", key=self.keys[name])
            self._finish(query, name, err={"ok": False, "errors": [f"internal: {type(exc).__name__}: {exc}"]})
        finally:
            with self._lock:
                self._in_flight -= 1

    def _count(self, what: str) -> None:
        with self._lock:
            self.counts[what] += 1

    def _finish(self, query: Any, name: str, ok: Any = None, err: Any = None) -> None:
        """Reply once on the queryable's own key and finalise the query (the querier waits for it)."""
        try:
            if err is not None:
                query.reply_err(dumps(err), encoding=zenoh.Encoding.APPLICATION_JSON)
            else:
                query.reply(self.keys[name], dumps(ok), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # the querier went away, or the session closed
            self._log.debug("reply failed", error=str(exc))
        finally:
            with contextlib.suppress(Exception):
                query.drop()

    @staticmethod
    def _payload(query: Any) -> bytes | None:
        p = query.payload
        if p is None:
            return None
        data = p.to_bytes()
        return data if data.strip() else None

    def _on_loop(self, fn: Callable[[Any], Any], arg: Any) -> list[str]:
        """Run `fn(arg)` (sync or async) on the event loop; its error list, or why it did not answer."""

        async def call() -> Any:
            result = fn(arg)
            if inspect.isawaitable(result):
                result = await result
            return result

        try:
            fut = asyncio.run_coroutine_threadsafe(call(), self._loop)
        except RuntimeError:
            return ["runtime: event loop is not running"]
        try:
            result = fut.result(timeout=self._timeout_s)
        except concurrent.futures.TimeoutError:
            fut.cancel()
            self._count("timeout")
            return [f"timeout: the runtime did not answer within {self._timeout_s} s"]
        except Exception as exc:
            return [f"runtime: {type(exc).__name__}: {exc}"]
        if result is None:
            return []
        if isinstance(result, str):
            return [result]
        return [str(e) for e in result]

    def _refuse(self, query: Any, errors: list[str], what: str) -> None:
        self._count("refused")
        self._log.warning("control request refused", what=what, errors=errors)
        self._finish(query, what, err={"ok": False, "errors": errors})

    def _handle_status(self, query: Any) -> None:
        self._finish(query, "status", ok=self._status_fn())

    def _prompts(self) -> dict:
        current = self._get_prompts()
        return dict(current) if isinstance(current, dict) else {"classes": current}

    def _handle_prompts(self, query: Any) -> None:
        payload = self._payload(query)
        if payload is None:
            self._finish(query, "prompts", ok=self._prompts())
            return
        request, errors = parse_prompts_request(payload)
        if not errors:
            errors = self._on_loop(self._set_prompts, request)
        if errors:
            self._refuse(query, errors, "prompts")
            return
        self._log.info("prompts set", **request)
        self._finish(query, "prompts", ok={"ok": True, **self._prompts()})

    def _handle_goal(self, query: Any) -> None:
        payload = self._payload(query)
        if payload is None:
            self._finish(query, "goal", ok={"goal": self._get_goal()})
            return
        goal, errors = parse_goal_request(payload, self._max_range_m)
        if not errors:
            errors = self._on_loop(self._set_goal, goal)
        if errors:
            self._refuse(query, errors, "goal")
            return
        self._log.info("goal set", goal=str(goal))
        self._finish(query, "goal", ok={"ok": True, "goal": self._get_goal()})

    # ---- lifecycle -----------------------------------------------------------------------------
    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for q in self._queryables:
            with contextlib.suppress(Exception):
                q.undeclare()
        with contextlib.suppress(Exception):
            self._token.undeclare()
        # Do not wait: a reply thread may be waiting (at most control_timeout_s) on this very loop.
        self._pool.shutdown(wait=False, cancel_futures=True)

    def stats(self) -> dict:
        with self._lock:
            return dict(self.counts)
