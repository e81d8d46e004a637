"""The scene's props shared by both simulators: the ball and the chessboard.

Each prop owns the state of one mocap body of the compiled model; the robot
simulators (:class:`gpdmp.sim.MujocoRobot`, :class:`gpdmp.sim.MujocoArmRobot`) compose
them and keep their public methods (``set_ball``, ``pose_chessboard``, ...) as thin
delegations.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from gpdmp.errors import SimulationError

#: A scripted ball: seconds since the script started -> (3,) position, metres.
BallPath = Callable[[float], Any]


def as_vec(x: object, n: int, what: str, err: type[Exception] = SimulationError) -> np.ndarray:
    """``x`` as a finite (n,) float array, else ``err`` naming ``what``."""
    arr = np.asarray(x, dtype=float)
    if arr.shape != (n,):
        raise err(f"{what} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise err(f"{what} contains NaN or inf")
    return arr


def check_pose(T_base_board: object) -> np.ndarray:
    """A finite (4, 4) rigid pose, else :class:`SimulationError`."""
    T = np.asarray(T_base_board, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise SimulationError(f"chessboard pose must be a finite (4, 4) matrix, got {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise SimulationError("chessboard pose's rotation is not a rotation matrix")
    return T


class Ball:
    """The ball: a mocap body that rests, follows a scripted path or is held by the hand.

    Exactly one of three states holds: *held* (``offset`` in the hand frame: it
    follows the hand site), *scripted* (``path(t)``, ``t`` seconds since the script
    started) or *resting* (at ``rest_m``). :meth:`update` writes the mocap
    position for the current state; the robot calls it before every physics step.

    Parameters
    ----------
    model, data
        The compiled model and its data.
    body, hand_site
        Names of the ball's mocap body and of the hand site.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, body: str, hand_site: str):
        self._data = data
        self.mocap = int(model.body_mocapid[model.body(body).id])
        self.hand_site = model.site(hand_site).id
        self.reset(np.zeros(3))

    def reset(self, start_m: np.ndarray) -> None:
        """Resting at ``start_m``, not held, no script."""
        self.held_offset: np.ndarray | None = None
        self.path: BallPath | None = None
        self.t0_s = 0.0
        self.rest_m = start_m

    @property
    def held(self) -> bool:
        """Whether the hand holds the ball."""
        return self.held_offset is not None

    def position(self) -> np.ndarray:
        """The ball's centre in the base frame, (3,) metres."""
        return self._data.mocap_pos[self.mocap].copy()

    def update(self) -> None:
        """Write the ball's position for its state (held, scripted or resting)."""
        d = self._data
        if self.held_offset is not None:
            R = d.site_xmat[self.hand_site].reshape(3, 3)
            d.mocap_pos[self.mocap] = d.site_xpos[self.hand_site] + R @ self.held_offset
        elif self.path is not None:
            p = as_vec(self.path(float(d.time) - self.t0_s), 3, "ball path output")
            d.mocap_pos[self.mocap] = p
        else:
            d.mocap_pos[self.mocap] = self.rest_m

    def put(self, position_m: object) -> None:
        """Rest at ``position_m`` (3,) metres: ends a script and takes it out of the hand."""
        p = as_vec(position_m, 3, "ball position")
        self.path = None
        self.held_offset = None
        self.rest_m = p

    def follow(self, path: BallPath) -> None:
        """Follow ``path(t)`` from now (checked at t = 0); takes it out of the hand."""
        if not callable(path):
            raise SimulationError("ball path must be a callable t -> (x, y, z)")
        as_vec(path(0.0), 3, "ball path output")
        self.t0_s = float(self._data.time)
        self.path = path
        self.held_offset = None

    def hold(self, offset_m: np.ndarray) -> None:
        """Held by the hand at ``offset_m`` (3,) in the hand frame; ends a script."""
        self.path = None
        self.held_offset = offset_m

    def rest_here(self) -> None:
        """Its resting place becomes where it is now."""
        self.rest_m = self.position()

    def release(self) -> None:
        """Let go of a held ball: it rests where it is."""
        if self.held_offset is not None:
            self.held_offset = None
            self.rest_m = self.position()
            self.path = None

    def try_grasp(self, radius_m: float) -> None:
        """Hold the ball where it is relative to the hand if it is within ``radius_m``."""
        d = self._data
        hand = d.site_xpos[self.hand_site]
        ball = d.mocap_pos[self.mocap]
        if np.linalg.norm(ball - hand) <= radius_m:
            R = d.site_xmat[self.hand_site].reshape(3, 3)
            self.held_offset = R.T @ (ball - hand)
            self.path = None


class ChessboardProp:
    """The calibration chessboard: a mocap body drawn only while it is posed.

    Parameters
    ----------
    model, data
        The compiled model and its data.
    option
        The renderers' scene option (its geom group ``group`` shows the board).
    body
        Name of the board's mocap body (its compiled position is the parking place).
    spec
        The board's geometry (:class:`gpdmp.sim.ChessboardSpec`).
    group
        The board's geom group.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        option: mujoco.MjvOption,
        body: str,
        spec: Any,
        group: int,
    ) -> None:
        self._model, self._data, self._option = model, data, option
        self.mocap = int(model.body_mocapid[model.body(body).id])
        self.parked_m = model.body_pos[model.body(body).id].copy()
        self.spec = spec
        self.group = group

    @property
    def visible(self) -> bool:
        """Whether the board is posed and drawn."""
        return bool(self._option.geomgroup[self.group])

    def pose(self, T_base_board: object) -> None:
        """Show the board at pose ``T_base_board`` (4, 4) (base <- board)."""
        T = check_pose(T_base_board)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
        self._data.mocap_pos[self.mocap] = T[:3, 3]
        self._data.mocap_quat[self.mocap] = q
        self._option.geomgroup[self.group] = 1
        mujoco.mj_kinematics(self._model, self._data)

    def hide(self) -> None:
        """Park the board below the floor and stop drawing it."""
        self._data.mocap_pos[self.mocap] = self.parked_m
        self._data.mocap_quat[self.mocap] = (1.0, 0.0, 0.0, 0.0)
        self._option.geomgroup[self.group] = 0
        mujoco.mj_kinematics(self._model, self._data)

    def corners(self) -> np.ndarray:
        """The board's inner corners in the base frame, (nx * ny, 3) metres, x index fastest."""
        pts = self.spec.corners_in_board()
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self._data.mocap_quat[self.mocap])
        return pts @ mat.reshape(3, 3).T + self._data.mocap_pos[self.mocap]
