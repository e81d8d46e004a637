"""Chessboard calibration of the stereo cameras with OpenCV.

Corner detection settings are PINNED (results depend on them; see
``../shared/data/opencv-stereo/PROVENANCE.md``):

* ``cv2.findChessboardCorners`` with ``CALIB_CB_ADAPTIVE_THRESH | CALIB_CB_NORMALIZE_IMAGE``;
* ``cv2.cornerSubPix`` with ``winSize=(11, 11)`` ("window 11x11" in OpenCV's
  samples and PROVENANCE.md; OpenCV's winSize is a half-size, so the search
  area is 23 x 23 pixels), no dead zone, stopping after 30 iterations or when a
  corner moves less than 1e-3 px;
* ``cv2.calibrateCamera`` with OpenCV's default 5-coefficient model (flags 0),
  then ``cv2.stereoCalibrate`` with ``CALIB_FIX_INTRINSIC``.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gpdmp._io import atomic_write_text, load_json
from gpdmp.errors import VisionError
from gpdmp.perception.camera import CameraIntrinsics, _finite, _whole
from gpdmp.perception.image_files import (  # noqa: F401  (their old home)
    MAX_IMAGE_FILE_BYTES,
    MAX_IMAGE_PIXELS,
    MAX_IMAGE_SIDE_PX,
    check_image_file,
    expand_glob,
    image_size_from_header,
    read_image,
)

#: Largest number of inner corners per side of a chessboard.
MAX_BOARD_CORNERS: int = 1000
#: ``cornerSubPix`` window (passed as ``winSize``), pinned.
SUBPIX_WINDOW: tuple[int, int] = (11, 11)
#: ``cornerSubPix`` stop: at most this many iterations ...
SUBPIX_ITERATIONS: int = 30
#: ... or when a corner moves less than this, pixels.
SUBPIX_EPS: float = 1e-3
#: ``findChessboardCorners`` flags, pinned.
FIND_FLAGS: int = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE

#: Shortest distance between the two camera centres of a stereo calibration, metres.
MIN_BASELINE_M: float = 1e-4
#: Longest distance between the two camera centres of a stereo calibration, metres.
MAX_BASELINE_M: float = 100.0
#: Largest side of a chessboard square, metres.
MAX_SQUARE_M: float = 10.0
#: Largest number of views or image pairs a calibration may declare.
MAX_VIEWS: int = 1_000_000
#: Largest ``cornerSubPix`` window half-size, pixels.
MAX_SUBPIX_WINDOW: int = 1000
#: Tolerance of the rotation check: ``max |R R^T - I|`` and ``|det R - 1|``.
ROTATION_TOLERANCE: float = 1e-6
#: Largest calibration JSON file read by :meth:`StereoCalibration.load`, bytes.
MAX_CALIBRATION_FILE_BYTES: int = 16 * 2**20

_FORMAT = "gpdmp-stereo-calibration"
_FORMAT_VERSION = 1


@contextlib.contextmanager
def _field(name: str) -> Iterator[None]:
    """Prefix a VisionError (or a plain conversion error) raised inside with the field's name."""
    try:
        yield
    except VisionError as exc:
        raise VisionError(f"{name}: {exc}") from None
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise VisionError(f"{name}: {type(exc).__name__}: {exc}") from None


def _rms(value: Any, what: str) -> float:
    v = _finite(value, what)
    if v < 0:
        raise VisionError(f"{what} must be >= 0 pixels, got {v}")
    return v


def _rotation(value: Any, what: str = "rotation") -> np.ndarray:
    """A proper 3 x 3 rotation (finite, orthonormal, det +1), as a float array."""
    try:
        rot = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise VisionError(f"{what} must be a 3 x 3 matrix of numbers, got {value!r:.80}") from None
    if rot.shape != (3, 3):
        raise VisionError(f"{what} must be a 3 x 3 matrix, got shape {rot.shape}")
    if not np.all(np.isfinite(rot)):
        raise VisionError(f"{what} contains NaN or inf")
    err = float(np.abs(rot @ rot.T - np.eye(3)).max())
    det = float(np.linalg.det(rot))
    if err > ROTATION_TOLERANCE or abs(det - 1.0) > ROTATION_TOLERANCE:
        raise VisionError(
            f"{what} is not a rotation matrix (|R R^T - I| up to {err:.3g}, det {det:.6g}; "
            "expected an orthonormal matrix with det +1)"
        )
    return rot


def _translation(value: Any, what: str = "translation_m") -> np.ndarray:
    """A finite 3-vector, metres, of length MIN_BASELINE_M .. MAX_BASELINE_M."""
    try:
        t = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise VisionError(f"{what} must be 3 numbers (metres), got {value!r:.80}") from None
    if t.shape not in ((3,), (3, 1), (1, 3)):
        raise VisionError(f"{what} must be 3 numbers (metres), got shape {t.shape}")
    t = t.reshape(3)
    if not np.all(np.isfinite(t)):
        raise VisionError(f"{what} contains NaN or inf")
    baseline = float(np.linalg.norm(t))
    if not MIN_BASELINE_M <= baseline <= MAX_BASELINE_M:
        raise VisionError(
            f"{what}: the baseline (distance between the cameras) is {baseline:.6g} m, "
            f"outside {MIN_BASELINE_M:g} to {MAX_BASELINE_M:g} m"
        )
    return t


@dataclass(frozen=True)
class Chessboard:
    """A calibration chessboard: its inner-corner grid and square size.

    Parameters
    ----------
    columns, rows
        Inner corners per row and per column (OpenCV's ``patternSize``), e.g. 9 x 6.
    square_m
        Side of one square, metres.
    """

    columns: int = 9
    rows: int = 6
    square_m: float = 0.025

    def __post_init__(self) -> None:
        for name in ("columns", "rows"):
            v = _whole(getattr(self, name), f"chessboard {name}", 2, MAX_BOARD_CORNERS)
            object.__setattr__(self, name, v)
        s = _finite(self.square_m, "square_m")
        if not 0 < s <= MAX_SQUARE_M:
            raise VisionError(
                f"square_m must be a positive length in metres (at most {MAX_SQUARE_M:g}), "
                f"got {self.square_m!r}"
            )
        object.__setattr__(self, "square_m", s)

    @classmethod
    def from_dict(cls, data: Any) -> Chessboard:
        """Inverse of :meth:`to_dict`; :class:`VisionError` naming the bad field."""
        if not isinstance(data, Mapping):
            raise VisionError(f"a chessboard must be a JSON object, got {type(data).__name__}")
        unknown = sorted(str(k) for k in set(data) - {"columns", "rows", "square_m"})
        if unknown:
            raise VisionError(f"unknown chessboard field(s) {', '.join(unknown)}")
        missing = [k for k in ("columns", "rows", "square_m") if k not in data]
        if missing:
            raise VisionError(f"the chessboard lacks the field(s) {', '.join(missing)}")
        return cls(data["columns"], data["rows"], data["square_m"])

    @classmethod
    def parse(cls, text: str, square_m: float) -> Chessboard:
        """From ``"9x6"`` (inner corners, columns x rows) and the square size in metres."""
        parts = str(text).lower().replace(" ", "").split("x")
        if len(parts) != 2 or not all(p.isdigit() and len(p) <= 6 for p in parts):
            raise VisionError(f"board must look like 9x6 (inner corners), got {text!r}")
        return cls(int(parts[0]), int(parts[1]), square_m)

    @property
    def pattern_size(self) -> tuple[int, int]:
        """``(columns, rows)`` as OpenCV wants it."""
        return (self.columns, self.rows)

    @property
    def n_corners(self) -> int:
        """Number of inner corners."""
        return self.columns * self.rows

    def object_points(self) -> np.ndarray:
        """Corner positions on the board (z = 0), metres, (n_corners, 3), OpenCV's order."""
        grid = np.mgrid[0 : self.columns, 0 : self.rows].T.reshape(-1, 2)
        pts = np.zeros((self.n_corners, 3), np.float32)
        pts[:, :2] = grid * self.square_m
        return pts

    def to_dict(self) -> dict[str, Any]:
        return {"columns": self.columns, "rows": self.rows, "square_m": self.square_m}


def _gray(image: Any, what: str) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.size == 0:
        raise VisionError(f"{what} is empty or not an image array")
    if image.dtype != np.uint8:
        raise VisionError(f"{what} must be 8-bit (uint8), got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    raise VisionError(f"{what} must be (H, W) grey or (H, W, 3) RGB, got shape {image.shape}")


def find_chessboard(
    image: np.ndarray, board: Chessboard, subpix_window: tuple[int, int] = SUBPIX_WINDOW
) -> np.ndarray | None:
    """Inner corners of the chessboard in an image, refined to sub-pixel accuracy.

    Uses the pinned settings of this module (:data:`FIND_FLAGS`,
    :data:`SUBPIX_WINDOW`, :data:`SUBPIX_ITERATIONS`, :data:`SUBPIX_EPS`).

    Parameters
    ----------
    image
        (H, W) grey or (H, W, 3) RGB, uint8.
    board
        The chessboard.
    subpix_window
        ``cornerSubPix``'s ``winSize`` (a half-size). The pinned default (11, 11)
        suits 640 x 480 images with large squares like OpenCV's samples; it
        must stay below about half the squares' size in pixels (use (4, 4) for
        the simulator's 320 x 240 eyes).

    Returns
    -------
    numpy.ndarray or None
        Corners (n_corners, 2) in pixels, OpenCV's order; ``None`` if the board
        was not found.
    """
    gray = _gray(image, "image")
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, None, FIND_FLAGS)
    if not found or corners is None:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, SUBPIX_ITERATIONS, SUBPIX_EPS)
    win = (int(subpix_window[0]), int(subpix_window[1]))
    corners = cv2.cornerSubPix(gray, corners, win, (-1, -1), criteria)
    return corners.reshape(-1, 2).astype(np.float64)


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """Result of calibrating one camera.

    Attributes
    ----------
    intrinsics
        The estimated intrinsics.
    rms_px
        RMS reprojection error over all corners of all views, pixels.
    n_views
        Number of views used.
    per_view_rms_px
        RMS reprojection error of each view, pixels.
    """

    intrinsics: CameraIntrinsics
    rms_px: float
    n_views: int
    per_view_rms_px: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.intrinsics, CameraIntrinsics):
            raise VisionError(
                f"intrinsics must be CameraIntrinsics, got {type(self.intrinsics).__name__}"
            )
        object.__setattr__(self, "rms_px", _rms(self.rms_px, "rms_px"))
        object.__setattr__(self, "n_views", _whole(self.n_views, "n_views", 1, MAX_VIEWS))
        per = self.per_view_rms_px
        if isinstance(per, (str, bytes, Mapping)) or not isinstance(per, (Sequence, np.ndarray)):
            raise VisionError(f"per_view_rms_px must be a list of numbers, got {per!r:.80}")
        if len(per) not in (0, self.n_views):
            raise VisionError(f"per_view_rms_px has {len(per)} values for n_views = {self.n_views}")
        values = tuple(_rms(v, f"per_view_rms_px[{i}]") for i, v in enumerate(per))
        object.__setattr__(self, "per_view_rms_px", values)

    def to_dict(self) -> dict[str, Any]:
        return {
            "intrinsics": self.intrinsics.to_dict(),
            "rms_px": self.rms_px,
            "n_views": self.n_views,
            "per_view_rms_px": list(self.per_view_rms_px),
        }

    @classmethod
    def from_dict(cls, data: Any) -> CameraCalibration:
        """Inverse of :meth:`to_dict`; :class:`VisionError` naming the bad field."""
        if not isinstance(data, Mapping):
            raise VisionError(
                f"a camera calibration must be a JSON object, got {type(data).__name__}"
            )
        missing = [k for k in ("intrinsics", "rms_px", "n_views") if k not in data]
        if missing:
            raise VisionError(f"the camera calibration lacks the field(s) {', '.join(missing)}")
        with _field("intrinsics"):
            intr = CameraIntrinsics.from_dict(data["intrinsics"])
        return cls(intr, data["rms_px"], data["n_views"], data.get("per_view_rms_px", ()))


def _check_views(corner_sets: Sequence[np.ndarray], board: Chessboard, what: str) -> None:
    if len(corner_sets) < 3:
        raise VisionError(
            f"{what}: calibration needs at least 3 views with the board, got {len(corner_sets)}"
        )
    for c in corner_sets:
        if np.asarray(c).shape != (board.n_corners, 2):
            raise VisionError(
                f"{what}: corner set of shape {np.asarray(c).shape}, expected ({board.n_corners}, 2)"
            )


def calibrate_camera_from_corners(
    corner_sets: Sequence[np.ndarray],
    board: Chessboard,
    image_size: tuple[int, int],
    flags: int = 0,
) -> CameraCalibration:
    """Intrinsics from detected corners (``cv2.calibrateCamera``; eqs. 17-18 plus distortion).

    Parameters
    ----------
    corner_sets
        One (n_corners, 2) array per view (from :func:`find_chessboard`).
    board
        The chessboard.
    image_size
        ``(width, height)`` in pixels.
    flags
        ``cv2.calibrateCamera`` flags (default 0: the 5-coefficient model with
        everything free).
    """
    _check_views(corner_sets, board, "camera")
    obj = board.object_points()
    img = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c in corner_sets]
    rms, mtx, dist, rvecs, tvecs = cv2.calibrateCamera(
        [obj] * len(img), img, tuple(int(v) for v in image_size), None, None, flags=flags
    )
    per_view = []
    for im, rv, tv in zip(img, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(obj, rv, tv, mtx, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((proj - im) ** 2, axis=-1)))))
    intr = CameraIntrinsics.from_matrix(mtx, dist, image_size)
    return CameraCalibration(intr, float(rms), len(img), tuple(per_view))


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """A calibrated stereo pair: both cameras' intrinsics and the transform between them.

    ``x_right = rotation @ x_left + translation_m`` maps points from the left
    camera's frame into the right one's (OpenCV's ``R, T``), metres.

    Attributes
    ----------
    left, right
        Per-camera calibrations.
    rotation
        3 x 3 rotation from the left camera's frame to the right one's.
    translation_m
        Translation (3,), metres (board squares times ``board.square_m``).
    rms_px
        RMS reprojection error of ``cv2.stereoCalibrate`` (both cameras), pixels.
    n_pairs
        Number of image pairs in which both cameras found the board.
    board
        The chessboard used.
    sources
        Names of the image pairs used (for the record).
    subpix_window
        The ``cornerSubPix`` window the corners were refined with.
    """

    left: CameraCalibration
    right: CameraCalibration
    rotation: np.ndarray
    translation_m: np.ndarray
    rms_px: float
    n_pairs: int
    board: Chessboard
    sources: tuple[str, ...] = ()
    subpix_window: tuple[int, int] = SUBPIX_WINDOW

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for eye in ("left", "right"):
            if not isinstance(getattr(self, eye), CameraCalibration):
                raise VisionError(f"{eye} must be a CameraCalibration")
        rot = _rotation(self.rotation)
        t = _translation(self.translation_m)
        rot.setflags(write=False)
        t.setflags(write=False)
        set_(self, "rotation", rot)
        set_(self, "translation_m", t)
        set_(self, "rms_px", _rms(self.rms_px, "rms_px"))
        set_(self, "n_pairs", _whole(self.n_pairs, "n_pairs", 1, MAX_VIEWS))
        if not isinstance(self.board, Chessboard):
            raise VisionError(f"board must be a Chessboard, got {type(self.board).__name__}")
        src = self.sources
        if isinstance(src, (str, bytes)) or not all(isinstance(v, str) for v in src):
            raise VisionError(f"sources must be a list of names (strings), got {src!r:.80}")
        set_(self, "sources", tuple(src))
        win = self.subpix_window
        if isinstance(win, (str, bytes)) or not isinstance(win, (Sequence, np.ndarray)):
            raise VisionError(f"subpix_window must be two whole numbers, got {win!r:.80}")
        if len(win) != 2:
            raise VisionError(f"subpix_window must be two whole numbers, got {len(win)}")
        set_(
            self,
            "subpix_window",
            tuple(_whole(v, "subpix_window", 1, MAX_SUBPIX_WINDOW) for v in win),
        )

    @property
    def baseline_m(self) -> float:
        """Distance between the camera centres, metres."""
        return float(np.linalg.norm(self.translation_m))

    @property
    def rotation_deg(self) -> float:
        """Angle of the rotation between the cameras, degrees."""
        c = (np.trace(self.rotation) - 1.0) / 2.0
        return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))

    @property
    def left_to_right(self) -> np.ndarray:
        """4 x 4 transform taking left-camera coordinates to right-camera ones."""
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.translation_m
        return t

    def summary(self) -> str:
        """A few human-readable lines: RMS errors, focal lengths, baseline."""
        lines = []
        for eye, cal in (("left", self.left), ("right", self.right)):
            k = cal.intrinsics
            lines.append(
                f"{eye:5s}: RMS {cal.rms_px:.4f} px over {cal.n_views} views; "
                f"fx {k.fx:.2f} fy {k.fy:.2f} cx {k.cx:.2f} cy {k.cy:.2f} px"
            )
        lines.append(
            f"stereo: RMS {self.rms_px:.4f} px over {self.n_pairs} pairs; "
            f"baseline {self.baseline_m:.6g} m ({self.baseline_m / self.board.square_m:.4f} squares), "
            f"rotation {self.rotation_deg:.3f} deg"
        )
        return "\n".join(lines)

    # ------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": _FORMAT,
            "version": _FORMAT_VERSION,
            "board": self.board.to_dict(),
            "left": self.left.to_dict(),
            "right": self.right.to_dict(),
            "rotation": [[float(v) for v in row] for row in self.rotation],
            "translation_m": [float(v) for v in self.translation_m],
            "rms_px": self.rms_px,
            "n_pairs": self.n_pairs,
            "sources": list(self.sources),
            "corner_settings": {
                "find_flags": FIND_FLAGS,
                "subpix_window": list(self.subpix_window),
                "subpix_iterations": SUBPIX_ITERATIONS,
                "subpix_eps": SUBPIX_EPS,
            },
        }

    @classmethod
    def from_dict(cls, data: Any) -> StereoCalibration:
        """Inverse of :meth:`to_dict`, every field validated.

        Raises
        ------
        VisionError
            Naming the bad field: a missing field, a non-finite number, intrinsics that
            are not positive, a rotation that is not orthonormal with det +1, a
            baseline outside :data:`MIN_BASELINE_M` .. :data:`MAX_BASELINE_M`,
            ``n_pairs`` not a whole number >= 1, a negative or non-finite RMS error,
            a bad chessboard or corner settings.
        """
        if not isinstance(data, Mapping) or data.get("format") != _FORMAT:
            raise VisionError(f"not a gpdmp stereo calibration (expected format {_FORMAT!r})")
        if data.get("version") != _FORMAT_VERSION:
            raise VisionError(f"unsupported stereo calibration version {data.get('version')!r:.40}")
        required = ("board", "left", "right", "rotation", "translation_m", "rms_px", "n_pairs")
        missing = [k for k in required if k not in data]
        if missing:
            raise VisionError(f"the stereo calibration lacks the field(s) {', '.join(missing)}")
        with _field("left"):
            left = CameraCalibration.from_dict(data["left"])
        with _field("right"):
            right = CameraCalibration.from_dict(data["right"])
        with _field("board"):
            board = Chessboard.from_dict(data["board"])
        sources = data.get("sources", [])
        if not isinstance(sources, list):
            raise VisionError(f"sources must be a list of names, got {type(sources).__name__}")
        settings = data.get("corner_settings", {})
        if not isinstance(settings, Mapping):
            raise VisionError(
                f"corner_settings must be a JSON object, got {type(settings).__name__}"
            )
        window = settings.get("subpix_window", list(SUBPIX_WINDOW))
        if not isinstance(window, list):
            raise VisionError(f"corner_settings.subpix_window must be a list, got {window!r:.80}")
        try:
            return cls(
                left,
                right,
                data["rotation"],
                data["translation_m"],
                data["rms_px"],
                data["n_pairs"],
                board,
                tuple(sources),
                tuple(window),
            )
        except VisionError:
            raise
        except (TypeError, ValueError, OverflowError) as exc:  # pragma: no cover - defensive
            raise VisionError(f"bad stereo calibration: {type(exc).__name__}: {exc}") from None

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write as JSON, atomically (a temporary file renamed over ``path``)."""
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=2)
        atomic_write_text(path, text + "\n", error_cls=VisionError)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> StereoCalibration:
        """Read a file written by :meth:`save`, every field validated (see :meth:`from_dict`).

        The file must be a regular file of at most :data:`MAX_CALIBRATION_FILE_BYTES`
        of UTF-8 JSON, nested at most 64 levels.

        Raises
        ------
        VisionError
            Not a stereo calibration file, or a bad field (the message names the file
            and the field).
        OSError
            A missing file, a folder or no permission.
        """
        p = Path(path)
        data = load_json(
            p,
            error_cls=VisionError,
            what="stereo calibration",
            max_bytes=MAX_CALIBRATION_FILE_BYTES,
            allow_nan=True,  # a NaN field is then refused by name
        )
        try:
            return cls.from_dict(data)
        except VisionError as exc:
            raise VisionError(f"{str(p)!r}: bad stereo calibration: {exc}") from None


def calibrate_stereo(
    left_images: Sequence[np.ndarray],
    right_images: Sequence[np.ndarray],
    board: Chessboard,
    *,
    names: Sequence[str] | None = None,
    max_missing_fraction: float = 0.5,
    flags: int = 0,
    subpix_window: tuple[int, int] = SUBPIX_WINDOW,
) -> StereoCalibration:
    """Calibrate a stereo pair from chessboard image pairs.

    Each camera's intrinsics come from all its images in which the board was
    found (``cv2.calibrateCamera``); the extrinsics from the pairs where both
    found it (``cv2.stereoCalibrate`` with ``CALIB_FIX_INTRINSIC``).

    Parameters
    ----------
    left_images, right_images
        Equally many images, pair by pair, all of one size (grey or RGB uint8).
    board
        The chessboard (its ``square_m`` sets the translation's unit).
    names
        Names of the pairs, for messages and the record.
    max_missing_fraction
        Raise if the board is missing in more than this fraction of the pairs.
    flags
        Flags for ``cv2.calibrateCamera``.
    subpix_window
        ``cornerSubPix`` window (see :func:`find_chessboard`); the pinned
        default reproduces the OpenCV sample numbers.

    Raises
    ------
    VisionError
        Different counts or image sizes, bad images, too few boards found.
    """
    names = _pair_names(len(left_images), len(right_images), names)
    size, found_l, found_r = _find_boards(left_images, right_images, board, names, subpix_window)
    both = _pairs_with_both(found_l, found_r, board, names, max_missing_fraction)
    left = calibrate_camera_from_corners([c for c in found_l if c is not None], board, size, flags)
    right = calibrate_camera_from_corners([c for c in found_r if c is not None], board, size, flags)
    rot, trans, rms = _stereo_extrinsics(
        left.intrinsics,
        right.intrinsics,
        board,
        [found_l[i] for i in both],
        [found_r[i] for i in both],
        size,
    )
    return StereoCalibration(
        left,
        right,
        rot,
        np.ravel(trans),
        rms,
        len(both),
        board,
        tuple(names[i] for i in both),
        (int(subpix_window[0]), int(subpix_window[1])),
    )


def _pair_names(n: int, n_right: int, names: Sequence[str] | None) -> list[str]:
    """The pairs' names (default ``"pair i"``), after checking the counts."""
    if n != n_right:
        raise VisionError(f"{n} left images but {n_right} right images")
    if n == 0:
        raise VisionError("no calibration images")
    out = list(names) if names is not None else [f"pair {i}" for i in range(n)]
    if len(out) != n:
        raise VisionError(f"{len(out)} names for {n} image pairs")
    return out


def _find_boards(
    left_images: Sequence[np.ndarray],
    right_images: Sequence[np.ndarray],
    board: Chessboard,
    names: list[str],
    subpix_window: tuple[int, int],
) -> tuple[tuple[int, int], list[np.ndarray | None], list[np.ndarray | None]]:
    """The image size and the corners found in each left and right image (None: not found)."""
    size: tuple[int, int] | None = None
    found_l: list[np.ndarray | None] = []
    found_r: list[np.ndarray | None] = []
    for i in range(len(names)):
        for eye, img, found in (
            ("left", left_images[i], found_l),
            ("right", right_images[i], found_r),
        ):
            gray = _gray(img, f"{eye} image of {names[i]}")
            hw = (gray.shape[1], gray.shape[0])
            if size is None:
                size = hw
            elif hw != size:
                raise VisionError(
                    f"{eye} image of {names[i]} is {hw[0]}x{hw[1]}, the others are {size[0]}x{size[1]}"
                )
            found.append(find_chessboard(gray, board, subpix_window))
    assert size is not None
    return size, found_l, found_r


def _pairs_with_both(
    found_l: list[np.ndarray | None],
    found_r: list[np.ndarray | None],
    board: Chessboard,
    names: list[str],
    max_missing_fraction: float,
) -> list[int]:
    """The pairs in which both images show the board; raise if too many lack it."""
    n = len(names)
    both = [i for i in range(n) if found_l[i] is not None and found_r[i] is not None]
    missing = n - len(both)
    if missing > max_missing_fraction * n or len(both) < 3:
        bad = [names[i] for i in range(n) if i not in both]
        raise VisionError(
            f"chessboard {board.columns}x{board.rows} not found in {missing} of {n} image pairs "
            f"({', '.join(bad[:6])}{', ...' if len(bad) > 6 else ''}); check --board and the images"
        )
    return both


def _stereo_extrinsics(
    kl: CameraIntrinsics,
    kr: CameraIntrinsics,
    board: Chessboard,
    corners_l: list[Any],
    corners_r: list[Any],
    size: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray, float]:
    """Right <- left rotation and translation, and the RMS reprojection error (fixed intrinsics)."""
    obj = board.object_points()
    img_l = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c in corners_l]
    img_r = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c in corners_r]
    out = cv2.stereoCalibrate(
        [obj] * len(img_l),
        img_l,
        img_r,
        kl.matrix,
        kl.dist_coeffs,
        kr.matrix,
        kr.dist_coeffs,
        size,
        flags=cv2.CALIB_FIX_INTRINSIC,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-6),
    )
    return out[5], out[6], float(out[0])


def calibrate_stereo_files(
    left: Sequence[str | os.PathLike[str]],
    right: Sequence[str | os.PathLike[str]],
    board: Chessboard,
    **kwargs: Any,
) -> StereoCalibration:
    """:func:`calibrate_stereo` on image files (paired in the given order)."""
    if len(left) != len(right):
        raise VisionError(f"{len(left)} left images but {len(right)} right images")
    left_imgs = [read_image(p) for p in left]
    right_imgs = [read_image(p) for p in right]
    names = [f"{Path(a).name}/{Path(b).name}" for a, b in zip(left, right, strict=True)]
    return calibrate_stereo(left_imgs, right_imgs, board, names=names, **kwargs)
