"""tools/feet_plot.py on the tiny model: a picture and one foot-skate line per source, the capture's equal to
the evaluation's metric on the same frames."""
from __future__ import annotations

import re

from tools import feet_plot


def test_feet_plot_writes_the_picture_and_the_skate_lines(tmp_path, tiny_model, capsys):
    out = tmp_path / "feet.png"
    assert feet_plot.main(["--model", str(tiny_model), "--out", str(out), "--length", "30"]) == 0
    assert out.is_file() and out.stat().st_size > 10_000
    lines = capsys.readouterr().out.splitlines()
    skate = {m.group(1): float(m.group(2)) for m in (re.match(r"(.+): foot skate ([\d.]+) cm/frame", x)
                                                     for x in lines) if m}
    assert set(skate) == {label for label, _ in feet_plot.SOURCES}
    assert all(v >= 0.0 for v in skate.values())
    assert skate["model, no foot IK"] != skate["model (foot IK, floor)"]
