"""The merge of thesis 7.4.2: the properties of one node, one merged property per type in
priority order (channel, level, line), and the base layout's durations and holds (the
action description's own values). Used by the MPI (:mod:`aer_robot.mpi`)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

from aer_robot.actions import Node
from aer_robot.properties.base import Channel, Property
from aer_robot.skeleton import Skeleton

DEFAULT_DURATION_S = 1.0
DEFAULT_HOLD_S = 0.0
# read once: Python 3.11 reads an Enum class's attribute through EnumType.__getattr__, some
# ten times a plain attribute read, and the base layout compares every property's channel
_ACTION = Channel.ACTION


def merge_by_type(props: Sequence[Property],
                  cache: dict[tuple[int, ...], Any] | None = None) -> list[Property]:
    """One merged property per type (7.4.2), in first-appearance order; non-combinable
    properties come back one by one, sorted by priority.

    With a cache, a list of the same instances (pushed-down properties are shared by every
    DOF entry of a pose) is merged once per plan."""
    if cache is not None:
        whole = (-1, *map(id, props))
        hit = cache.get(whole)
        if hit is None:
            hit = cache[whole] = _merge_groups(props, cache)
        return list(hit)
    return _merge_groups(props, None)


def _merge_groups(props: Sequence[Property], cache: dict[tuple[int, ...], Any] | None
                  ) -> list[Property]:
    groups: dict[type[Property], list[Property]] = defaultdict(list)
    for p in props:
        groups[type(p)].append(p)
    out: list[Property] = []
    for cls, group in groups.items():
        group.sort(key=lambda p: p.origin.sort_key())
        if not cls.combinable:
            out.extend(group)
            continue
        if cache is None:
            out.append(cls.combine_all(group))
            continue
        if len(group) == 1:  # its merge depends on it alone (immutable): kept on it
            merged = group[0].memo.get("merged")
            if merged is None:
                merged = group[0].memo["merged"] = cls.combine_all(group)
            out.append(merged)
            continue
        key = tuple(id(p) for p in group)
        merged = cache.get(key)
        if merged is None:
            merged = cache[key] = cls.combine_all(group)
        out.append(merged)
    return out


def base_value(props: Sequence[Property], cls: type[Property] | None, default: float,
               cache: dict[tuple[int, ...], Any] | None = None) -> float:
    """Value from properties of the action description only (the base layout)."""
    if cls is None:
        return default
    mine = [p for p in props if isinstance(p, cls) and p.origin.channel <= _ACTION]
    return _merged_value(mine, default, cache)


def base_timing(props: Sequence[Property], dur_cls: type[Property] | None,
                hold_cls: type[Property] | None, cache: dict[tuple[int, ...], Any]
                 ) -> tuple[float, float]:
    """(duration, hold) of the base layout: :func:`base_value` of both, once per plan for
    the same instances (the DOF entries of a pose share theirs)."""
    durs, holds = [], []
    for p in props:
        if p.origin.channel <= _ACTION:
            if dur_cls is not None and isinstance(p, dur_cls):
                durs.append(p)
            elif hold_cls is not None and isinstance(p, hold_cls):
                holds.append(p)
    key = (-2, *map(id, durs), -3, *map(id, holds))
    hit = cache.get(key)
    if hit is None:
        hit = cache[key] = (_merged_value(durs, DEFAULT_DURATION_S, cache),
                            _merged_value(holds, DEFAULT_HOLD_S, cache))
    return hit


def _merged_value(props: Sequence[Property], default: float,
                  cache: dict[tuple[int, ...], Any] | None) -> float:
    """:func:`base_value` of instances already filtered (one class, the action's own)."""
    if not props:
        return default
    (merged,) = merge_by_type(props, cache)
    return max(0.0, merged.effect("value", default))


def merged_dof_values(pose: Node, skeleton: Skeleton) -> dict[str, float]:
    """The pose's own absolute joint values (what its DOF entries say before solving)."""
    out: dict[str, float] = {}
    for n in pose.children:
        if skeleton.is_signal(n.track):
            continue
        vals = [p for p in n.attached if p.name == "SetDOFValue"]
        if vals:
            merged = type(vals[0]).combine_all(sorted(vals, key=lambda p: p.origin.sort_key()))
            m = merged.merged.get("value")
            if m is not None and m.absolute:
                out[n.track] = m.offset
    return out


def merged_signal_values(pose: Node, skeleton: Skeleton) -> dict[str, float]:
    out: dict[str, float] = {}
    for n in pose.children:
        if skeleton.is_signal(n.track):
            vals = [p for p in n.attached if p.name == "SetDOFValue"]
            if vals:
                merged = type(vals[0]).combine_all(sorted(vals, key=lambda p: p.origin.sort_key()))
                out[n.track] = merged.effect("value", skeleton.rest_value(n.track))
    return out


__all__ = ["DEFAULT_DURATION_S", "DEFAULT_HOLD_S", "base_timing", "base_value",
           "merge_by_type", "merged_dof_values", "merged_signal_values"]
