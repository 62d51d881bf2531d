"""The homogeneous model: the paper's 0D steady state (docs/model.md, "Homogeneous steady state").

Each parameter set is the data set's case parameters with the free values
(:meth:`~shearband.physics.params.Parameters.with_values`, validated), and each
data set is one vectorized root search over its rates
(:func:`~shearband.physics.theory_table.stable_values`: the most dilated stable
steady state, NaN where none is stable), so a parameter set costs one solve per
data set whatever its number of rates.  A batch of parameter sets (the walkers of
an ensemble sampler, the columns of a Jacobian) is one call.

``eq:V4`` is the only equation in which ``eps1`` and ``eps_a`` enter: the steady
state ``(chi_ss, s/p)`` of a parameter set is kept under the values of the other
parameters, and a set that differs from a kept one in ``eps1`` or ``eps_a`` alone
costs only ``eq:V4`` at the kept ``chi_ss`` (:func:`~shearband.physics.volume.volume`,
the function the root search uses).

Observables: ``chi`` is ``chi_ss``, ``s_over_p`` is ``s_ss``, ``v_over_v0`` is
``V/V0``, and ``thickness_change`` is ``H (V/V0 - 1)`` for the height ``H`` of
``model.height``: ``experiment.band_height`` ("band", the paper's Fig. 1 with
``h = 1 mm``), the layer's ``layer.width`` grain diameters ("layer", a layer
flowing uniformly), or a height in mm.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import fields

import numpy as np

from ..errors import ParameterError
from ..physics.params import Parameters
from ..physics.theory_table import stable_values
from ..physics.volume import volume
from .models import Model, experiment_of, grain_size_mm, relative, unit_factor
from .spec import DataSet, FitSpec

#: The parameters that enter eq:V4 only (not the steady state's chi_ss and s/p).
VOLUME_ONLY = ("eps1", "eps_a")
#: Steady states kept (per data set and parameter values).
KEPT = 4096


def _dynamic_key(p: Parameters) -> tuple:
    return tuple(getattr(p, f.name) for f in fields(p) if f.name not in VOLUME_ONLY)


class HomogeneousModel(Model):
    """Predictions of the 0D steady state (see the module docstring)."""

    kind = "homogeneous"

    def __init__(self, spec: FitSpec):
        super().__init__(spec)
        self.solves = 0
        self.reused = 0
        self._kept: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self.factors = [self._factor(d) for d in spec.datasets]

    def _factor(self, d: DataSet) -> float:
        if d.table.observable != "thickness_change":
            return 1.0
        height = self.spec.height
        if height == "band":
            h_mm = 1e3 * experiment_of(d.case).band_height
        elif height == "layer":
            h_mm = d.case.layer.width * grain_size_mm(d.case)
        else:
            assert isinstance(height, (int, float))
            h_mm = float(height)
        return h_mm * unit_factor(d, native_mm=True)

    def parameters_of(self, v: Sequence[float] | np.ndarray, d: DataSet) -> Parameters:
        """The data set's parameters with the free values (raises ParameterError if invalid)."""
        names = {key.rpartition(".")[2]: value for key, value in self.changes(v, d).items()}
        return d.case.params.with_values(**names) if names else d.case.params

    def state(self, p: Parameters, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(chi_ss, s/p, V/V0)`` at the rates of data set ``index``."""
        key = (index, _dynamic_key(p))
        kept = self._kept.get(key)
        if kept is None:
            out = stable_values(self.datasets[index].q, p)
            self.solves += 1
            self._kept[key] = (out[:, 0], out[:, 1])
            while len(self._kept) > KEPT:
                self._kept.popitem(last=False)
            return out[:, 0], out[:, 1], out[:, 2]
        self.reused += 1
        self._kept.move_to_end(key)
        chi, s = kept
        with np.errstate(all="ignore"):
            v = np.where(np.isfinite(chi), volume(np.where(np.isfinite(chi), chi, 1.0), p), np.nan)
        return chi, s, v

    def observable(self, d: DataSet, chi: np.ndarray, s: np.ndarray, v: np.ndarray, factor: float) -> np.ndarray:
        name = d.table.observable
        if name == "chi":
            return chi
        if name == "s_over_p":
            return s
        if name == "v_over_v0":
            return v
        return factor * (v - 1.0)  # thickness_change

    def predict_one(self, v: Sequence[float] | np.ndarray) -> np.ndarray:
        out = np.full(self.rows, np.nan)
        for i, d in enumerate(self.datasets):
            try:
                p = self.parameters_of(v, d)
            except ParameterError as err:
                self.fail(f"parameters outside their ranges ({err.key}: {err.message})")
                return np.full(self.rows, np.nan)
            chi, s, vol = self.state(p, i)
            if not np.all(np.isfinite(chi)):
                self.fail(f"no stable steady state at some rate of data set {d.name}")
                return np.full(self.rows, np.nan)
            out[self.offsets[i] : self.offsets[i + 1]] = relative(self.observable(d, chi, s, vol, self.factors[i]), d)
        return out

    def predict(self, V: np.ndarray) -> np.ndarray:
        V = np.atleast_2d(np.asarray(V, dtype=float))
        self.evaluations += len(V)
        return np.array([self.predict_one(v) for v in V])

    def curve(self, v: Sequence[float] | np.ndarray, index: int, x: np.ndarray) -> np.ndarray | None:
        """The model's curve at control values ``x`` (rad/s or 1/tau) of data set ``index``, mapped as the data."""
        d = self.datasets[index]
        try:
            p = self.parameters_of(v, d)
        except ParameterError:
            return None
        to_q = float(d.q[0] / d.table.x[0])  # q_b is proportional to omega (docs/model.md)
        q = np.asarray(x, dtype=float) * to_q
        out = stable_values(q, p)
        values = self.observable(d, out[:, 0], out[:, 1], out[:, 2], self.factors[index])
        if d.reference is None:
            return values
        ref = stable_values(d.q[d.reference : d.reference + 1], p)[0]
        return values - self.observable(d, ref[0:1], ref[1:2], ref[2:3], self.factors[index])[0]

    def counters(self) -> dict[str, int]:
        return {"evaluations": self.evaluations, "steady_state_solves": self.solves, "volume_only_reuses": self.reused}
