"""Physical variations of the manipulated object, for the robustness experiments.

A scale is either fixed (a number) or a range (low, high) drawn uniformly per
simulation at every reset. Mass scales the body's mass and inertia; size scales
its geoms, sites and centre of mass about the body frame (and the inertia by
size squared, as for a body of that shape). An object that starts on (or just
above) a surface (the task's object_rest_height: its body origin's height
above that surface) is raised or lowered with its size, so that the whole
placement scales about the surface: a ball resting on the table still rests on it.
"""

from numbers import Real
from typing import Sequence, Union

import numpy as np

Scale = Union[float, Sequence[float]]

FIELDS = ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos", "geom_rbound", "geom_aabb",
          "site_pos", "site_size")


def _is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, (bool, np.bool_))


def parse_scale(name: str, value: Scale) -> tuple[float, float]:
    """A scale as (low, high); a number is the range (v, v)."""
    if _is_number(value):
        low = high = float(value)
    else:
        is_list = isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))
        pair = list(value) if is_list else []
        if len(pair) != 2 or not all(map(_is_number, pair)):
            raise ValueError(f"{name} must be a number or [low, high], got {value!r}")
        low, high = map(float, pair)
    if not (np.isfinite(low) and np.isfinite(high) and 0.0 < low <= high):
        expected = "a positive number" if _is_number(value) else "positive with low <= high"
        raise ValueError(f"{name} must be {expected}, got {value!r}")
    return low, high


class ObjectScaling:
    """Per-simulation mass and size of one body, redrawn at each reset."""

    draws = 2

    def __init__(self, model, body: str, mass_scale: Scale = 1.0, size_scale: Scale = 1.0,
                 rest_height: float = 0.0):
        self.body = model.body(body).id
        self.rest_height = float(rest_height)
        self.geoms = np.flatnonzero(model.geom_bodyid == self.body)
        self.sites = np.flatnonzero(model.site_bodyid == self.body)
        self.mass_range = parse_scale("mass_scale", mass_scale)
        self.size_range = parse_scale("size_scale", size_scale)
        self.base = {f: np.array(getattr(model, f)) for f in FIELDS}

    @property
    def active(self) -> bool:
        return self.mass_range != (1.0, 1.0) or self.size_range != (1.0, 1.0)

    def apply(self, fields: dict[str, np.ndarray], ids: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Write the scales drawn from u (len(ids), 2) for simulations ids; return them."""
        (m_lo, m_hi), (s_lo, s_hi) = self.mass_range, self.size_range
        mass = m_lo + (m_hi - m_lo) * u[:, 0]
        size = s_lo + (s_hi - s_lo) * u[:, 1]
        b, g, s = self.body, self.geoms, self.sites
        fields["body_mass"][ids, b] = self.base["body_mass"][b] * mass
        fields["body_inertia"][ids, b] = self.base["body_inertia"][b] * (mass * size**2)[:, None]
        fields["body_ipos"][ids, b] = self.base["body_ipos"][b] * size[:, None]
        if self.rest_height:  # after the task's randomisation of its x and y: only the height changes here
            fields["body_pos"][ids, b, 2] = self.base["body_pos"][b, 2] + (size - 1.0) * self.rest_height
        for name, index in (("geom_size", g), ("geom_pos", g), ("geom_rbound", g), ("geom_aabb", g),
                            ("site_pos", s), ("site_size", s)):
            base = self.base[name][index]
            scale = size.reshape(-1, *([1] * base.ndim))
            fields[name][ids[:, None], index] = base * scale
        return mass, size
