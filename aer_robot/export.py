"""Time series out to standard tools: MCAP (Foxglove, the ``mcap`` readers) and JSON values.

Review (thesis 7.1's perform-review-update loop) happens in whatever tool the animator
already uses; a performance log (``aer_robot.hardware.telemetry``) and a rehearsal's trajectory
(``aer_robot.sim.render``) are both written through :func:`write_mcap`: one channel per signal, each
message a JSON object described by a JSON schema (``jsonschema`` encoding), stamped with
its log time in nanoseconds on the source's own clock. JSON has no NaN or infinity, so
:func:`json_number` writes those as ``null``.
"""

from __future__ import annotations

import heapq
import json
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aer_robot.errors import AerError


def json_number(x: float) -> float | None:
    """``x`` as a JSON number, or ``None`` when it is NaN or infinite."""
    v = float(x)
    return v if math.isfinite(v) else None


def number_schema(title: str, fields: Mapping[str, str]) -> dict[str, Any]:
    """A JSON schema of an object of numbers (each may be null), ``fields``: name ->
    description (with its unit)."""
    return {"title": title, "type": "object",
            "properties": {k: {"type": ["number", "null"], "description": d}
                           for k, d in fields.items()},
            "required": list(fields)}


@dataclass(frozen=True)
class Channel:
    """One signal: ``topic``, a JSON ``schema`` named ``schema_name``, and its messages as
    ``(log_time_ns, message)`` in time order."""

    topic: str
    schema_name: str
    schema: dict[str, Any]
    messages: Iterable[tuple[int, Mapping[str, Any]]]


def write_mcap(path: Path | str, channels: Sequence[Channel], *, profile: str = "",
               metadata: Mapping[str, Mapping[str, str]] | None = None) -> Path:
    """Write ``channels`` to an MCAP file (messages merged in log-time order); ``metadata``:
    named string maps stored as MCAP metadata records. Returns the path."""
    try:
        from mcap.writer import Writer
    except ImportError:
        raise AerError("MCAP export needs the mcap package (a dependency of aer-robot): "
                       "pip install 'mcap>=1.6'") from None
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="aer-robot")
        ids: list[int] = []
        for ch in channels:
            sid = w.register_schema(name=ch.schema_name, encoding="jsonschema",
                                    data=json.dumps(ch.schema).encode())
            ids.append(w.register_channel(topic=ch.topic, message_encoding="json",
                                          schema_id=sid))
        streams = [_tagged(cid, ch.messages) for cid, ch in zip(ids, channels, strict=True)]
        seq: dict[int, int] = {}
        for t_ns, cid, msg in heapq.merge(*streams, key=lambda m: m[0]):
            n = seq.get(cid, 0)
            seq[cid] = n + 1
            w.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns, sequence=n,
                          data=json.dumps(msg, allow_nan=False,
                                          separators=(",", ":")).encode())
        for name, data in (metadata or {}).items():
            w.add_metadata(name, {k: str(v) for k, v in data.items()})
        w.finish()  # type: ignore[no-untyped-call]  # mcap 1.6 leaves it unannotated
    return out


def _tagged(cid: int, messages: Iterable[tuple[int, Mapping[str, Any]]]
            ) -> Iterator[tuple[int, int, Mapping[str, Any]]]:
    for t_ns, msg in messages:
        yield int(t_ns), cid, msg


def seconds_to_ns(t_s: float) -> int:
    """A time in seconds as integer nanoseconds (MCAP log time; negative times clip to 0)."""
    return max(0, round(float(t_s) * 1e9))


__all__ = ["Channel", "json_number", "number_schema", "seconds_to_ns", "write_mcap"]
