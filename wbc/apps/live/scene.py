"""The live view's 3-D scene (`RobotScene`): built once, then only moved every frame.

A frame assigns positions, orientations, scales, colours and visibility of existing
nodes and never creates one, so that drawing costs the same at every frame. The
robot is drawn in the sagittal plane (x forward, z up); its two physical legs are
told apart by colour and by a small offset in y.
"""

from __future__ import annotations

import math

import numpy as np
import viser

from wbc.apps.live.session import Snapshot
from wbc.sim.biped import BipedParams, segment_angles

__all__ = ["RobotScene"]


def _quat_y(theta: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation by `theta` [rad] about +y."""
    return (math.cos(0.5 * theta), 0.0, math.sin(0.5 * theta), 0.0)


def _planar(angle: float) -> tuple[float, float, float, float]:
    """wxyz turning +x to the planar direction at `angle` from +x towards +z.

    The joints turn about (0, -1, 0), so a planar angle a is a rotation by -a about +y.
    """
    return _quat_y(-angle)


def _xyz(p: np.ndarray, y: float = 0.0) -> tuple[float, float, float]:
    return (float(p[0]), y, float(p[1]))


_Z_TO_X = _quat_y(0.5 * math.pi)  # cylinders' axis is their local z
_LEG_COLORS = ((52, 101, 164), (230, 120, 30))
_GREY, _DARK = (120, 120, 125), (40, 40, 40)
_Y_LEG = (0.06, -0.06)  # legs side by side in y, so the far one stays visible


def _force_color(force: float, f_max: float) -> tuple[int, int, int]:
    """Green (no force) -> yellow -> red (f_max), in 8 steps so colours rarely change."""
    x = round(8 * min(max(force / f_max, 0.0), 1.0)) / 8
    return (int(255 * min(1.0, 2 * x)), int(255 * min(1.0, 2 * (1 - x))), 40)


class RobotScene:
    """The 3-D scene, built once; `update` only moves, scales and recolours its nodes.

    Everything hangs under ``/world``, which the view shifts so that the robot stays in
    the middle (`follow`); the ground grid is re-placed at whole metres under it. Drawn:
    the legs (coloured per physical leg, `Snapshot.leg`), the trunk, the CoM, the
    active SLIP springs from their virtual feet to the CoM (green to red with the
    spring force, up to twice the robot's weight), the push (a shaft of 1 m per kN
    ending at the trunk CoM) and the planned swing-foot path.

    Args:
        server: the viser server whose scene to fill.
        params: the robot drawn (segment lengths [m], trunk CoM ratio, mass [kg]).
        path_points: number of samples of the swing-foot path (`LiveSession.path_points`).
    """

    def __init__(self, server: viser.ViserServer, params: BipedParams, path_points: int) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        self.params = p = params
        self.world = scene.add_frame("/world", show_axes=False)
        self.ground = scene.add_grid(
            "/world/ground",
            width=40.0,
            height=4.0,
            plane="xy",
            cell_size=0.25,
            section_size=1.0,
            plane_color=(225, 228, 220),
            plane_opacity=1.0,
        )
        r = 0.035
        self.segments: dict[tuple[int, str], viser.FrameHandle] = {}
        for leg, (color, y) in enumerate(zip(_LEG_COLORS, _Y_LEG, strict=True)):
            for part, length in (("thigh", p.thigh_length), ("shank", p.shank_length)):
                frame = scene.add_frame(f"/world/leg{leg}/{part}", show_axes=False)
                scene.add_cylinder(
                    f"/world/leg{leg}/{part}/body",
                    radius=r,
                    height=length,
                    color=color,
                    position=(0.5 * length, y, 0.0),
                    wxyz=_Z_TO_X,
                )
                # the distal joint: a knee, or the point foot
                scene.add_icosphere(
                    f"/world/leg{leg}/{part}/end",
                    radius=1.3 * r,
                    color=_DARK,
                    position=(length, y, 0.0),
                )
                self.segments[leg, part] = frame
        lt = p.trunk_length
        self.trunk = scene.add_frame("/world/trunk", show_axes=False)
        scene.add_box(
            "/world/trunk/body",
            color=_GREY,
            dimensions=(lt, 0.16, 0.12),
            position=(0.5 * lt, 0.0, 0.0),
        )
        scene.add_icosphere("/world/trunk/hip", radius=0.05, color=_DARK)
        self.com = scene.add_icosphere(
            "/world/com", radius=0.045, color=(250, 200, 0), position=(0.0, -0.15, 0.0)
        )
        self.springs = [
            scene.add_cylinder(
                f"/world/spring{i}",
                radius=0.012,
                height=1.0,
                color=_force_color(0, 1),
                visible=False,
            )
            for i in range(2)
        ]
        self.push = scene.add_cylinder(
            "/world/push", radius=0.02, height=1.0, color=(200, 30, 30), visible=False
        )
        # the path as one point cloud: one message per frame, where a node per sample
        # cost one each (and the scene's update ~40 % more)
        self.path = scene.add_point_cloud(
            "/world/path",
            points=np.zeros((path_points, 3), dtype=np.float32),
            colors=(150, 60, 170),
            point_size=0.024,
            point_shape="circle",
            precision="float32",
            visible=False,
        )
        self._path_xyz = np.zeros((path_points, 3), dtype=np.float32)
        self._f_max = 2.0 * p.total_mass * p.gravity  # colour scale: twice the weight [N]
        self._visible = True

    def update(self, snap: Snapshot | None, follow: bool) -> None:
        """Move the nodes to `snap` (centred on the CoM if `follow`); hide the robot when
        there is nothing to show (None: no controller could start)."""
        self._show(snap is not None)
        if snap is None:
            return
        p = self.params
        phi = segment_angles(snap.q)
        e = [np.array([math.cos(a), math.sin(a)]) for a in phi]
        foot = snap.stance_foot
        knee = foot + p.shank_length * e[0]
        hip = knee + p.thigh_length * e[1]
        knee2 = hip + p.thigh_length * e[2]
        stance, swing = snap.leg, 1 - snap.leg
        # each leg drawn hip -> knee -> foot: the stance leg's chain runs the other way
        poses = {
            (stance, "thigh"): (hip, phi[1] + math.pi),
            (stance, "shank"): (knee, phi[0] + math.pi),
            (swing, "thigh"): (hip, phi[2]),
            (swing, "shank"): (knee2, phi[3]),
        }
        if follow:
            self.world.position = (-float(snap.com[0]), 0.0, 0.0)
        self.ground.position = (float(round(snap.com[0])), 0.0, 0.0)
        for key, (origin, angle) in poses.items():
            self.segments[key].position = _xyz(origin)
            self.segments[key].wxyz = _planar(angle)
        self.trunk.position = _xyz(hip)
        self.trunk.wxyz = _planar(phi[4])
        self.com.position = _xyz(snap.com, -0.15)
        for i, handle in enumerate(self.springs):
            on = i < len(snap.springs)
            if on:
                f, force = snap.springs[i]
                self._line(handle, f, snap.com, y=-0.15)
                handle.color = _force_color(force, self._f_max)
            handle.visible = on
        self.push.visible = snap.push is not None
        if snap.push is not None:  # an arrow shaft of 1 m per kN ending at the trunk CoM
            trunk_com = hip + p.com_ratio * p.trunk_length * e[4]
            self._line(self.push, trunk_com - snap.push / 1000.0, trunk_com, y=-0.15)
        path = snap.swing_path
        if path is not None:
            xyz = self._path_xyz
            xyz[:, 0], xyz[:, 1], xyz[:, 2] = path[:, 0], _Y_LEG[swing], path[:, 1]
            self.path.points = xyz
        self.path.visible = path is not None

    def _show(self, visible: bool) -> None:
        """Show or hide the robot's nodes (the springs, push and path have their own
        per-frame visibility)."""
        if visible is self._visible:
            return
        self._visible = visible
        for handle in (*self.segments.values(), self.trunk, self.com):
            handle.visible = visible
        if not visible:
            for handle in (*self.springs, self.push, self.path):
                handle.visible = False

    @staticmethod
    def _line(handle: viser.CylinderHandle, a: np.ndarray, b: np.ndarray, y: float) -> None:
        """Place a unit-height cylinder from a to b (planar points)."""
        d = b - a
        length = float(np.hypot(d[0], d[1]))
        handle.position = _xyz(0.5 * (a + b), y)
        handle.wxyz = _quat_y(0.5 * math.pi - math.atan2(d[1], d[0]))
        handle.scale = (1.0, 1.0, max(length, 1e-3))
