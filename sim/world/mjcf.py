"""MJCF fragments and their composition into one model document (plain strings, no mujoco).

A world is assembled from parts (gripper, environment, task), each contributing assets,
world bodies, equality constraints, actuators and contact exclusions. Keeping the parts as
text keeps them easy to read, diff and extend (a test adds an indenter part, issue 6 adds
its own task parts).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Part:
    """One contribution to the model; every field is MJCF text for one section."""

    assets: list[str] = field(default_factory=list)
    bodies: list[str] = field(default_factory=list)
    equality: list[str] = field(default_factory=list)
    actuators: list[str] = field(default_factory=list)
    contact: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class PhysicsConfig:
    """Solver settings: 2 ms steps keep grasps stable and a 10 s demo far under real time."""

    timestep_s: float = 0.002
    impratio: float = 10.0
    offscreen_width_px: int = 640
    offscreen_height_px: int = 480


def vec(values) -> str:
    """Format a vector for an MJCF attribute."""
    return " ".join(f"{float(v):.6g}" for v in np.ravel(values))


def compose(
    parts: list[Part],
    physics: PhysicsConfig = PhysicsConfig(),
    headlight_rgb: tuple[float, float, float] = (0.3, 0.3, 0.3),
) -> str:
    """Join parts into a complete MJCF document (shadows off, elliptic friction cones)."""

    def section(tag: str, items: list[str]) -> str:
        return f"<{tag}>\n" + "\n".join(items) + f"\n</{tag}>" if items else ""

    joined = {
        name: [text for part in parts for text in getattr(part, name)]
        for name in ("assets", "bodies", "equality", "actuators", "contact")
    }
    return f"""<mujoco model="touchwild">
<compiler angle="radian" autolimits="true"/>
<option timestep="{physics.timestep_s}" integrator="implicitfast" cone="elliptic"
        impratio="{physics.impratio}"/>
<visual>
  <quality shadowsize="0"/>
  <global offwidth="{physics.offscreen_width_px}" offheight="{physics.offscreen_height_px}"/>
  <headlight ambient="{vec(headlight_rgb)}" diffuse="{vec(headlight_rgb)}" specular="0 0 0"/>
</visual>
{section("asset", joined["assets"])}
<worldbody>
{chr(10).join(joined["bodies"])}
</worldbody>
{section("equality", joined["equality"])}
{section("actuator", joined["actuators"])}
{section("contact", joined["contact"])}
</mujoco>
"""
