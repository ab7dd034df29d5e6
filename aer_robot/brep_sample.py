"""Vectorised sampling of a BRep (thesis 7.2, 7.5: the hot path of simulation and streaming).

:class:`_Compiled` holds flat arrays of all transition elements, built once per plan
change; :meth:`_Compiled.evaluate` computes every track's value, tension, damping and the
isoangle gains kL, kH (eqs 6.10-6.11) at a sorted array of times, moving samples through
the curve bank (6.1). :meth:`aer_robot.brep.BRep.sample` is its public face.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.brep_elements import Samples, track_gains
from aer_robot.curves import CurveBank, OffsetCurve
from aer_robot.errors import PlanError
from aer_robot.skeleton import Skeleton

if TYPE_CHECKING:
    from aer_robot.brep import BRep


#: samples per piece of a DOF row in the gain computation (a row of a minute at 1 kHz)
_GAIN_COLUMNS: Final = 65536
#: moving samples per piece of the curve evaluation (a few 256 kB temporaries)
_MOVING_CHUNK: Final = 32768


@dataclass
class _Compiled:
    """Flat arrays of all elements, built once per plan change, for vectorised sampling."""

    skeleton: Skeleton
    names: tuple[str, ...]
    n_dofs: int
    track_of: NDArray[np.int64]  # per element, grouped by track then time
    start: FloatArray
    dur: FloatArray
    end: FloatArray
    v0: FloatArray
    v1: FloatArray
    curve_id: NDArray[np.int64]
    t0: FloatArray
    t1: FloatArray
    d0: FloatArray
    d1: FloatArray
    offsets: list[tuple[int, tuple[OffsetCurve, ...]]]
    bounds: NDArray[np.int64]  # track k's elements are [bounds[k], bounds[k+1])
    rest: FloatArray
    bank: CurveBank
    damping_is_ratio: bool  # no element sets damping: kd = ratio x T everywhere
    _run_cache: dict[int, tuple[NDArray[np.int64], NDArray[np.int64]]] = field(
        default_factory=dict)

    @staticmethod
    def build(b: BRep) -> _Compiled:
        sk = b.skeleton
        names = sk.track_names
        rows: list[tuple[float, ...]] = []
        offsets: list[tuple[int, tuple[OffsetCurve, ...]]] = []
        curves: dict[tuple[float, float, float, float], int] = {}
        bounds = [0]
        rest = np.array([b.rest_value(n) for n in names])
        for k, name in enumerate(names):
            value = float(rest[k])
            # the gains as the one resolver of unset tension and damping gives them
            for e, g in zip(b.tracks[name], track_gains(b, name), strict=True):
                end_val = value if e.value is None else e.value
                cid = curves.setdefault(e.curve.as_tuple(), len(curves))
                rows.append((k, e.start_s, e.duration_s, e.end_s, value, end_val, cid,
                             g.tension_start_nm_per_rad, g.tension_end_nm_per_rad,
                             g.damping_start_nm_s_per_rad, g.damping_end_nm_s_per_rad))
                if e.offsets:
                    offsets.append((len(rows) - 1, e.offsets))
                value = end_val
            bounds.append(len(rows))
        arr = np.array(rows, dtype=np.float64).reshape(-1, 11)
        # sampling needs every track's starts in order (one array op: a clear error, not
        # numpy's "repeats may not contain negative values" in _step_fill)
        bad = np.flatnonzero((np.diff(arr[:, 1]) < 0) & (np.diff(arr[:, 0]) == 0))
        if bad.size:
            i = int(bad[0])
            name = names[int(arr[i, 0])]
            raise PlanError(f"track {name}: an element starting {arr[i + 1, 1]:.3f} s is out "
                            f"of time order after one starting {arr[i, 1]:.3f} s (7.2)")
        return _Compiled(
            skeleton=sk, names=names, n_dofs=len(sk.dofs), track_of=arr[:, 0].astype(np.int64),
            start=arr[:, 1], dur=arr[:, 2], end=arr[:, 3], v0=arr[:, 4], v1=arr[:, 5],
            curve_id=arr[:, 6].astype(np.int64), t0=arr[:, 7], t1=arr[:, 8], d0=arr[:, 9],
            d1=arr[:, 10], offsets=offsets, bounds=np.array(bounds, dtype=np.int64), rest=rest,
            bank=CurveBank(list(curves)),
            damping_is_ratio=not any(e.start_damping is not None or e.end_damping is not None
                                     for tr in b.tracks.values() for e in tr),
        )

    def _runs(self, n_tracks: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The step fill's runs over the first ``n_tracks`` tracks (track-major): per run its
        track and the element whose start opens it (-1: the track's start), built once."""
        key = n_tracks
        got = self._run_cache.get(key)
        if got is None:
            n_el = int(self.bounds[n_tracks])
            track = np.concatenate((np.arange(n_tracks), self.track_of[:n_el]))
            el = np.concatenate((np.full(n_tracks, -1), np.arange(n_el)))
            order = np.argsort(track, kind="stable")  # each track's start, then its elements
            got = (track[order], el[order])
            self._run_cache[key] = got
        return got

    def _step_fill(self, i_start: NDArray[np.int64], n_t: int, n_tracks: int,
                   first: FloatArray, after: FloatArray) -> FloatArray:
        """(n_tracks, n_t): per track, ``first[k]`` until its first element starts, then each
        element's ``after`` value from its start until the next element of the track starts."""
        track, el = self._runs(n_tracks)
        opens = np.concatenate(([0], i_start))[el + 1]
        opens += track * n_t
        lengths = np.diff(opens, append=n_tracks * n_t)
        values = np.where(el < 0, first[track], np.concatenate(([0.0], after))[el + 1])
        return np.repeat(values, lengths).reshape(n_tracks, n_t)

    def _moving(self, moving: NDArray[np.int64], counts: NDArray[np.int64], t: FloatArray,
                i_start: NDArray[np.int64], value: FloatArray, tension: FloatArray,
                damping: FloatArray | None) -> None:
        """Moving samples of the elements ``moving`` (grouped by curve): the value through
        the element's curve (6.1) and, where its gains change, tension and damping."""
        n_t, n_d = t.size, self.n_dofs
        cnt = counts[moving]
        cids = self.curve_id[moving]
        csum = np.cumsum(cnt)
        cuts = np.union1d(np.flatnonzero(np.diff(cids)) + 1,
                          np.flatnonzero(np.diff(csum // _MOVING_CHUNK)) + 1).tolist()
        ramps = (self.t0 != self.t1) | (self.d0 != self.d1)
        value_flat, tension_flat = value.ravel(), tension.ravel()
        for lo, hi in zip([0, *cuts], [*cuts, moving.size], strict=True):
            els, c = moving[lo:hi], cnt[lo:hi]
            total = int(csum[hi - 1] - (csum[lo - 1] if lo else 0))
            first = np.cumsum(c) - c  # where each element's run starts in the piece
            si = np.arange(total)  # sample index: the run's start plus the index within it
            si += np.repeat(i_start[els] - first, c)
            tn = t[si]
            tn -= np.repeat(self.start[els], c)
            tn *= np.repeat(1.0 / self.dur[els], c)  # moving elements have dur > 0
            p = self.bank.progress(int(cids[lo]), tn)
            trk = self.track_of[els]
            flat = si
            flat += np.repeat(trk * n_t, c)
            v0 = self.v0[els]
            moved = p * np.repeat(self.v1[els] - v0, c)
            moved += np.repeat(v0, c)
            value_flat[flat] = moved
            # Gains change only where an element's start and end gains differ; elsewhere the
            # step fill already holds them.
            ramp_el = (trk < n_d) & ramps[els]
            if np.any(ramp_el):
                ramp = np.repeat(ramp_el, c)
                el = np.repeat(els, c)[ramp]
                flat = flat[ramp]
                pc = np.clip(p[ramp], 0.0, 1.0)
                tension_flat[flat] = self.t0[el] + (self.t1[el] - self.t0[el]) * pc
                if damping is not None:
                    damping.ravel()[flat] = self.d0[el] + (self.d1[el] - self.d0[el]) * pc

    def _gains(self, value: FloatArray, tension: FloatArray, damping: FloatArray | None,
               i_start: NDArray[np.int64], reach: NDArray[np.int64]
               ) -> tuple[FloatArray, FloatArray]:
        """kH = T (v - thL) / (thH - thL), kL = T - kH (eqs 6.10-6.11, no external torque),
        the formula of aer_robot.actuator.isoangle_gains, and ``damping`` = ratio x T when
        given. Computed in place on pieces of a DOF row that stay in cache; a piece that no
        element changes (a DOF at rest, a long hold) holds one value and one tension, so its
        gains are computed once and filled."""
        sk = self.skeleton
        n_d, n_t = tension.shape
        step = _GAIN_COLUMNS
        n_ch = -(-n_t // step)
        # the pieces an element's start, move or offsets touch
        rows = self.track_of[: i_start.size]
        touch = i_start < reach
        marks = np.zeros((n_d, n_ch + 1), dtype=np.int64)
        if n_t:
            np.add.at(marks, (rows[touch], i_start[touch] // step), 1)
            np.add.at(marks, (rows[touch], (np.minimum(reach, n_t)[touch] - 1) // step + 1), -1)
        still = np.cumsum(marks, axis=1)[:, :n_ch] == 0
        lo_all = sk.theta_low_rad
        span_all = sk.theta_high_rad - sk.theta_low_rad
        ratio = float(sk.default_damping_ratio)
        k_high = np.empty((n_d, n_t))
        k_low = np.empty((n_d, n_t))
        rk, ck = np.nonzero(still)
        if rk.size:  # the same operations on one sample per still piece
            tr0 = tension[rk, ck * step]
            kh0 = value[rk, ck * step] - lo_all[rk]
            kh0 *= tr0
            kh0 /= span_all[rk]
            np.maximum(kh0, 0.0, out=kh0)
            np.minimum(kh0, tr0, out=kh0)
            kl0 = tr0 - kh0
            d0 = tr0 * ratio
            for i, (k, c) in enumerate(zip(rk.tolist(), ck.tolist(), strict=True)):
                a, z = c * step, c * step + step
                k_high[k, a:z] = kh0[i]
                k_low[k, a:z] = kl0[i]
                if damping is not None:
                    damping[k, a:z] = d0[i]
        lo, set_span = lo_all.tolist(), span_all.tolist()
        rk, ck = np.nonzero(~still)
        for k, c in zip(rk.tolist(), ck.tolist(), strict=True):
            lo_k, span_k = lo[k], set_span[k]
            a, z = c * step, c * step + step
            kh, tr = k_high[k, a:z], tension[k, a:z]
            if damping is not None:
                np.multiply(tr, ratio, out=damping[k, a:z])
            np.subtract(value[k, a:z], lo_k, out=kh)
            kh *= tr
            kh /= span_k
            np.maximum(kh, 0.0, out=kh)
            np.minimum(kh, tr, out=kh)
            np.subtract(tr, kh, out=k_low[k, a:z])
        return k_low, k_high

    def evaluate(self, t: FloatArray) -> Samples:
        n_t, n_tr, n_d = t.size, len(self.names), self.n_dofs
        sk = self.skeleton
        i_start = np.searchsorted(t, self.start, side="left")
        i_move_end = np.searchsorted(t, self.start + self.dur, side="left")
        # Held and idle samples: the state after the latest element that has started.
        value = self._step_fill(i_start, n_t, n_tr, self.rest, self.v1)
        dof_el = int(self.bounds[n_d])
        tdef = np.full(n_d, sk.default_tension_nm_per_rad)
        tension = self._step_fill(i_start[:dof_el], n_t, n_d, tdef, self.t1[:dof_el])
        # where no damping is set anywhere it is the default ratio of the tension (6.3.6),
        # computed with the gains below
        ratio_only = self.damping_is_ratio
        damping = (np.empty((n_d, n_t)) if ratio_only else
                   self._step_fill(i_start[:dof_el], n_t, n_d, sk.default_damping_ratio * tdef,
                                   self.d1[:dof_el]))
        # Moving samples, grouped by curve (stable: a track's elements in time order), in
        # pieces of about _MOVING_CHUNK samples so the temporaries stay in cache.
        counts = i_move_end - i_start
        moving = np.nonzero(counts > 0)[0]
        if moving.size:
            self._moving(moving[np.argsort(self.curve_id[moving], kind="stable")], counts, t,
                         i_start, value, tension, None if ratio_only else damping)
        # Offset curves over each element's transition and hold.
        reach = np.maximum(i_move_end, i_start + 1)  # samples an element changes
        for j, curves in self.offsets:
            a = int(i_start[j])
            z = int(np.searchsorted(t, self.end[j], side="right"))
            if z > a:
                k = int(self.track_of[j])
                elapsed = t[a:z] - self.start[j]
                span = float(self.end[j] - self.start[j])
                for c in curves:
                    value[k, a:z] += c.evaluate(elapsed, span)
                reach[j] = max(int(reach[j]), z)
        k_low, k_high = self._gains(value, tension, damping if ratio_only else None,
                                    i_start[:dof_el], reach[:dof_el])
        return Samples(times_s=t, tracks=self.names, n_dofs=n_d, value=value.T,
                       tension=tension.T, damping=damping.T, k_low=k_low.T, k_high=k_high.T)
