"""MJCF text for the downstream tasks' objects: sphere-chain rods, square sockets, beakers."""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.mjcf import vec

RIGID = 'solref="0.004 1" solimp="0.95 0.99 0.001"'
HIDDEN = 'group="3" rgba="0 0 0 0"'  # collision-only geoms: the camera renders groups 0-2


def sphere_chain(
    length_m: float,
    radius_m: float,
    pitch_m: float,
    density: float,
    friction: float = 0.8,
    start_m: float = 0.0,
) -> str:
    """Collision spheres along local +z from ``start_m`` to ``length_m`` (a rod's contact shape).

    Spheres touch a flat pad along the rod's whole line, so a held rod draws its in-hand angle
    on the taxel grid; one capsule would touch in at most two points.
    """
    n = max(int(np.ceil((length_m - start_m - 2 * radius_m) / pitch_m)) + 1, 2)
    zs = np.linspace(start_m + radius_m, length_m - radius_m, n)
    return "".join(
        f'<geom type="sphere" size="{radius_m:.4f}" pos="0 0 {z:.4f}" density="{density:.0f}" '
        f'friction="{friction} 0.02 0.001" condim="4" {HIDDEN} {RIGID}/>'
        for z in zs
    )


def socket(
    prefix: str, inner_half_m: float, depth_m: float, wall_m: float, rgba: str, friction: float = 0.3
) -> str:
    """A square hole (4 walls and a floor) whose opening is at local z = 0, going down."""
    h, c = depth_m / 2, inner_half_m + wall_m / 2
    walls = [
        ((0, c), (inner_half_m + wall_m, wall_m / 2)),
        ((0, -c), (inner_half_m + wall_m, wall_m / 2)),
        ((c, 0), (wall_m / 2, inner_half_m)),
        ((-c, 0), (wall_m / 2, inner_half_m)),
    ]
    out = "".join(
        f'<geom name="{prefix}_wall{i}" type="box" pos="{vec(p)} {-h:.4f}" size="{vec(s)} {h:.4f}" '
        f'rgba="{rgba}" friction="{friction} 0.02 0.001" {RIGID}/>'
        for i, (p, s) in enumerate(walls)
    )
    floor = inner_half_m + wall_m
    return out + (
        f'<geom name="{prefix}_floor" type="box" pos="0 0 {-depth_m - 0.003:.4f}" '
        f'size="{floor:.4f} {floor:.4f} 0.003" rgba="{rgba}" {RIGID}/>'
    )


def beaker(prefix: str, radius_m: float, height_m: float, rgba: str, segments: int = 12) -> str:
    """An open cylinder of ``segments`` wall boxes and a floor, base at local z = 0."""
    wall, h = 0.002, height_m / 2
    chord = 2 * (radius_m + wall) * np.tan(np.pi / segments) + 0.001
    parts = [
        f'<geom name="{prefix}_floor" type="cylinder" size="{radius_m + wall:.4f} 0.002" pos="0 0 0.002" '
        f'rgba="{rgba}" {RIGID}/>'
    ]
    for k in range(segments):
        a = 2 * np.pi * k / segments
        x, y = (radius_m + wall / 2) * np.cos(a), (radius_m + wall / 2) * np.sin(a)
        parts.append(
            f'<geom type="box" pos="{x:.4f} {y:.4f} {h:.4f}" size="{wall / 2:.4f} {chord / 2:.4f} {h:.4f}" '
            f'euler="0 0 {a:.4f}" rgba="{rgba}" {RIGID}/>'
        )
    return "".join(parts)


def colour(rng: np.random.Generator, low: float = 0.1, high: float = 0.95, alpha: float = 1.0) -> str:
    return vec((*rng.uniform(low, high, 3), alpha))
