"""A new publisher's first samples, fetched from its cache when live samples beat the history.

zenoh-ext's advanced subscriber asks a publisher that appears after it (a service
restart) for its cache, but it delivers that publisher's live samples while the query
is still pending; the cached replies older than the first one delivered are then
dropped as stale, and no miss is reported. A dashboard connected across a restart
lost the new run's first samples that way (the publisher sends before it has learnt
of the subscriber). The backfill watches each publisher's first sample: if its
sequence number is past 0, it holds that publisher's samples, fetches 0..sn-1 from
the publisher's cache in a worker thread (never in a Zenoh callback), and releases
the fetched samples and then the held ones, in order. What the cache no longer holds
(a dashboard that joins late in a run) is not a miss: the history is bounded.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

Decode = Callable[[zenoh.Sample], Any]  # a sample's item as the subscriber keeps it (None: refused)
Release = Callable[[str, list[Any]], None]  # (stream, items): called with the lock held


@dataclass(frozen=True, slots=True)
class _Fetch:
    """One publisher's missing start: the cache selector, and what to do with the replies."""

    source: str
    selector: str
    first: int  # the sequence number of its first sample seen
    stream: str
    decode: Decode


class Backfill:
    """Holds each new publisher's live samples while the start of its run is fetched."""

    def __init__(
        self, session: zenoh.Session, lock: threading.Condition, release: Release, timeout: float = 2.0
    ) -> None:
        """`release` delivers items under `lock`, which the caller of `admit` also holds."""
        self._session = session
        self._lock = lock
        self._release = release
        self._timeout = timeout
        self._seen: set[str] = set()
        self._held: dict[str, list[Any]] = {}  # publisher id -> its items, while fetching
        self._jobs: queue.SimpleQueue[_Fetch | None] = queue.SimpleQueue()
        self._worker = threading.Thread(target=self._run, name="telemetry-backfill", daemon=True)
        self._worker.start()

    def admit(self, sample: zenoh.Sample, stream: str, item: Any, decode: Decode) -> bool:
        """True if `item` (the subscriber's, of `sample`) is to be delivered now; call with the lock held.

        The first sample of a publisher whose sequence number is past 0 starts a fetch and
        is held, as are that publisher's next samples, until the fetch is done.
        """
        info = sample.source_info
        if info is None or info.source_id is None:
            return True  # a plain publisher: no sequence numbers, no cache
        source = str(info.source_id)
        if source in self._held:
            self._held[source].append(item)
            return False
        if source in self._seen:
            return True
        self._seen.add(source)
        if info.source_sn == 0:
            return True
        self._held[source] = [item]
        publisher = info.source_id
        selector = f"{sample.key_expr}/@adv/*/{publisher.zid}/{publisher.eid}/**?_sn=0..{info.source_sn - 1}"
        self._jobs.put(_Fetch(source, selector, info.source_sn, stream, decode))
        return False

    def _run(self) -> None:
        """Fetch each publisher's start, then release it with what was held meanwhile."""
        while (job := self._jobs.get()) is not None:
            fetched = self._fetch(job)
            with self._lock:
                self._release(job.stream, fetched + self._held.pop(job.source))

    def _fetch(self, job: _Fetch) -> list[Any]:
        """The items of the samples the publisher's cache still holds before `job.first`, in order."""
        found: dict[int, Any] = {}
        try:
            replies = self._session.get(
                job.selector,
                timeout=self._timeout,
                accept_replies=zenoh.ReplyKeyExpr.ANY,
                consolidation=zenoh.ConsolidationMode.NONE,
            )
            for reply in replies:
                sample = reply.ok
                info = None if sample is None else sample.source_info
                if (
                    sample is None
                    or info is None
                    or str(info.source_id) != job.source
                    or not 0 <= info.source_sn < job.first
                ):
                    continue
                item = job.decode(sample)
                if item is not None:
                    found[info.source_sn] = item
        except zenoh.ZError:
            pass  # the session is closing: release what was held, without the start
        return [found[sn] for sn in sorted(found)]

    def close(self) -> None:
        """Stop the worker once the fetch under way (if any) is done."""
        self._jobs.put(None)
        self._worker.join(timeout=self._timeout + 1.0)
