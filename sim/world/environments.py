"""Environment presets: indoor and outdoor looks around a work surface at z = 0.

A preset fixes the character of a place (which textures, palette, light, clutter); each demo
draws its own variation from the demo's random generator: hues and brightness jittered, texture
scale, light direction and colour, the clutter's shapes and places. Everything is procedural
(MuJoCo's builtin textures), so nothing is loaded from disk.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from touchwild.sim.world.mjcf import Part, vec

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Preset:
    name: str
    outdoor: bool
    ground_builtin: str  # MuJoCo texture builtin: checker | gradient | flat
    ground_rgb: tuple[RGB, RGB]
    surface_builtin: str
    surface_rgb: tuple[RGB, RGB]
    backdrop_rgb: tuple[RGB, RGB]  # walls indoors, sky (top, horizon) outdoors
    light_rgb: RGB
    light_intensity: float
    clutter_count: int
    clutter_palette: tuple[RGB, ...]
    marks: str = "random"  # texture speckle: none | random | edge | cross


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "kitchen",
            False,
            "checker",
            ((0.85, 0.8, 0.7), (0.55, 0.4, 0.3)),
            "gradient",
            ((0.62, 0.45, 0.3), (0.45, 0.3, 0.18)),
            ((0.93, 0.9, 0.8), (0.8, 0.75, 0.65)),
            (1.0, 0.92, 0.8),
            0.7,
            6,
            ((0.9, 0.2, 0.1), (0.95, 0.95, 0.9), (0.2, 0.5, 0.8)),
        ),
        Preset(
            "office",
            False,
            "flat",
            ((0.4, 0.42, 0.45), (0.3, 0.3, 0.33)),
            "flat",
            ((0.85, 0.85, 0.82), (0.75, 0.75, 0.72)),
            ((0.95, 0.95, 0.95), (0.85, 0.87, 0.9)),
            (0.9, 0.95, 1.0),
            0.8,
            5,
            ((0.1, 0.1, 0.1), (0.2, 0.3, 0.7), (0.9, 0.9, 0.9)),
        ),
        Preset(
            "lab",
            False,
            "checker",
            ((0.7, 0.75, 0.8), (0.55, 0.6, 0.65)),
            "flat",
            ((0.15, 0.15, 0.17), (0.1, 0.1, 0.12)),
            ((0.8, 0.88, 0.95), (0.7, 0.8, 0.9)),
            (0.95, 1.0, 1.0),
            0.9,
            7,
            ((0.9, 0.9, 0.95), (0.3, 0.7, 0.3), (0.95, 0.6, 0.1)),
            marks="edge",
        ),
        Preset(
            "workshop",
            False,
            "flat",
            ((0.5, 0.5, 0.48), (0.4, 0.4, 0.38)),
            "gradient",
            ((0.8, 0.68, 0.48), (0.65, 0.52, 0.35)),
            ((0.6, 0.3, 0.22), (0.45, 0.22, 0.15)),
            (1.0, 0.85, 0.65),
            0.55,
            8,
            ((0.8, 0.1, 0.1), (0.3, 0.3, 0.3), (0.9, 0.8, 0.1)),
        ),
        Preset(
            "garden",
            True,
            "flat",
            ((0.25, 0.5, 0.18), (0.15, 0.35, 0.1)),
            "gradient",
            ((0.55, 0.38, 0.22), (0.4, 0.26, 0.14)),
            ((0.35, 0.6, 0.95), (0.8, 0.9, 1.0)),
            (1.0, 0.97, 0.9),
            1.0,
            6,
            ((0.2, 0.45, 0.15), (0.6, 0.4, 0.2), (0.9, 0.3, 0.5)),
        ),
        Preset(
            "market",
            True,
            "checker",
            ((0.6, 0.58, 0.55), (0.45, 0.43, 0.4)),
            "checker",
            ((0.85, 0.3, 0.25), (0.95, 0.95, 0.9)),
            ((0.7, 0.72, 0.75), (0.85, 0.85, 0.85)),
            (0.95, 0.95, 0.95),
            0.75,
            10,
            ((0.95, 0.5, 0.05), (0.9, 0.85, 0.1), (0.4, 0.7, 0.1), (0.7, 0.1, 0.15)),
        ),
        Preset(
            "beach",
            True,
            "flat",
            ((0.9, 0.8, 0.6), (0.8, 0.7, 0.5)),
            "flat",
            ((0.97, 0.97, 0.97), (0.9, 0.9, 0.9)),
            ((0.2, 0.5, 0.9), (0.75, 0.88, 1.0)),
            (1.0, 1.0, 0.92),
            1.1,
            4,
            ((0.1, 0.6, 0.8), (0.95, 0.85, 0.2), (0.9, 0.4, 0.3)),
        ),
        Preset(
            "street_night",
            True,
            "flat",
            ((0.16, 0.16, 0.17), (0.1, 0.1, 0.11)),
            "flat",
            ((0.35, 0.35, 0.38), (0.28, 0.28, 0.3)),
            ((0.02, 0.03, 0.08), (0.1, 0.08, 0.12)),
            (1.0, 0.7, 0.4),
            0.6,
            5,
            ((0.9, 0.9, 0.2), (0.2, 0.2, 0.9), (0.9, 0.2, 0.2)),
        ),
    )
}


def _jitter(rgb: RGB, rng: np.random.Generator, hue: float = 0.04, value: float = 0.15) -> RGB:
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    h = (h + rng.uniform(-hue, hue)) % 1.0
    s = float(np.clip(s * rng.uniform(0.8, 1.2), 0, 1))
    v = float(np.clip(v * rng.uniform(1 - value, 1 + value), 0, 1))
    return colorsys.hsv_to_rgb(h, s, v)


def _texture(
    name: str,
    builtin: str,
    rgb: tuple[RGB, RGB],
    marks: str,
    rng: np.random.Generator,
    repeat: float,
    kind: str = "2d",
) -> list[str]:
    rgb1, rgb2 = (_jitter(c, rng) for c in rgb)
    mark = (
        ""
        if marks == "none"
        else (
            f'mark="{marks}" random="{rng.uniform(0.01, 0.08):.3f}" '
            f'markrgb="{vec(_jitter(rgb2, rng, value=0.3))}"'
        )
    )
    return [
        f'<texture name="{name}_tex" type="{kind}" builtin="{builtin}" rgb1="{vec(rgb1)}" '
        f'rgb2="{vec(rgb2)}" width="128" height="128" {mark}/>',
        f'<material name="{name}_mat" texture="{name}_tex" texrepeat="{repeat:.2f} {repeat:.2f}" '
        f'texuniform="true" specular="0.1" shininess="0.2"/>',
    ]


def _clutter(preset: Preset, rng: np.random.Generator) -> list[str]:
    """Visual-only objects around the workspace (outside the grasping area)."""
    bodies = []
    for i in range(preset.clutter_count):
        angle = rng.uniform(-0.2 * np.pi, 1.2 * np.pi)
        radius = rng.uniform(0.38, 0.6)
        x, y = radius * np.cos(angle), 0.15 + radius * np.sin(angle)
        rgba = (*_jitter(preset.clutter_palette[i % len(preset.clutter_palette)], rng), 1.0)
        kind = rng.choice(["box", "cylinder", "sphere", "capsule"])
        size = rng.uniform(0.02, 0.07, size=3)
        half_height = size[2] if kind == "box" else size[1]
        z = size[0] if kind == "sphere" else half_height + (size[0] if kind == "capsule" else 0)
        bodies.append(
            f'<geom name="clutter{i}" type="{kind}" size="{vec(size)}" '
            f'pos="{x:.3f} {y:.3f} {z:.3f}" euler="0 0 {rng.uniform(0, np.pi):.3f}" '
            f'rgba="{vec(rgba)}" contype="0" conaffinity="0"/>'
        )
    return bodies


def _lights(preset: Preset, rng: np.random.Generator) -> list[str]:
    key = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.3), -1.0])
    colour = np.array(_jitter(preset.light_rgb, rng, hue=0.02, value=0.1))
    gain = preset.light_intensity * rng.uniform(0.8, 1.2)
    lights = [
        f'<light name="key" directional="true" pos="0 0 3" dir="{vec(key)}" '
        f'diffuse="{vec(gain * colour)}" specular="{vec(0.2 * gain * colour)}" '
        f'castshadow="false"/>'
    ]
    fill = rng.uniform(0.15, 0.35)
    lights.append(
        f'<light name="fill" pos="{rng.uniform(-1, 1):.2f} -1 1.5" dir="0 1 -1" '
        f'diffuse="{fill:.2f} {fill:.2f} {fill:.2f}" specular="0 0 0" castshadow="false"/>'
    )
    return lights


def environment_part(name: str, rng: np.random.Generator) -> tuple[Part, RGB]:
    """The scene around the task: ground, backdrop, table, lights, clutter.

    Returns the part and the headlight (ambient) colour for this demo.
    """
    if name not in PRESETS:
        raise KeyError(
            f"unknown environment {name!r}; choose one of {sorted(PRESETS)} "
            "(touchwild.sim.world.environments.PRESETS)"
        )
    p = PRESETS[name]
    assets = _texture("ground", p.ground_builtin, p.ground_rgb, p.marks, rng, rng.uniform(0.5, 2)) + _texture(
        "surface", p.surface_builtin, p.surface_rgb, p.marks, rng, rng.uniform(2, 8)
    )
    top, bottom = (_jitter(c, rng) for c in p.backdrop_rgb)
    # the sky outdoors; indoors the room beyond the walls that are modelled
    assets.append(
        f'<texture name="sky" type="skybox" builtin="gradient" rgb1="{vec(top)}" '
        f'rgb2="{vec(bottom)}" width="64" height="64"/>'
    )
    backdrop = []
    if not p.outdoor:
        assets += _texture("wall", "gradient", (top, bottom), "none", rng, 1.0)
        backdrop = [
            '<geom name="wall_back" type="box" pos="0 1.6 0.6" size="3 0.02 1.6" '
            'material="wall_mat" contype="0" conaffinity="0"/>',
            f'<geom name="wall_side" type="box" pos="{rng.choice([-2.0, 2.0])} 0 0.6" '
            f'size="0.02 3 1.6" material="wall_mat" contype="0" conaffinity="0"/>',
        ]
    table_half = (rng.uniform(0.5, 0.8), rng.uniform(0.4, 0.6))
    bodies = [
        '<geom name="ground" type="plane" pos="0 0 -0.75" size="6 6 0.1" material="ground_mat" '
        'contype="0" conaffinity="0"/>',
        f'<geom name="table" type="box" pos="0 0.1 -0.02" size="{vec(table_half)} 0.02" '
        'material="surface_mat" friction="0.8 0.01 0.001"/>',
        *backdrop,
        *_lights(p, rng),
        *_clutter(p, rng),
    ]
    ambient = tuple(
        float(v) for v in np.clip(0.25 * p.light_intensity * rng.uniform(0.8, 1.3) * np.ones(3), 0.05, 0.5)
    )
    return Part(assets=assets, bodies=bodies), ambient
