"""Whiteboard Erasing: turn the foam eraser horizontal, erase the "T", turn it back, erase "ac".

Scene (randomised as the paper's appendix lists): the gripper's start pose; the board's height,
place and heading; where the eraser sits in the grasp; the eraser's size and foam stiffness; the
letters' place and ink colour. Ink goes only where the eraser's foam face covers it while it
presses the board with at least ``ERASE_N``; more than ``SAFETY_N`` is a safety stop that ends
the episode (every undecided stage fails). Stages: First Erase (the "T" gone by the end of the
first wipe), Second Erase (the "ac" gone by the end of the second), Whole Task.

What the pads feel: the eraser is a core, two side plates the pads squeeze (their faces a grid of
small spheres, a soft skin), and a stiff foam foot on a sprung slide (10-12 kN/m: about 1 mm under the
working force); the compressed foot bulges the plates outward into the pads by ``BULGE`` times its
compression (a one-way stop on the plates' joints), so pressing harder on the board presses the
pads harder (about +0.3 N per pad per N on the board, the fingers giving ~0.3 mm per N).
Physics simplified: the eraser is locked in the hand (``grasp.GraspLock``); the ink is a grid of
visual cells cleared by the rule above, not a wear model.
"""

from __future__ import annotations

import cv2
import numpy as np

from touchwild.sim.world.downstream.base import DownstreamTask
from touchwild.sim.world.downstream.grasp import GraspLock, fixture_force, geom_ids, mj
from touchwild.sim.world.downstream.shapes import HIDDEN, RIGID, colour
from touchwild.sim.world.experts import Command, Plan
from touchwild.sim.world.mjcf import Part, vec
from touchwild.sim.world.poses import rotate, yaw
from touchwild.sim.world.tasks.base import Scene, squeeze_width

ERASE_N = 5.0
SAFETY_N = 25.0
BULGE = 3.0  # plate travel per unit of foot compression
CELL_M = 0.003
CONTACT_ON_N, CONTACT_OFF_N, CONTACT_GAP_S = 1.0, 0.2, 0.3
LETTERS = (("T", (0.04, 0.05)), ("ac", (0.075, 0.032)))  # text, (width x, height y) on the board


def letter_cells(text: str, size_m: tuple[float, float]) -> np.ndarray:
    """(K, 2) board-frame offsets (x, y) of the inked cells of ``text`` in a box of ``size_m``."""
    cols, rows = int(size_m[0] / CELL_M), int(size_m[1] / CELL_M)
    scale = 12
    canvas = np.zeros((rows * scale, cols * scale), np.uint8)
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)
    font = min(cols * scale / tw, rows * scale / (th + base)) * 0.9
    cv2.putText(
        canvas,
        text,
        (int(0.05 * cols * scale), int(rows * scale * 0.85)),
        cv2.FONT_HERSHEY_SIMPLEX,
        font,
        255,
        max(int(font * 2.5), 2),
    )
    grid = cv2.resize(canvas, (cols, rows), interpolation=cv2.INTER_AREA) > 60  # (rows, cols)
    r, c = np.nonzero(grid)
    return np.stack([(c + 0.5) * CELL_M - size_m[0] / 2, size_m[1] / 2 - (r + 0.5) * CELL_M], axis=1)


class WhiteboardTask(DownstreamTask):
    name = "whiteboard_erasing"
    description = (
        "erase a vertical then a horizontal marker stroke with a foam eraser, without pressing too hard"
    )
    stages = ("First Erase", "Second Erase")
    hidden_variable = "board_force_n"
    probe_min = 0.5  # bench probe: frames pressing the board
    demo_duration_s = 16.0
    max_duration_s = 26.0
    lock = GraspLock("eraser", on_n=1.0, off_n=0.4)
    oracle_values = ("board_force_n", "held", "ink_left_0", "ink_left_1")

    def build(self, rng: np.random.Generator) -> Scene:
        board_z, board_yaw = rng.uniform(0.02, 0.06), rng.uniform(-0.25, 0.25)
        board_xy = np.array([rng.uniform(-0.04, 0.04), rng.uniform(0.06, 0.12)])
        ink = colour(rng, 0.0, 0.35)
        bq = yaw(board_yaw)
        cells, strokes = [], []
        for k, (text, size) in enumerate(LETTERS):
            centre = (
                np.array([-0.07 + rng.uniform(-0.01, 0.01), 0.03 + rng.uniform(-0.01, 0.01)])
                if k == 0
                else np.array([0.055 + rng.uniform(-0.01, 0.01), -0.045 + rng.uniform(-0.01, 0.01)])
            )
            offsets = letter_cells(text, size) + centre
            strokes.append({"centre": centre, "size": size, "n": len(offsets)})
            cells += [
                f'<geom name="ink{k}_{i}" type="box" pos="{x:.4f} {y:.4f} {board_z + 0.0002:.4f}" '
                f'size="{CELL_M / 2:.4f} {CELL_M / 2:.4f} 0.0002" rgba="{ink}" contype="0" conaffinity="0"/>'
                for i, (x, y) in enumerate(offsets)
            ]
        board = (
            f'<body name="board" pos="{vec(board_xy)} 0" quat="{vec(bq)}">'
            f'<geom name="board" type="box" pos="0 0 {board_z / 2:.4f}" '
            f'size="0.17 0.12 {board_z / 2:.4f}" '
            f'rgba="0.97 0.97 0.97 1" friction="0.3 0.01 0.001" contype="3" conaffinity="3" {RIGID}/>'
            f"{''.join(cells)}</body>"
        )
        eraser, width, geometry = self._eraser(rng)
        psi = board_yaw + rng.uniform(-0.15, 0.15)
        wrist = np.append(board_xy + rotate(bq, (-0.07, -0.08, 0))[:2], board_z + rng.uniform(0.2, 0.24))
        origin = wrist + rotate(yaw(psi), geometry["in_hand"])
        body = eraser.replace('pos="0 0 0"', f'pos="{vec(origin)}" quat="{vec(yaw(psi))}"', 1)
        part = Part(
            bodies=[board, body],
            equality=[self.lock.equality(), '<weld name="eraser_stand" body1="eraser" solref="0.004 1"/>'],
        )
        start = Command(wrist, yaw(psi), squeeze_width(width, rng.uniform(5.9, 6.1)))
        return Scene(
            part,
            start,
            "eraser",
            start_width_m=width,
            sizes={"board_z": board_z, "board_yaw": board_yaw, **geometry},
            extras={
                "board_xy": board_xy,
                "strokes": strokes,
                "erased": [set(), set()],
                "contacts": 0,
                "touching": False,
                "max_force_n": 0.0,
            },
        )

    def _eraser(self, rng):
        core_hx, hy, hz = rng.uniform(0.01, 0.013), rng.uniform(0.03, 0.035), 0.025
        plate = 0.0015
        k_foam = rng.uniform(10000, 12000)
        foot_hz = 0.008
        tint = colour(rng, 0.2, 0.9)
        body = (
            f'<body name="eraser" pos="0 0 0"><freejoint name="eraser_free"/>'
            f'<geom type="box" size="{core_hx:.4f} {hy:.4f} {hz:.4f}" rgba="{tint}" density="300" '
            'contype="0" conaffinity="0"/>'
        )
        bumps = [
            (y, z) for y in np.arange(-0.015, 0.0151, 0.005) for z in np.linspace(-0.9 * hz, 0.9 * hz, 5)
        ]
        for side, sign, axis in (("l", -1, "-1 0 0"), ("r", 1, "1 0 0")):
            # the plate's skin: a grid of small spheres spreads the grip over many contacts, as a
            # soft face does (one box face would touch a pad in four saturating corner points)
            skin = "".join(
                f'<geom type="sphere" size="0.0015" pos="{sign * (plate - 0.0015):.4f} {y:.4f} {z:.4f}" '
                f"{HIDDEN} {RIGID}/>"
                for y, z in bumps
            )
            body += (
                f'<body name="plate_{side}" pos="{sign * (core_hx + plate):.4f} 0 0">'
                f'<joint name="plate_{side}_slide" type="slide" axis="{axis}" range="0 0.01" damping="2" '
                'armature="0.05" solreflimit="0.004 1"/>'
                f'<geom type="box" size="{plate:.4f} {hy:.4f} {hz:.4f}" rgba="{tint}" density="300" '
                f'contype="0" conaffinity="0"/>{skin}</body>'
            )
        body += (
            f'<body name="foam" pos="0 0 {-hz - foot_hz:.4f}">'
            '<joint name="foam_slide" type="slide" axis="0 0 1" range="0 0.004" '
            f'stiffness="{k_foam:.0f}" damping="20" armature="0.2" solreflimit="0.004 1"/>'
            f'<geom name="foam" type="box" size="{core_hx + 2 * plate:.4f} {hy:.4f} {foot_hz:.4f}" '
            'rgba="0.2 0.25 0.6 1" '
            'density="60" contype="2" conaffinity="2" friction="0.4 0.01 0.001" solref="0.01 1"/>'
            "</body></body>"
        )
        width = 2 * (core_hx + 2 * plate)
        top_z = -0.068 + rng.uniform(-0.002, 0.002)  # core top, wrist frame
        in_hand = np.array([0.0, rng.uniform(-0.003, 0.003), top_z - hz])
        return (
            body,
            width,
            {
                "in_hand": in_hand,
                "k_foam": k_foam,
                "foot_below_wrist": -(top_z - 2 * hz - 2 * foot_hz),
                "foot_hx": core_hx + 2 * plate,
                "foot_hy": hy,
            },
        )

    def expert(self, world, scene: Scene, rng: np.random.Generator) -> Plan:
        s, ex = scene.sizes, scene.extras
        bq, centre = yaw(s["board_yaw"]), np.append(ex["board_xy"], 0.0)
        touch_z = s["board_z"] + s["foot_below_wrist"]
        scene.extras["force_target_n"] = rng.uniform(6.0, 18.0)
        plan = Plan(scene.start).hold(rng.uniform(0.2, 0.4), "hold")
        for k, stroke in enumerate(ex["strokes"]):
            turn = s["board_yaw"] + (np.pi / 2 if k == 0 else 0.0) + rng.uniform(-0.05, 0.05)
            along = (
                np.array([0.0, 1.0, 0.0]) if k == 0 else np.array([1.0, 0.0, 0.0])
            )  # sweep direction, board frame
            reach = stroke["size"][1 if k == 0 else 0] / 2 + s["foot_hx"] + rng.uniform(0.004, 0.008)
            across = rng.uniform(-0.003, 0.003) * np.cross(along, [0, 0, 1])
            a = centre + rotate(bq, np.append(stroke["centre"], 0.0) - along * reach + across)
            b = centre + rotate(bq, np.append(stroke["centre"], 0.0) + along * reach + across)
            offset = rotate(yaw(turn), (0.0, -s["in_hand"][1], 0.0))  # centre the foot on the stroke
            a, b = a + offset, b + offset
            plan.to(rng.uniform(0.8, 1.1), "turn", pos_m=[*a[:2], touch_z + 0.04], quat_wxyz=yaw(turn))
            plan.to(rng.uniform(0.6, 0.8), "press", pos_m=[*a[:2], touch_z - 0.001])
            plan.hold(rng.uniform(0.3, 0.4), "press")
            plan.to(rng.uniform(1.6, 2.2), "wipe", pos_m=[*b[:2], touch_z - 0.001])
            plan.to(rng.uniform(0.5, 0.7), "lift", pos_m=[*b[:2], touch_z + 0.05])
        return plan

    def refine(self, world, scene: Scene, command: Command, phase: str) -> Command:
        """Hold the planned board force by feel: lower the wrist while it presses too lightly."""
        ex = scene.extras
        if phase not in ("press", "wipe"):
            ex["press_trim_m"] = 0.0
            return command
        force = fixture_force(world, "foam", geom_ids(world, ["board"]))
        if force < 0.5:  # not touching yet: follow the plan down
            return Command(
                command.pos_m - [0.0, 0.0, ex.get("press_trim_m", 0.0)], command.quat_wxyz, command.width_m
            )
        trim = ex.get("press_trim_m", 0.0) + 0.05 * (ex["force_target_n"] - force) / 3000.0
        ex["press_trim_m"] = float(np.clip(trim, 0.0, 0.02))
        return Command(command.pos_m - [0.0, 0.0, ex["press_trim_m"]], command.quat_wxyz, command.width_m)

    def track(self, world, scene: Scene, t_s: float) -> None:
        ex = scene.extras
        if self.lock.update(world, ex) and not ex.get("ever_held"):
            ex["ever_held"] = True
            world.data.eq_active[mj().mj_name2id(world.model, mj().mjtObj.mjOBJ_EQUALITY, "eraser_stand")] = 0
        force = fixture_force(world, "foam", geom_ids(world, ["board"]))
        ex["force_n"], ex["max_force_n"] = force, max(ex["max_force_n"], force)
        self._bulge(world, scene)
        if force > SAFETY_N:
            self.fail_rest(scene, "safety_stop")
            return
        if force >= ERASE_N:
            self._erase(world, scene)
        self._episodes(scene, force, t_s)
        for k, stage in enumerate(self.stages):
            if len(ex["erased"][k]) == ex["strokes"][k]["n"]:
                self.decide(scene, stage, True)
            elif ex.get("ended_contacts", 0) > k:
                self.decide(scene, stage, False)
        if all(self.decided(scene, s) is not None for s in self.stages):
            self.end(scene, "done")

    def _bulge(self, world, scene: Scene) -> None:
        """The compressed foot bulges the side plates outward by ``BULGE`` times its compression
        (their inner stop moves out: one-way, so the grip never loads the foot)."""
        model = world.model
        out = BULGE * max(world.joint_qpos("foam_slide"), 0.0)
        for side in ("l", "r"):
            model.jnt_range[mj().mj_name2id(model, mj().mjtObj.mjOBJ_JOINT, f"plate_{side}_slide"), 0] = out

    def _episodes(self, scene: Scene, force: float, t_s: float) -> None:
        ex = scene.extras
        if not ex["touching"] and force > CONTACT_ON_N:
            ex["touching"], ex["quiet_since"] = True, None
        elif ex["touching"]:
            if force >= CONTACT_OFF_N:
                ex["quiet_since"] = None
            elif ex["quiet_since"] is None:
                ex["quiet_since"] = t_s
            elif t_s - ex["quiet_since"] >= CONTACT_GAP_S:
                ex["touching"] = False
                ex["ended_contacts"] = ex.get("ended_contacts", 0) + 1

    def _erase(self, world, scene: Scene) -> None:
        model, data = world.model, world.data
        foam = mj().mj_name2id(model, mj().mjtObj.mjOBJ_GEOM, "foam")
        rot, centre = data.geom_xmat[foam].reshape(3, 3), data.geom_xpos[foam]
        half = model.geom_size[foam, :2]
        for k, stroke in enumerate(scene.extras["strokes"]):
            for i in range(stroke["n"]):
                if i in scene.extras["erased"][k]:
                    continue
                g = mj().mj_name2id(model, mj().mjtObj.mjOBJ_GEOM, f"ink{k}_{i}")
                local = rot.T @ (data.geom_xpos[g] - centre)
                if abs(local[0]) <= half[0] and abs(local[1]) <= half[1]:
                    scene.extras["erased"][k].add(i)
                    model.geom_rgba[g, 3] = 0.0

    def oracle_points(self, world, scene: Scene) -> dict[str, np.ndarray]:
        ex, board_q = scene.extras, yaw(scene.sizes["board_yaw"])
        board = np.append(ex["board_xy"], 0.0)
        strokes = {
            f"stroke_{k}": board + rotate(board_q, (*stroke["centre"], scene.sizes["board_z"]))
            for k, stroke in enumerate(ex["strokes"])
        }
        return {"eraser": world.body_pos("eraser"), **strokes}

    def oracle_axes(self, world, scene: Scene) -> dict[str, np.ndarray]:
        return {"board": rotate(yaw(scene.sizes["board_yaw"]), (1.0, 0.0, 0.0))}

    def task_state(self, world, scene: Scene) -> dict[str, float]:
        ex = scene.extras
        return {
            "board_force_n": fixture_force(world, "foam", geom_ids(world, ["board"])),
            "held": float(self.lock.engaged(world)),
            "max_force_n": float(ex["max_force_n"]),
            "ink_left_0": float(ex["strokes"][0]["n"] - len(ex["erased"][0])),
            "ink_left_1": float(ex["strokes"][1]["n"] - len(ex["erased"][1])),
            "foam_compression_mm": 1e3 * world.joint_qpos("foam_slide"),
        }
