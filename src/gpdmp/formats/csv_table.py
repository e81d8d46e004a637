"""Any CSV table of joint samples, with a column mapping, units and resampling.

A logger's CSV has its own column names, degrees or radians, seconds or
milliseconds, and jittered time stamps. The mapping says which column is what:

``--columns time=t,demo=episode,shoulder=q1,elbow=q2,endpoint_x=x,...``

or a JSON / TOML file with the same keys (``{"time": "t", "joints": {"shoulder":
"q1"}, "angle_unit": "deg"}``). Keys:

``time``
    The time stamp column (unit ``time_unit``: s, ms, us or ns). Without it,
    the rows are taken as uniform samples at ``rate_hz`` (required then).
``demo``
    Optional: the column telling demonstrations apart (rows of one
    demonstration must be contiguous). Without it, the file is one recording,
    split at pauses longer than ``gap_s`` when given.
``endpoint_x``, ``endpoint_y``, ``endpoint_z``
    Optional: the endpoint (unit ``length_unit``: m, cm or mm), read from the
    last row of each demonstration.
``qw``, ``qx``, ``qy``, ``qz``
    Optional: the final hand orientation, a unit quaternion read from the last
    row of each demonstration (stored as metadata ``final_quat_wxyz`` and
    ``final_yaw_rad``); ``pose="fk"`` computes it by ``robot``'s ``tip_pose``
    instead.
``robot``, ``task``
    Optional: columns with the labels (first row of each demonstration).
any other key
    A joint: ``NAME=COLUMN`` stores column COLUMN as joint NAME, in the order
    given (unit ``angle_unit``: rad or deg).

Non-uniform time stamps are resampled onto a uniform grid
(:func:`gpdmp.formats.resample.resample_uniform`, PCHIP by default) at
``rate_hz`` (default: the median rate, rounded to whole Hz). A file starting with
``# gpdmp-movements-csv`` is gpdmp's own long format and needs no mapping.
"""

from __future__ import annotations

import csv
import math
import os
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp._io import load_json
from gpdmp.formats.base import (
    DemoBuilder,
    FormatError,
    Reader,
    endpoint_fk,
    register_reader,
    relabel,
    robot_label,
)
from gpdmp.formats.segment import Segmentation, Segmenter
from gpdmp.learning.database import Demonstration, PlausibilityLimits, read_csv

__all__ = ["ANGLE_UNITS", "LENGTH_UNITS", "TIME_UNITS", "CSVReader", "parse_column_mapping"]

#: seconds per unit
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: radians per unit
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
#: metres per unit
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_QUAT_KEYS = ("qw", "qx", "qy", "qz")
_SPECIAL = (
    "time",
    "demo",
    "endpoint_x",
    "endpoint_y",
    "endpoint_z",
    *_QUAT_KEYS,
    "robot",
    "task",
)
_SETTINGS = ("angle_unit", "time_unit", "length_unit", "rate_hz", "delimiter")
_MAGIC = "# gpdmp-movements-csv"


def parse_column_mapping(spec: str | Mapping[str, Any]) -> dict[str, Any]:
    """``KEY=COLUMN,...`` text, a JSON/TOML file name, or a dict -> a flat mapping dict.

    Joints keep their order; settings (``angle_unit``, ``time_unit``,
    ``length_unit``, ``rate_hz``, ``delimiter``) may appear in a file.
    """
    if isinstance(spec, Mapping):
        raw: dict[str, Any] = dict(spec)
    elif isinstance(spec, str) and spec.lower().endswith((".json", ".toml")):
        p = Path(spec)
        if not p.is_file():
            raise FormatError(f"--columns: no mapping file {spec!r}")
        if p.suffix.lower() == ".json":
            raw = load_json(p, error_cls=FormatError, what="a column mapping")
        else:
            try:
                raw = tomllib.loads(p.read_text(encoding="utf-8"))
            except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
                raise FormatError(f"--columns {spec}: not valid TOML: {exc}") from exc
        if not isinstance(raw, dict):
            raise FormatError(f"--columns {spec}: the mapping must be an object of key: column")
    elif isinstance(spec, str):
        raw = {}
        for item in spec.split(","):
            if not item.strip():
                continue
            key, sep, column = item.partition("=")
            if not sep or not key.strip() or not column.strip():
                raise FormatError(
                    f"--columns: {item!r} is not KEY=COLUMN (e.g. time=t,shoulder=q1,elbow=q2)"
                )
            if key.strip() in raw:
                raise FormatError(f"--columns: {key.strip()!r} is given twice")
            raw[key.strip()] = column.strip()
    else:
        raise FormatError(f"--columns must be KEY=COLUMN,... or a file, got {spec!r}")
    joints = raw.pop("joints", None)
    mapping: dict[str, Any] = {}
    for key, value in raw.items():
        if key in _SETTINGS:
            mapping[key] = value
        elif not isinstance(value, str) or not value:
            raise FormatError(f"--columns: the column of {key!r} must be a column name")
        else:
            mapping[key] = value
    if joints is not None:
        if not isinstance(joints, Mapping):
            raise FormatError("--columns: 'joints' must map joint names to columns")
        for name, column in joints.items():
            if not isinstance(column, str) or name in mapping:
                raise FormatError(f"--columns: bad or repeated joint {name!r}")
            mapping[name] = column
    return mapping


def _unit(table: Mapping[str, float], value: str, what: str) -> float:
    if value not in table:
        raise FormatError(f"unknown {what} {value!r}; use one of {', '.join(table)}")
    return table[value]


#: what each option-with-columns maps, for its error messages
_GROUP_TEXT = {
    "--endpoint": ("endpoint_x, endpoint_y, endpoint_z", "endpoint_x,endpoint_y,endpoint_z"),
    "--pose": ("qw, qx, qy, qz (the hand quaternion)", "qw,qx,qy,qz"),
}


def _mapped_group(
    special: Mapping[str, str], keys: Sequence[str], option: str, value: str | None
) -> bool:
    """Whether the mapping maps all of a column group (endpoint or quaternion) for ``option``.

    A group is mapped whole or not at all; ``option`` is ``fk`` (with ``--robot``),
    ``columns`` (then the group must be mapped), ``none`` or not given.
    """
    listed, short = _GROUP_TEXT[option]
    mapped = [k for k in keys if k in special]
    if mapped and len(mapped) != len(keys):
        raise FormatError(f"--columns: give all of {listed} or none")
    if value not in (None, "none", "fk", "columns"):
        raise FormatError(
            f"{option} {value!r}: for a CSV use 'fk' (with --robot), or map {short} in --columns"
        )
    if value == "columns" and not mapped:
        raise FormatError(f"{option} columns: map {short} in --columns")
    return bool(mapped)


@register_reader
class CSVReader(Reader):
    """Any CSV of joint samples with a column mapping (or gpdmp's own long format)."""

    name = "csv"
    summary = "a CSV table with a column mapping (--columns), or gpdmp's long CSV"

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        columns: str | Mapping[str, Any] | None = None,
        angle_unit: str | None = None,
        time_unit: str | None = None,
        length_unit: str | None = None,
        delimiter: str | None = None,
        rate_hz: float | None = None,
        resample: str = "pchip",
        gap_s: float | None = None,
        endpoint: str | None = None,
        robot: str | None = None,
        task: str | None = None,
        limits: PlausibilityLimits | None = None,
        pose: str | None = None,
    ) -> None:
        super().__init__(path)
        if not self.path.is_file():
            raise FormatError(f"{self.path} is not a file (a CSV table is one file)")
        self._limits = limits
        self._long_format = self._is_long_format()
        if self._long_format:
            extras = {
                "--columns": columns,
                "--rate": rate_hz,
                "--endpoint": endpoint,
                "--pose": pose,
            }
            given = [k for k, v in extras.items() if v is not None]
            if given:
                raise FormatError(
                    f"{self.path} is gpdmp's own CSV long format, which names its own "
                    f"columns: {', '.join(given)} does not apply"
                )
            self._labels = (robot_label(robot), task)
            return
        if columns is None:
            raise FormatError(
                f"{self.path} is not a gpdmp movement CSV (no '{_MAGIC} N' line 1): for "
                "another CSV give the column mapping, --columns time=COL,JOINT=COL,... "
                f"(the file's columns: {', '.join(self._peek_header(','))})"
            )
        mapping = parse_column_mapping(columns)
        self._angle = _unit(
            ANGLE_UNITS, angle_unit or mapping.get("angle_unit", "rad"), "angle unit"
        )
        self._time = _unit(TIME_UNITS, time_unit or mapping.get("time_unit", "s"), "time unit")
        self._length = _unit(
            LENGTH_UNITS, length_unit or mapping.get("length_unit", "m"), "length unit"
        )
        self._delimiter = delimiter or mapping.get("delimiter") or self._sniff()
        rate = rate_hz if rate_hz is not None else mapping.get("rate_hz")
        self._rate = None if rate is None else float(rate)
        self._gap = gap_s
        self._joints = {k: v for k, v in mapping.items() if k not in _SPECIAL + _SETTINGS}
        if not self._joints:
            raise FormatError("--columns maps no joint (give JOINT=COLUMN for each joint)")
        self._special = {k: mapping[k] for k in _SPECIAL if k in mapping}
        end_cols = _mapped_group(
            self._special, ("endpoint_x", "endpoint_y", "endpoint_z"), "--endpoint", endpoint
        )
        fk = endpoint_fk("--endpoint", endpoint, robot)
        self._use_end_cols = end_cols and endpoint != "fk"
        quat_cols = _mapped_group(self._special, _QUAT_KEYS, "--pose", pose)
        pose_fk = endpoint_fk("--pose", pose, robot, reuse=fk)
        self._use_quat_cols = quat_cols and pose not in ("fk", "none")
        if "time" not in self._special and self._rate is None:
            raise FormatError("--columns maps no time column: give --rate HZ (uniform rows)")
        if gap_s is not None and "demo" in self._special:
            raise FormatError("--gap splits a file without a demo column; the mapping has one")
        self._builder = DemoBuilder(
            rate_hz=self._rate,
            resample=resample,
            robot=robot_label(robot),
            task=task,
            limits=limits,
            quat_order="wxyz",
            fk=fk,
            pose_fk=pose_fk,
        )
        header = self._peek_header(self._delimiter)
        wanted = list(self._joints.values()) + list(self._special.values())
        missing = [c for c in wanted if c not in header]
        if missing:
            raise FormatError(
                f"{self.path}: no column {', '.join(repr(c) for c in missing)}; "
                f"the file's columns: {', '.join(header)}"
            )
        self._header = header

    # -- file layout

    def _is_long_format(self) -> bool:
        try:
            with open(self.path, encoding="utf-8-sig", newline="") as f:
                return f.readline().startswith(_MAGIC)
        except UnicodeDecodeError as exc:
            raise FormatError(f"{self.path} is not a UTF-8 text CSV: {exc}") from exc
        except OSError as exc:
            raise FormatError(f"cannot read {self.path}: {exc}") from exc

    def _lines(self) -> Iterator[tuple[int, str]]:
        try:
            with open(self.path, encoding="utf-8-sig", newline="") as f:
                for number, line in enumerate(f, start=1):
                    stripped = line.strip()
                    if stripped and not stripped.startswith("#"):
                        yield number, line
        except UnicodeDecodeError as exc:
            raise FormatError(f"{self.path} is not a UTF-8 text CSV: {exc}") from exc

    def _sniff(self) -> str:
        for _, line in self._lines():
            counts = {d: line.count(d) for d in (",", ";", "\t")}
            best = max(counts, key=counts.__getitem__)
            return best if counts[best] else ","
        raise FormatError(f"{self.path} is empty (no header line)")

    def _peek_header(self, delimiter: str) -> list[str]:
        for _, line in self._lines():
            return [c.strip() for c in next(csv.reader([line], delimiter=delimiter))]
        raise FormatError(f"{self.path} is empty (no header line)")

    @classmethod
    def detect(cls, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() in (".csv", ".tsv", ".txt")

    def count(self) -> int | None:
        return None

    # -- reading

    def __iter__(self) -> Iterator[Demonstration]:
        self.notes = []
        if self._long_format:
            demos = read_csv(self.path, limits=self._limits)
            for i, d in enumerate(demos):
                self.fraction = (i + 1) / len(demos)
                yield relabel(d, *self._labels)
            return
        size = max(self.path.stat().st_size, 1)
        index = {c: i for i, c in enumerate(self._header)}
        jcols = [index[c] for c in self._joints.values()]
        names = tuple(self._joints)
        special = {k: index[c] for k, c in self._special.items()}
        tcol, dcol = special.get("time"), special.get("demo")
        group: dict[str, Any] | None = None
        seen: set[str] = set()
        segmenter = Segmenter(Segmentation("gap", gap_s=self._gap)) if self._gap else None
        lines = self._lines()
        next(lines)  # the header
        done = 0
        for line_no, line in lines:
            done += len(line)
            self.fraction = min(done / size, 1.0)
            try:
                fields = next(csv.reader([line], delimiter=self._delimiter))
            except csv.Error as exc:
                raise FormatError(f"{self.path}: line {line_no}: malformed CSV: {exc}") from exc
            if len(fields) != len(self._header):
                raise FormatError(
                    f"{self.path}: line {line_no} has {len(fields)} fields, the header "
                    f"has {len(self._header)}"
                )
            label = fields[dcol].strip() if dcol is not None else ""
            if group is None or label != group["label"]:
                if group is not None:
                    yield from self._finish(group, names, segmenter)
                if label in seen:
                    raise FormatError(
                        f"{self.path}: line {line_no}: rows of demo {label!r} are not "
                        "contiguous (sort the file by the demo column)"
                    )
                seen.add(label)
                group = {"label": label, "line": line_no, "t": [], "q": [], "fields": fields}
            group["last"] = fields
            group["last_line"] = line_no
            q = [self._number(fields[c], line_no, self._header[c]) * self._angle for c in jcols]
            if tcol is not None:
                group["t"].append(
                    self._number(fields[tcol], line_no, self._header[tcol]) * self._time
                )
            group["q"].append(q)
        if group is None:
            raise FormatError(f"{self.path} has a header but no rows")
        yield from self._finish(group, names, segmenter)

    def _number(self, text: str, line: int, column: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise FormatError(
                f"{self.path}: line {line}: column {column!r} is not a number: {text!r}"
            ) from None
        if not math.isfinite(value):
            raise FormatError(
                f"{self.path}: line {line}: column {column!r} is not finite: {text!r}"
            )
        return value

    def _finish(
        self, group: dict[str, Any], names: tuple[str, ...], segmenter: Segmenter | None
    ) -> Iterator[Demonstration]:
        label = group["label"]
        where = (
            f"{self.path}: demo {label!r} (line {group['line']}): " if label else f"{self.path}: "
        )
        q = np.array(group["q"], dtype=np.float64)
        times = np.array(group["t"], dtype=np.float64) if group["t"] else None
        if times is not None and times.shape[0]:
            times = times - times[0]
        endpoint = None
        if self._use_end_cols:
            index = {c: i for i, c in enumerate(self._header)}
            endpoint = [
                self._number(
                    group["last"][index[self._special[k]]], group["last_line"], self._special[k]
                )
                * self._length
                for k in ("endpoint_x", "endpoint_y", "endpoint_z")
            ]
        quat = None
        if self._use_quat_cols:
            index = {c: i for i, c in enumerate(self._header)}
            quat = [
                self._number(
                    group["last"][index[self._special[k]]], group["last_line"], self._special[k]
                )
                for k in _QUAT_KEYS
            ]
        labels: dict[str, str | None] = {
            "robot": self._builder.robot,
            "task": self._builder.task,
        }
        for key in ("robot", "task"):
            if key in self._special and labels[key] is None:
                index = self._header.index(self._special[key])
                labels[key] = group["fields"][index].strip() or None
        meta = {"source": "csv", "file": self.path.name}
        if label:
            meta["demo"] = label
        pieces: list[tuple[np.ndarray | None, np.ndarray, str, dict[str, Any]]]
        if segmenter is not None and times is not None:
            pieces = []
            for t, row in zip(times, q, strict=True):
                for seg in segmenter.push(float(t), row):
                    pieces.append(
                        (
                            seg.times,
                            seg.values,
                            f"{where}segment {seg.index}: ",
                            {"segment": seg.index},
                        )
                    )
            for seg in segmenter.finish():
                pieces.append(
                    (seg.times, seg.values, f"{where}segment {seg.index}: ", {"segment": seg.index})
                )
            if segmenter.dropped:
                self.notes.append(f"dropped {segmenter.dropped} segments shorter than the minimum")
            if endpoint is not None and len(pieces) > 1:
                raise FormatError(f"{where}endpoint columns with --gap: one endpoint per file only")
            if quat is not None and len(pieces) > 1:
                raise FormatError(f"{where}quaternion columns with --gap: one pose per file only")
        else:
            pieces = [(times, q, where, {})]
        for t, values, where_, extra in pieces:
            if t is not None:
                t = t - t[0]
            yield self._builder.labelled(labels["robot"], labels["task"]).build(
                values,
                names,
                where=where_,
                times_s=t,
                rate_hz=self._rate if t is None else None,
                endpoint=endpoint,
                pose=quat,
                metadata={**meta, **extra},
            )
