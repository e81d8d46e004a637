"""Reading an arm description (MJCF or URDF) into a compiled, kinematics-only MuJoCo model.

MuJoCo parses both formats (its compiler reads URDF). Before compiling, the
description is adapted for kinematics:

* every mesh geom (and mesh asset) is removed when no ``mesh_dirs`` are given, so that
  ``package://`` or absolute mesh paths of real URDFs never stop the compile; with
  ``mesh_dirs`` every mesh is looked up and a missing one is an error;
* a URDF loses its ``<visual>`` elements and its ``<mujoco>`` extension element
  (visuals never matter to kinematics and may be meshes MuJoCo cannot read; the
  extension's compiler settings are gpdmp's to choose);
* image textures are dropped (only their files could fail);
* static bodies are kept (``fusestatic`` off) so that a fixed tip link survives;
* bodies without mass get a tiny one (``boundmass`` 1e-6 kg, ``boundinertia``
  1e-9 kg m^2), which changes nothing in the kinematics.
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco

from gpdmp.errors import ArmDescriptionError

#: Prefix of the MJCF ``<custom><numeric>`` elements that carry joint velocity limits.
VELOCITY_NUMERIC_PREFIX = "velocity_limit:"

_BOUND_MASS_KG = 1e-6
_BOUND_INERTIA_KG_M2 = 1e-9


@dataclass(frozen=True)
class CompiledDescription:
    """A compiled description and what MuJoCo does not keep of it.

    Attributes
    ----------
    path
        The description file (resolved).
    kind
        ``"mjcf"`` or ``"urdf"``.
    model
        The compiled MuJoCo model.
    model_name
        The model's own name (``<mujoco model=...>`` / ``<robot name=...>``), may be empty.
    velocity_limits_rad_s
        Joint name -> velocity limit as written in the file (rad/s, m/s for slides).
    stripped_meshes
        Number of mesh geoms removed (0 when meshes were resolved).
    urdf
        The parsed URDF (None for MJCF), for :func:`check_urdf_limits`.
    """

    path: Path
    kind: str
    model: mujoco.MjModel
    model_name: str
    velocity_limits_rad_s: dict[str, float] = field(default_factory=dict)
    stripped_meshes: int = 0
    urdf: ET.Element | None = None


def _read_xml(path: Path) -> ET.Element:
    if not path.exists():
        raise ArmDescriptionError(f"arm description {path}: no such file")
    if not path.is_file():
        raise ArmDescriptionError(f"arm description {path}: not a file")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ArmDescriptionError(f"arm description {path}: not valid XML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ArmDescriptionError(f"arm description {path}: cannot be read ({exc})") from None


def _urdf_velocity_limits(path: Path, root: ET.Element) -> dict[str, float]:
    limits: dict[str, float] = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        name = joint.get("name")
        if limit is None or name is None or limit.get("velocity") is None:
            continue
        text = limit.get("velocity", "")
        try:
            limits[name] = float(text)
        except ValueError:
            raise ArmDescriptionError(
                f"arm description {path}: joint {name!r} has velocity limit {text!r}, not a number"
            ) from None
    return limits


def check_urdf_limits(path: Path, root: ET.Element, joints: tuple[str, ...]) -> None:
    """A URDF ``revolute`` or ``prismatic`` arm joint must have ``lower < upper``.

    MuJoCo reads a missing or empty ``<limit>`` as "no limits"; the URDF
    specification requires them for these types (only ``continuous`` joints are
    unbounded), and ``lower = upper`` would lock the joint.
    """
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name not in joints or joint.get("type") not in ("revolute", "prismatic"):
            continue
        limit = joint.find("limit")
        text = (None, None) if limit is None else (limit.get("lower"), limit.get("upper"))
        try:
            lo, hi = (float(v) if v is not None else 0.0 for v in text)
        except ValueError:
            raise ArmDescriptionError(
                f"arm description {path}: joint {name!r} has limits {text}, not numbers"
            ) from None
        if not lo < hi:
            raise ArmDescriptionError(
                f"arm description {path}: {joint.get('type')} joint {name!r} has limits "
                f"[{lo}, {hi}]: need lower < upper (an unbounded revolute joint is type "
                "'continuous')"
            )


def _mjcf_velocity_limits(path: Path, model: mujoco.MjModel) -> dict[str, float]:
    limits: dict[str, float] = {}
    for i in range(model.nnumeric):
        name = model.numeric(i).name
        if not name.startswith(VELOCITY_NUMERIC_PREFIX):
            continue
        data = model.numeric(i).data
        if data.size != 1:
            raise ArmDescriptionError(
                f"arm description {path}: numeric {name!r} must hold one number, got {data.size}"
            )
        limits[name[len(VELOCITY_NUMERIC_PREFIX) :]] = float(data[0])
    return limits


def _mesh_candidates(file: str, base_dirs: list[Path], mesh_dirs: tuple[Path, ...]) -> list[Path]:
    """Where a mesh file named ``file`` in the description may be, in order."""
    rest = file
    package = ""
    for prefix in ("package://", "model://"):
        if rest.startswith(prefix):
            rest = rest[len(prefix) :]
            package, _, rest = rest.partition("/")
            break
    if rest.startswith("file://"):
        rest = rest[len("file://") :]
    candidates: list[Path] = []
    plain = Path(rest)
    if not package:
        if plain.is_absolute():
            candidates.append(plain)
        else:
            candidates.extend(d / plain for d in base_dirs)
    for d in mesh_dirs:
        if package:
            candidates.append(d / package / rest)
        if not plain.is_absolute():
            candidates.append(d / plain)
        candidates.append(d / plain.name)
    return candidates


def _prepare_meshes(path: Path, spec: mujoco.MjSpec, mesh_dirs: tuple[Path, ...], kind: str) -> int:
    """Strip (no ``mesh_dirs``) or resolve every mesh; return the number of geoms stripped."""
    mesh_geoms = [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH or g.meshname]
    if not mesh_dirs:
        for geom in mesh_geoms:
            spec.delete(geom)
        for mesh in list(spec.meshes):
            spec.delete(mesh)
        return len(mesh_geoms)
    meshdir = spec.meshdir if kind == "mjcf" else ""
    base_dirs = [path.parent / meshdir, path.parent] if meshdir else [path.parent]
    for mesh in spec.meshes:
        if not mesh.file:
            continue  # a mesh given by its vertices in the file
        file = mesh.file
        found = next((c for c in _mesh_candidates(file, base_dirs, mesh_dirs) if c.is_file()), None)
        if found is None:
            searched = ", ".join(str(d) for d in mesh_dirs)
            raise ArmDescriptionError(
                f"arm description {path}: mesh file {mesh.file!r} not found "
                f"(searched next to the description and in {searched})"
            )
        mesh.file = str(found.resolve())
    spec.strippath = False
    return 0


def _drop_image_textures(spec: mujoco.MjSpec) -> None:
    dropped = {t.name for t in spec.textures if t.file or any(t.cubefiles)}
    if not dropped:
        return
    for material in spec.materials:
        material.textures = ["" if name in dropped else name for name in material.textures]
    for texture in list(spec.textures):
        if texture.name in dropped:
            spec.delete(texture)


def _kinematic_urdf(root: ET.Element) -> str:
    """The URDF text without ``<visual>`` elements and ``<mujoco>`` extensions.

    Visuals never matter to the kinematics (and may be meshes MuJoCo cannot read,
    such as COLLADA); the extension may ask to fuse static links or name a mesh
    folder, which gpdmp decides itself.
    """
    root = copy.deepcopy(root)
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag == "mujoco" or (child.tag == "visual" and parent.tag == "link"):
                parent.remove(child)
    return ET.tostring(root, encoding="unicode")


def compile_description(path: Path, mesh_dirs: tuple[Path, ...] = ()) -> CompiledDescription:
    """Read and compile an MJCF or URDF file for kinematics.

    Raises
    ------
    ArmDescriptionError
        Missing file, not XML, neither MJCF nor URDF, a mesh not found in
        ``mesh_dirs``, or any error of MuJoCo's parser or compiler (its message,
        with the file name).
    """
    root = _read_xml(path)
    if root.tag == "robot":
        kind = "urdf"
    elif root.tag == "mujoco":
        kind = "mjcf"
    else:
        raise ArmDescriptionError(
            f"arm description {path}: root element <{root.tag}> is neither <robot> (URDF) "
            "nor <mujoco> (MJCF)"
        )
    for d in mesh_dirs:
        if not d.is_dir():
            raise ArmDescriptionError(f"mesh directory {d}: no such directory")
    try:
        if kind == "urdf":
            spec = mujoco.MjSpec.from_string(_kinematic_urdf(root))
        else:
            spec = mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise ArmDescriptionError(
            f"arm description {path}: MuJoCo cannot parse it: {_one_line(exc)}"
        ) from None
    stripped = _prepare_meshes(path, spec, mesh_dirs, kind)
    _drop_image_textures(spec)
    spec.compiler.fusestatic = False
    spec.compiler.boundmass = max(spec.compiler.boundmass, _BOUND_MASS_KG)
    spec.compiler.boundinertia = max(spec.compiler.boundinertia, _BOUND_INERTIA_KG_M2)
    spec.compiler.balanceinertia = True
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ArmDescriptionError(
            f"arm description {path}: MuJoCo cannot compile it: {_one_line(exc)}"
        ) from None
    if kind == "urdf":
        velocity = _urdf_velocity_limits(path, root)
        model_name = root.get("name", "")
    else:
        velocity = _mjcf_velocity_limits(path, model)
        model_name = root.get("model", "")
    for joint, value in velocity.items():
        if not math.isfinite(value):
            raise ArmDescriptionError(
                f"arm description {path}: joint {joint!r} has velocity limit {value}, not finite"
            )
    urdf = root if kind == "urdf" else None
    return CompiledDescription(path, kind, model, model_name, velocity, stripped, urdf)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
