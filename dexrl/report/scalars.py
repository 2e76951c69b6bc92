"""A metric file as torchrl's CSVLogger writes it: one "step,value" line per logged value."""

from pathlib import Path

from ..run_folder import scalar_lines


def read_scalars(path: Path) -> tuple[dict[int, float], int]:
    """{step: value} of the file's well-formed lines (the last one wins for a step) and the number of
    lines dropped as malformed, such as a line cut off by a run still writing. Missing file: ({}, 0)."""
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return {}, 0
    values, dropped = {}, 0
    for _, parsed in scalar_lines(text):
        if parsed is None:
            dropped += 1
            continue
        values[parsed[0]] = parsed[1]
    return dict(sorted(values.items())), dropped
