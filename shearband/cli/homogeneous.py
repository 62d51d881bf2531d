"""``shearband homogeneous``: the paper's homogeneous steady state against rate, as CSV.

The rates (``--q`` or ``--q-range``) are checked up front, the rows are
solved a chunk at a time by :func:`shearband.physics.homogeneous.steady_states`
and streamed to stdout or written atomically to ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError, one_line
from .console import raise_received

if TYPE_CHECKING:
    import numpy as np

    from ..physics.params import Parameters


def _parse_parameter(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise InputError(f"expected NAME=VALUE, got {text!r}", source="--set")
    try:
        return name, float(value)
    except ValueError:
        raise InputError(f"value {value!r} is not a number", key=name, source="--set") from None


#: Most rates of ``--q-range`` (the rows are streamed; this bounds the time).
MAX_RATES = 10**5
#: Smallest rate the steady-state solve takes (below it ``4 eps0 C0 / q`` overflows).
MIN_RATE = 1e-300
#: Rows of ``homogeneous`` on stdout held back until they are all known (an error prints none).
BUFFERED = 4096
#: Rates solved at once (memory grows with it: each rate scans a grid of compactivities).
CHUNK = 256


#: The ``homogeneous`` CSV columns (its ``--help`` epilog; docs/model.md says the same).
HOMOGENEOUS_COLUMNS = """\
columns of the CSV (header q,chi_ss,s_over_p,gamma,v_over_v0):
  q          imposed plastic strain rate, q = tau * gamma_dot_pl (the inertial number)
  chi_ss     steady compactivity X / v_Z (dimensionless)
  s_over_p   steady shear stress over the pressure, s/p
  gamma      mechanical noise strength Gamma = 2 (s/s0) C0 (T - m) = (s/s0) q / (eps0 Lambda)
             (eq:Gamma), a rate in units of 1/tau like rho; 0 where it underflows (below ~1e-308)
  v_over_v0  steady volume per grain volume, V/V0 (eq:V4)
a rate with several steady states reports the most dilated stable one (all are listed on stderr)."""


def _rates(args: argparse.Namespace, q0: float) -> list[float] | np.ndarray:
    """The rates of ``homogeneous``, each checked to lie in ``[MIN_RATE, q0)`` (else one line naming the option)."""
    import numpy as np

    accepted = f"outside [{MIN_RATE:g}, q0 = {q0!r})"
    if args.q_range is not None:
        first, last, n = args.q_range
        try:
            qmin, qmax = float(first), float(last)
        except ValueError:
            raise InputError(
                f"expects QMIN QMAX N (two numbers and an integer), got {' '.join(args.q_range)}", key="--q-range"
            ) from None
        try:
            count = int(n)
        except ValueError:
            raise InputError(f"N must be a whole number of rates, got {n!r}", key="--q-range") from None
        for name, value in (("QMIN", qmin), ("QMAX", qmax)):
            if not MIN_RATE <= value < q0:  # (NaN fails too)
                raise InputError(f"{name} = {value!r} is {accepted}", key="--q-range")
        if qmin > qmax:
            raise InputError(f"needs QMIN <= QMAX, got {qmin!r} > {qmax!r}", key="--q-range")
        if count < 1:
            raise InputError(f"needs N >= 1 rates, got {count}", key="--q-range")
        if count > MAX_RATES:
            raise InputError(
                f"N = {count} rates is more than {MAX_RATES:.0e}; use fewer rates (or several ranges)", key="--q-range"
            )
        return np.clip(np.geomspace(qmin, qmax, count), qmin, qmax)
    rates = [float(v) for v in (args.q if args.q else np.geomspace(1e-7, 0.5, 61))]
    for value in rates:
        if not MIN_RATE <= value < q0:
            raise InputError(f"q = {value!r} is {accepted}", key="--q")
    return rates


def _rows(q: list[float] | np.ndarray, p: Parameters) -> Iterator[str]:
    """The CSV rows of ``homogeneous``, computed a chunk of rates at a time."""
    import numpy as np

    from ..physics.homogeneous import steady_states

    for start in range(0, len(q), CHUNK):
        chunk = [float(v) for v in q[start : start + CHUNK]]
        try:
            solved = steady_states(np.asarray(chunk), p)
        except ArithmeticError as err:
            raise InputError(
                f"the steady-state solve failed for q in [{chunk[0]!r}, {chunk[-1]!r}] "
                f"({type(err).__name__}: {one_line(str(err))})",
                key="--q",
            ) from None
        raise_received()  # (a stop signal during the solve: before any of its rows is written)
        for value, states in zip(chunk, solved):
            stable = [st for st in states if st.stable]
            if not stable:
                raise InputError(f"no homogeneous steady state carries q = {value!r} with these parameters", key="--q")
            chosen = stable[-1]
            if len(states) > 1:
                listed = ", ".join(f"{st.chi_ss:.6g}{'' if st.stable else ' (unstable)'}" for st in states)
                print(
                    f"shearband: q = {chosen.q:.6g} has {len(states)} steady states, chi_ss = {listed}; "
                    f"reporting the most dilated stable one",
                    file=sys.stderr,
                )
            yield (
                ",".join(repr(v) for v in (chosen.q, chosen.chi_ss, chosen.s_over_p, chosen.gamma, chosen.v_over_v0))
                + "\n"
            )


def _csv_target(text: str) -> Path:
    """``homogeneous --out FILE.csv`` checked before anything is solved, as ``run`` checks its
    ``--out``: a name the file system can hold, in a directory that exists (exit 2, one line)."""
    import os
    import stat

    from ..io.atomic import writable_target
    from ..run.ownership import check_out_path

    out = Path(text)
    check_out_path(out)
    parent = out.parent
    try:
        mode = os.stat(parent).st_mode
    except FileNotFoundError:
        raise InputError(f"cannot write the CSV: the directory {str(parent)!r} does not exist", source=text) from None
    except NotADirectoryError:
        mode = 0
    except OSError as err:
        raise InputError(
            f"cannot write the CSV in {str(parent)!r}: {one_line(err.strerror or err)}", source=text
        ) from None
    if not stat.S_ISDIR(mode):
        raise InputError(f"cannot write the CSV: {str(parent)!r} is not a directory", source=text)
    return writable_target(out)


def homogeneous(args: argparse.Namespace) -> int:
    """``shearband homogeneous``: the paper's steady state, one CSV row per q (streamed)."""
    from ..physics.params import make_parameters

    overrides = dict(_parse_parameter(item) for item in args.set)
    try:
        p = make_parameters(args.material, args.tapping, overrides)
    except InputError as err:
        raise err.located("--set") from None
    q = _rates(args, p.q0)
    target = _csv_target(args.out) if args.out else None
    header = "q,chi_ss,s_over_p,gamma,v_over_v0\n"
    if target is not None:
        from ..io.atomic import atomic_text_stream

        with atomic_text_stream(target) as handle:
            handle.write(header)
            for row in _rows(q, p):
                handle.write(row)
    else:  # all or nothing up to BUFFERED rows (an error leaves stdout empty), streamed beyond
        held: list[str] | None = [header]
        for row in _rows(q, p):
            if held is None:
                sys.stdout.write(row)
                continue
            held.append(row)
            if len(held) > BUFFERED:
                sys.stdout.write("".join(held))
                held = None
        if held is not None:
            sys.stdout.write("".join(held))
    return 0
