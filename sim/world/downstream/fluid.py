"""Fluid Transfer: squeeze a pipette's bulb to draw liquid, carry it, expel it all in beaker 2.

Scene (randomised as the paper's appendix lists): the gripper's start pose around the bulb
(roughly centred); the pipette's place and tilt in the first beaker; both beakers' places, sizes
and water levels; the water's colour and opacity; the bulb's width and stiffness.

Bulb and liquid: the bulb is two halves on a sprung slide joint, so the pads feel its spring (and
the fixed half through the grasp); its compression ``c`` moves air ``A * dc`` (0.8 ml/mm; the
bulb is stiff, 2.5-3.5 N/mm, so its few millimetres of travel are hard to see and easy to feel),
with a meniscus dead band (0.04 ml) that small jitters do not cross. Squeezing pushes liquid out of the
tip (into the beaker below it, else spilled); releasing draws liquid in while the tip is under a
beaker's water, air otherwise; over the 2.5 ml capacity the liquid reaches the bulb.

Stages: Acquire (when the tip leaves beaker 1: 1.0-2.5 ml drawn, nothing spilled), Transfer (the
tip arrives over beaker 2 with the pipette held and nothing spilled on the way), Expel (when the
tip is lifted out of beaker 2: the pipette empty, all of it in beaker 2), Whole Task.

Physics simplified: the pipette stands clipped in beaker 1 (a weld released when the hand holds
it), is locked to the hand while both pads press (``grasp.GraspLock``), and the liquid is the
volume bookkeeping above (levels drawn as transparent cylinders), not a fluid simulation.
"""

from __future__ import annotations

import numpy as np

from touchwild.sim.world.downstream.base import DownstreamTask
from touchwild.sim.world.downstream.grasp import GraspLock, mj
from touchwild.sim.world.downstream.shapes import RIGID, beaker
from touchwild.sim.world.experts import Command, Plan
from touchwild.sim.world.gripper import PAD_CENTER_Z_M, GripperConfig
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import axis_angle, quat_mul, rotate, yaw
from touchwild.sim.world.tasks.base import Scene

ML_PER_M = 800.0  # air moved per metre of bulb compression, ml (a stiff bulb: small travel)
MENISCUS_ML = 0.04
CAPACITY_ML = 2.5
ACQUIRE_ML = (1.0, CAPACITY_ML)
EMPTY_ML = 0.05
KP = GripperConfig().finger_kp_n_per_m


class FluidTask(DownstreamTask):
    name = "fluid_transfer"
    description = "draw liquid with a pipette, carry it to a second beaker without leaking, expel it all"
    stages = ("Acquire", "Transfer", "Expel")
    hidden_variable = "bulb_compression_mm"
    demo_duration_s = 17.0
    max_duration_s = 28.0
    lock = GraspLock("pipette", on_n=0.6, off_n=0.25)
    oracle_values = ("bulb_compression_mm", "volume_ml", "held")

    def build(self, rng: np.random.Generator) -> Scene:
        r1, h1 = rng.uniform(0.03, 0.038), rng.uniform(0.05, 0.062)
        r2, h2 = rng.uniform(0.03, 0.038), rng.uniform(0.05, 0.062)
        b1 = np.array([rng.uniform(-0.12, -0.06), rng.uniform(0.0, 0.08)])
        angle = rng.uniform(-0.6, 0.6)
        b2 = b1 + rng.uniform(0.15, 0.2) * np.array([np.cos(angle), np.sin(angle)])
        level1, level2 = rng.uniform(0.018, 0.032), rng.uniform(0.004, 0.02)
        water = f"{vec(rng.uniform(0.3, 1.0, 3))} {rng.uniform(0.12, 0.45):.2f}"
        bulb_w, bulb_h, k_bulb = rng.uniform(0.036, 0.042), 0.028, rng.uniform(2500, 3500)
        tube_len = h1 + 0.045 - bulb_h / 2 + rng.uniform(0.0, 0.01)
        psi = rng.uniform(-np.pi, np.pi)
        tilt = axis_angle((rng.normal(), rng.normal(), 0.0), rng.uniform(0.0, np.radians(4)))
        tip = np.append(b1 + rng.uniform(-1, 1, 2) * (r1 - 0.012) / np.sqrt(2), 0.007)
        quat = quat_mul(tilt, yaw(psi))
        rubber = vec((*rng.uniform(0.5, 0.9, 1), *rng.uniform(0.1, 0.3, 2), 1.0))
        half = f'size="{bulb_w / 4:.4f} 0.009 {bulb_h / 2:.4f}" rgba="{rubber}" density="300" {RIGID}'
        top = tube_len + bulb_h / 2
        pipette = (
            f'<body name="pipette" pos="{vec(tip)}" quat="{vec(quat)}"><freejoint name="pipette_free"/>'
            f'<geom type="capsule" fromto="0 0 0.004 0 0 {tube_len:.4f}" size="0.004" '
            f'rgba="0.9 0.95 1 0.25" density="400" {RIGID}/>'
            '<geom name="pip_liquid" type="cylinder" pos="0 0 0.001" size="0.0032 0.0005" '
            f'rgba="{water}" contype="0" conaffinity="0" mass="0"/>'
            f'<geom type="box" pos="{-bulb_w / 4:.4f} 0 {top:.4f}" {half}/>'
            '<body name="bulb" pos="0 0 0">'
            '<joint name="bulb_slide" type="slide" axis="1 0 0" range="-0.006 0" '
            f'stiffness="{k_bulb:.1f}" damping="4"/>'
            f'<geom type="box" pos="{bulb_w / 4:.4f} 0 {top:.4f}" {half}/></body></body>'
        )
        bodies = [pipette]
        for name, xy, r, h, level in (("beaker1", b1, r1, h1, level1), ("beaker2", b2, r2, h2, level2)):
            bodies.append(
                f'<body name="{name}" pos="{vec(xy)} 0">{beaker(name, r, h, "0.85 0.9 0.95 0.3")}'
                f'<geom name="{name}_water" type="cylinder" pos="0 0 {0.004 + level / 2:.4f}" '
                f'size="{r - 0.001:.4f} {level / 2:.4f}" '
                f'rgba="{water}" contype="0" conaffinity="0"/></body>'
            )
        bulb_centre = tip + rotate(quat, (0.0, 0.0, top))
        offset = np.array(
            [rng.uniform(-0.002, 0.002), rng.uniform(-0.003, 0.003), rng.uniform(-0.003, 0.003)]
        )
        wrist = bulb_centre - [0.0, 0.0, PAD_CENTER_Z_M] + rotate(yaw(psi), offset)
        start = Command(wrist, yaw(psi), bulb_w + 2 * rng.uniform(0.003, 0.006))
        part = Part(
            bodies=bodies,
            equality=[self.lock.equality(), '<weld name="pipette_stand" body1="pipette" solref="0.004 1"/>'],
        )
        beakers = {
            "beaker1": {"xy": b1, "r": r1, "rim": h1, "level": level1},
            "beaker2": {"xy": b2, "r": r2, "rim": h2, "level": level2},
        }
        return Scene(
            part,
            start,
            "pipette",
            sizes={"bulb_w": bulb_w, "k_bulb": k_bulb, "tube_len": tube_len, "offset_x": offset[0]},
            extras={
                "beakers": beakers,
                "volume_ml": 0.0,
                "meniscus_ml": 0.0,
                "spilled_ml": 0.0,
                "overfilled": False,
                "compression_m": 0.0,
                "received_ml": 0.0,
                "drawn_ml": 0.0,
            },
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        s, beakers = scene.sizes, scene.extras["beakers"]
        d_right = s["bulb_w"] / 2 - s["offset_x"]  # wrist centre to the sliding half's face

        def width_for(c: float) -> float:
            return 2 * (d_right - c * (KP + s["k_bulb"]) / KP)

        c_hold = rng.uniform(0.0008, 0.0012)
        c_full = c_hold + rng.uniform(1.4, 1.9) / ML_PER_M
        c_empty = c_full + rng.uniform(0.0004, 0.0008)
        start, b2 = scene.start.pos_m, beakers["beaker2"]
        tip0 = world.body_pos("pipette")
        lift = beakers["beaker1"]["rim"] - tip0[2] + rng.uniform(0.03, 0.04)
        over = start + np.append(
            b2["xy"] + rng.normal(0, 0.002, 2) - tip0[:2], lift + b2["rim"] - beakers["beaker1"]["rim"]
        )
        inside = over - [0, 0, rng.uniform(0.045, 0.055)]  # the tip 5-25 mm below the rim
        return (
            Plan(scene.start)
            .to(rng.uniform(0.6, 0.9), "grasp", width_m=width_for(0.002))
            .to(rng.uniform(0.8, 1.2), "squeeze", width_m=width_for(c_full))
            .hold(rng.uniform(0.2, 0.4), "squeeze")
            .to(rng.uniform(0.8, 1.2), "release", width_m=width_for(c_hold))
            .hold(rng.uniform(0.3, 0.5), "hold")
            .to(rng.uniform(0.8, 1.1), "lift", pos_m=start + [0, 0, lift])
            .to(rng.uniform(1.3, 1.7), "transport", pos_m=over)
            .to(rng.uniform(0.6, 0.8), "place", pos_m=inside)
            .to(rng.uniform(0.8, 1.2), "squeeze", width_m=width_for(c_empty))
            .hold(rng.uniform(0.3, 0.5), "squeeze")
            .to(rng.uniform(0.7, 0.9), "lift", pos_m=over + [0, 0, 0.01])
            .to(0.5, "release", width_m=width_for(c_hold))
            .hold(0.3, "hold")
        )

    def refine(self, world, scene: Scene, command: Command, phase: str) -> Command:
        """The expert feels the bulb: trim the width until the compression is the planned one.

        The plan's widths assume stiff pads; the pads' own give would leave the bulb short.
        """
        ex, s = scene.extras, scene.sizes
        if not self.lock.engaged(world):
            return command
        if phase not in ("grasp", "squeeze", "release"):  # carrying: hold the trim, do not chase jitter
            return Command(command.pos_m, command.quat_wxyz, command.width_m + ex.get("width_trim_m", 0.0))
        d_right = s["bulb_w"] / 2 - s["offset_x"]
        target = max(d_right - command.width_m / 2, 0.0) * KP / (KP + s["k_bulb"])
        trim = ex.get("width_trim_m", 0.0) + 0.6 * (ex["compression_m"] - target)
        ex["width_trim_m"] = float(np.clip(trim, -0.01, 0.01))
        return Command(command.pos_m, command.quat_wxyz, command.width_m + ex["width_trim_m"])

    def track(self, world, scene: Scene, t_s: float) -> None:
        ex = scene.extras
        was = self.lock.engaged(world)
        held = self.lock.update(world, ex)
        if held and not was:
            eq = mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_EQUALITY, "pipette_stand")
            world.data.eq_active[eq] = 0
            ex["ever_held"] = True
        if ex.get("ever_held") and not held:
            ex["spilled_ml"] += ex["volume_ml"]
            ex["volume_ml"] = 0.0
            self.fail_rest(scene, "dropped")
            return
        self._liquid(world, scene)
        self._stages(world, scene)

    def _liquid(self, world, scene: Scene) -> None:
        ex = scene.extras
        c = max(-world.joint_qpos("bulb_slide"), 0.0)
        moved = ML_PER_M * (c - ex["compression_m"]) * 1e3 * 1e-3  # ml of air pushed (+) or drawn (-)
        ex["compression_m"] = c
        m = ex["meniscus_ml"] + moved
        ex["meniscus_ml"] = float(np.clip(m, -MENISCUS_ML, MENISCUS_ML))
        tip = world.body_pos("pipette")
        if m > MENISCUS_ML and ex["volume_ml"] > 0:
            out = min(m - MENISCUS_ML, ex["volume_ml"])
            ex["volume_ml"] -= out
            below = self._beaker_below(scene, tip)
            if below is None:
                ex["spilled_ml"] += out
            else:
                self._pour(world, scene, below, out)
        elif m < -MENISCUS_ML:
            source = self._submerged(scene, tip)
            if source is not None:
                gain = -MENISCUS_ML - m
                ex["volume_ml"] += gain
                ex["drawn_ml"] += gain
                self._pour(world, scene, source, -gain)
                if ex["volume_ml"] > CAPACITY_ML:
                    ex["overfilled"] = True
        self._draw_liquid(world, scene)

    def _beaker_below(self, scene, tip) -> str | None:
        for name, b in scene.extras["beakers"].items():
            if np.linalg.norm(tip[:2] - b["xy"]) < b["r"] - 0.002:
                return name
        return None

    def _submerged(self, scene, tip) -> str | None:
        name = self._beaker_below(scene, tip)
        return name if name is not None and tip[2] < 0.004 + scene.extras["beakers"][name]["level"] else None

    def _pour(self, world, scene, name: str, ml: float) -> None:
        b = scene.extras["beakers"][name]
        b["level"] = max(b["level"] + ml * 1e-6 / (np.pi * b["r"] ** 2), 0.0005)
        if name == "beaker2":
            scene.extras["received_ml"] += ml
        g = mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_GEOM, f"{name}_water")
        world.model.geom_size[g, 1] = b["level"] / 2
        world.model.geom_pos[g, 2] = 0.004 + b["level"] / 2

    def _draw_liquid(self, world, scene) -> None:
        g = mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_GEOM, "pip_liquid")
        height = max(
            min(scene.extras["volume_ml"], CAPACITY_ML) / CAPACITY_ML * 0.6 * scene.sizes["tube_len"], 1e-4
        )
        world.model.geom_size[g, 1] = height / 2
        world.model.geom_pos[g, 2] = 0.002 + height / 2

    def _stages(self, world, scene: Scene) -> None:
        ex, tip = scene.extras, world.body_pos("pipette")
        b1, b2 = ex["beakers"]["beaker1"], ex["beakers"]["beaker2"]
        if self.decided(scene, "Acquire") is None:
            if tip[2] > b1["rim"] + 0.01:
                ok = (
                    ACQUIRE_ML[0] <= ex["volume_ml"] <= ACQUIRE_ML[1]
                    and not ex["overfilled"]
                    and ex["spilled_ml"] == 0
                )
                self.decide(scene, "Acquire", ok)
                ex["acquired_ml"], ex["spill_at_acquire"] = ex["volume_ml"], ex["spilled_ml"]
            return
        if self.decided(scene, "Transfer") is None:
            if ex["spilled_ml"] > ex["spill_at_acquire"]:
                self.decide(scene, "Transfer", False)
            elif self._beaker_below(scene, tip) == "beaker2" and tip[2] < b2["rim"] + 0.06:
                self.decide(scene, "Transfer", ex["volume_ml"] > 0)
                ex["arrived_ml"], ex["spill_at_arrival"] = ex["volume_ml"], ex["spilled_ml"]
            return
        if "arrived_ml" not in ex:
            ex["arrived_ml"], ex["spill_at_arrival"] = ex["volume_ml"], ex["spilled_ml"]
        if tip[2] < b2["rim"]:
            ex["lowered"] = True
        leaving = self._beaker_below(scene, tip) != "beaker2" or (
            ex.get("lowered") and tip[2] > b2["rim"] + 0.005
        )
        if leaving:
            ok = (
                ex["volume_ml"] <= EMPTY_ML
                and ex["spilled_ml"] == ex["spill_at_arrival"]
                and ex["received_ml"] >= ex["arrived_ml"] - EMPTY_ML
                and ex["arrived_ml"] > 0
            )
            self.decide(scene, "Expel", ok)
            self.fail_rest(scene, "done")

    def oracle_points(self, world, scene: Scene) -> dict[str, np.ndarray]:
        beakers = scene.extras["beakers"]  # each: its water's surface at the centre
        water = {name: np.append(b["xy"], 0.004 + b["level"]) for name, b in beakers.items()}
        return {"tip": world.body_pos("pipette"), **water}

    def oracle_axes(self, world, scene: Scene) -> dict[str, np.ndarray]:
        return {"pipette": rotate(world.body_quat("pipette"), (0.0, 0.0, 1.0))}

    def task_state(self, world, scene: Scene) -> dict[str, float]:
        ex = scene.extras
        return {
            "bulb_compression_mm": 1e3 * ex["compression_m"],
            "volume_ml": ex["volume_ml"],
            "drawn_ml": ex["drawn_ml"],
            "spilled_ml": ex["spilled_ml"],
            "received_ml": ex["received_ml"],
            "held": float(self.lock.engaged(world)),
        }
