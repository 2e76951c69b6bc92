"""A metric file as torchrl's CSVLogger writes it: one "step,value" line per logged value."""

import math
from pathlib import Path


def read_scalars(path: Path) -> tuple[dict[int, float], int]:
    """{step: value} of the file's well-formed lines (the last one wins for a step) and the number of
    lines dropped as malformed, such as a line cut off by a run still writing. Missing file: ({}, 0)."""
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return {}, 0
    values, dropped = {}, 0
    for line in lines:
        if not line.strip():
            continue
        try:
            step, value = line.split(",")
            step_f, value_f = float(step), float(value)
            if not math.isfinite(step_f):
                raise ValueError(step)
        except ValueError:
            dropped += 1
            continue
        values[int(step_f)] = value_f
    return dict(sorted(values.items())), dropped
