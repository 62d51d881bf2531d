"""``shearband sweep``: every point of a sweep file into its own run directory."""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ..io.case import Case
from ..io.sweep import load_sweep
from .directory import _prepare_directory, run_case


def _run_point(args: tuple[Case, Path, bool]) -> int:
    case, out_dir, force = args
    return run_case(case, out_dir, force=force, quiet=True)


def run_sweep_file(path: str, out_dir: Path, overrides: list[str], *, force: bool = False,
                   workers: int = 1) -> int:
    """``shearband sweep``: every point into ``out_dir/<label>``; the worst exit code."""
    points = load_sweep(path, overrides)
    if workers < 1:
        raise InputError("must be >= 1", key="--workers")
    jobs = [(case, out_dir / _safe(label), force) for label, case in points]
    for _, directory, _ in jobs:
        _prepare_directory(directory, force, resume=False)
    from tqdm import tqdm

    bar = dict(total=len(jobs), disable=not sys.stderr.isatty(), unit="case")
    codes: list[int] = []
    if workers == 1:
        for job in tqdm(jobs, **bar):
            codes.append(_run_point(job))
            if codes[-1] >= 128:  # interrupted: leave the remaining points
                return codes[-1]
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:
            codes = list(tqdm(pool.map(_run_point, jobs), **bar))
    return max(codes, default=0)


def _safe(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._=-," else "_" for ch in label)
