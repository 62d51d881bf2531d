"""A real run whose band splits around a hot, jammed core (docs/model.md, "Band observables").

A compact sand layer (chi = 0.06) driven fast (q_b = 3e-2), 25 grain
diameters on 100 cells: past the stress peak the band's core has run past
q0 and heated to chi of several, and once the stress falls back it lies
below that core's yield stress s_y(chi) (which rises with chi): the core
jams (s = 0.517 < s_y = 0.537 at strain 0.03, q = 0 there), then creeps
below half maximum while it cools (0.04), and the band flows as two
sub-bands on either side of it.  Measured: band_count = 2 on the frames at
strain 0.03 and 0.04 (band_width 2.40 and 2.81, band_extent 2.99 and
3.08), one band at 0.01-0.02 and again from 0.05.
"""

from __future__ import annotations

import json
from pathlib import Path

from shearband import cli
from shearband.io import layout
from shearband.io.history import read_history

ROOT = Path(__file__).resolve().parents[2]


def test_compact_layer_driven_fast_splits_its_band(tmp_path, capsys):
    out = tmp_path / "run"
    code = cli.main(
        [
            "run",
            str(ROOT / "cases" / "sand_localizing.toml"),
            "--out",
            str(out),
            "--quiet",
            "--set",
            "loading.q=3e-2",
            "--set",
            "initial.chi=0.06",
            "--set",
            "layer.width=25",
            "--set",
            "layer.cells=100",
            "--set",
            "initial.center=12.5",
            "--set",
            "loading.strain=0.06",
            "--set",
            "output.every=0.01",
        ]
    )
    assert code == 0, capsys.readouterr().err
    history = read_history(out / layout.HISTORY)
    count, width, extent = history["band_count"], history["band_width"], history["band_extent"]
    split = count == 2
    assert split.any(), count
    assert (count <= 2).all() and count[0] == 0  # nothing flows before loading
    core = extent[split] - width[split]  # the jammed core between the sub-bands (0.59, 0.27 measured)
    assert (core > 0.1).all() and core.max() > 0.5, core
    one = count == 1
    assert one.any() and (extent[one] == width[one]).all()
    # a band forms as one, splits, and joins again
    first, last = int(split.argmax()), len(split) - 1 - int(split[::-1].argmax())
    assert one[:first].any() and one[last + 1 :].any()
    final = json.loads((out / layout.SUMMARY).read_text())["final"]
    assert final["band_count"] == int(count[-1]) and final["band_extent"] == extent[-1]
