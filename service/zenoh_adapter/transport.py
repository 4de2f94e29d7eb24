"""The Zenoh adapter: decodes nothing, decides nothing; it only moves bytes to the loop.

Callbacks run on Zenoh's threads and only hand bytes to the bounded inbox (oversized query
payloads and a full query queue are answered at once); the loop thread owns the planner.
"""

from __future__ import annotations

import logging
from functools import partial

import zenoh

from neuroplan.clients import protocol as proto
from neuroplan.clients.session import session_config
from neuroplan.service.runtime import messages
from neuroplan.service.runtime.inbox import Inbox, Notice, Query

log = logging.getLogger(__name__)


class StartupError(RuntimeError):
    """The Zenoh session could not be opened (port taken, bad config, ...)."""


def _order(attachment: zenoh.ZBytes | None) -> tuple[str, int] | None:
    return proto.parse_order(None if attachment is None else attachment.to_bytes())


class ZenohTransport:
    def __init__(
        self,
        robot: str,
        inbox: Inbox,
        *,
        listen: list[str],
        connect: list[str],
        config_file: str | None,
        mode: str,
    ):
        self.keys = proto.Keys(robot)
        self.inbox = inbox
        try:
            conf = session_config(
                listen=listen, connect=connect, config_file=config_file, mode=mode
            )
        except Exception as exc:
            raise StartupError(f"cannot read Zenoh config {config_file}: {exc}") from exc
        try:
            self.session = zenoh.open(conf)
        except Exception as exc:
            raise StartupError(f"cannot open the Zenoh session: {exc}") from exc
        watch_routers = mode == "client"
        k = self.keys
        self._subs = [
            self.session.declare_subscriber(key, self._on_sample)
            for key in (k.goal, k.state, k.obstacle_any, k.attached_any, k.world)
        ]
        self._queryables = [
            self.session.declare_queryable(key, partial(self._on_query, key))
            for key in (k.plan, k.world, k.config, k.cspace)
        ]
        self._pubs = {
            name: self.session.declare_publisher(
                getattr(k, name), encoding=zenoh.Encoding.APPLICATION_JSON
            )
            for name in proto.STREAMS
        }
        self._token = self.session.liveliness().declare_token(k.alive)
        self._events = None
        if watch_routers:
            self._events = self.session.info.declare_transport_events_listener(
                self._on_transport, history=True
            )
            if not self.session.info.routers_zid():
                log.warning("no Zenoh router reachable yet; retrying")

    def _on_transport(self, event) -> None:
        """Say when the router link goes and comes back (Zenoh reconnects by itself and
        declares the subscriptions, queryables and the liveliness token again)."""
        t = event.transport
        if "router" not in str(t.whatami).lower():
            return
        if event.kind == zenoh.SampleKind.PUT:
            log.info("connected to a Zenoh router (%s)", t.zid)
        else:
            log.warning("lost the Zenoh router (%s); reconnecting", t.zid)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        payload = None if sample.kind == zenoh.SampleKind.DELETE else sample.payload.to_bytes()
        self.inbox.put_sample(str(sample.key_expr), payload, _order(sample.attachment))

    def _on_query(self, key: str, query: zenoh.Query) -> None:
        """``key`` is the queryable's own: a get on a wildcard (``neuroplan/<robot>/**``)
        reaches every queryable, and each answers as if asked on its key."""
        payload = query.payload.to_bytes() if query.payload is not None else None
        order = _order(query.attachment)
        limit = self.inbox.limits.max_payload_bytes
        if payload is not None and len(payload) > limit:
            self.inbox.skip(order)
            problem = ("too_large", f"query payload of {len(payload)} bytes exceeds {limit}")
        elif not self.inbox.put_query(Query(key, payload, query), order):
            problem = (
                "busy",
                f"more than {self.inbox.limits.max_pending_queries} queries are waiting; try again",
            )
        else:
            return
        self.inbox.notice(Notice(key, *problem))
        self.reply(query, False, messages.Error(code=problem[0], detail=problem[1]), key)

    def publish(self, name: str, message: messages.Message) -> None:
        self._pubs[name].put(messages.encode(message))

    def reply(self, query, ok: bool, message: messages.Message, key: str | None = None) -> None:
        """``key``: the queryable's own key (the reply's key must be concrete)."""
        try:
            if ok:
                query.reply(
                    key or query.key_expr,
                    messages.encode(message),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                )
            else:
                query.reply_err(messages.encode(message), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # the querier may have gone away: not our problem
            log.info("could not reply to %s: %s", query.key_expr, exc)
        finally:
            query.drop()

    def close(self) -> None:
        if self._events is not None:
            self._events.undeclare()
        self._token.undeclare()
        for sub in self._subs:
            sub.undeclare()
        for queryable in self._queryables:
            queryable.undeclare()
        for pub in self._pubs.values():
            pub.undeclare()
        self.session.close()
