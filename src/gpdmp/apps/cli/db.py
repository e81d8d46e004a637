"""``gpdmp db``: inspect the movement database; import, export, copy, delete, filter."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from gpdmp.apps.cli.app import _Group
from gpdmp.apps.cli.errors import UserError
from gpdmp.apps.cli.files import (
    _check_output_file,
    _check_output_folder,
    _is_url,
    _new_database,
    _same_file,
)
from gpdmp.apps.cli.options import (
    _DB_OPTION,
    _BoundedFloat,
    _db_option,
    _DbTarget,
    _out_option,
    _quiet_option,
    _where_option,
)
from gpdmp.apps.cli.progress import _import_progress, _progress_wanted, _step


@click.group(name="db", cls=_Group)
def db_group() -> None:
    """Inspect the database of example movements and move data in and out."""


def _group_label(robot: str | None, task: str | None) -> str:
    return f"robot {robot or '-'}, task {task or '-'}"


def _parse_where(text: str | None) -> dict[str, Any]:
    """``robot=panda,task=reach,key=value`` -> {"robot": ..., "task": ..., "where": {...}}."""
    import json

    out: dict[str, Any] = {"robot": None, "task": None, "where": {}}
    if text is None:
        return out
    for item in text.split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key:
            raise UserError(f"--where: {item!r} is not KEY=VALUE (e.g. robot=panda,task=reach)")
        if key in ("robot", "task"):
            out[key] = value  # "" selects demonstrations that did not record one
        else:
            try:
                out["where"][key] = json.loads(value)
            except ValueError:
                out["where"][key] = value
    return out


def _select_ids(db: Any, where: str | None) -> list[int]:
    sel = _parse_where(where)
    return db.select(robot=sel["robot"], task=sel["task"], where=sel["where"] or None)


def _parse_ids(values: tuple[str, ...]) -> list[int]:
    """``--id 3 --id 5,7-9`` -> [3, 5, 7, 8, 9]."""
    ids: list[int] = []
    for value in values:
        for part in value.split(","):
            part = part.strip()
            lo, sep, hi = part.partition("-")
            try:
                if sep:
                    a, b = int(lo), int(hi)
                    if b < a or b - a > 1_000_000:
                        raise ValueError
                    ids.extend(range(a, b + 1))
                elif part:
                    ids.append(int(part))
            except ValueError:
                raise UserError(f"--id: {part!r} is not an id or a range A-B") from None
    if not ids:
        raise UserError("--id: give at least one id")
    return ids


@db_group.command(name="info")
@_DB_OPTION
def db_info(db_path: str) -> None:
    """Count, joints, rate, duration range, endpoint bounding box, schema version; per robot and task."""
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db_path) as db:
        info = db.info()
    click.echo(f"database: {info.path}")
    click.echo(f"schema version: {info.schema_version}")
    click.echo(f"demonstrations: {info.count}")
    for names in info.joint_sets:
        click.echo(f"joints: {', '.join(names)}")
    if info.rates_hz:
        click.echo(f"rate: {', '.join(f'{r:g}' for r in info.rates_hz)} Hz")
    if info.duration_range is not None and info.samples_range is not None:
        (d0, d1), (n0, n1) = info.duration_range, info.samples_range
        click.echo(f"duration: {d0:.3f} .. {d1:.3f} s ({n0} .. {n1} samples)")
    if info.endpoint_min is not None and info.endpoint_max is not None:
        click.echo(f"endpoints known: {info.n_with_endpoint} of {info.count}")
        for axis, lo, hi in zip("xyz", info.endpoint_min, info.endpoint_max, strict=True):
            click.echo(f"endpoint {axis}: {lo:+.4f} .. {hi:+.4f} m ({(hi - lo) * 100:.1f} cm)")
    else:
        click.echo("endpoints known: 0")
    click.echo(f"camera endpoints known: {info.n_with_camera_endpoint} of {info.count}")
    if any(g.robot is not None or g.task is not None for g in info.groups):
        for g in info.groups:
            joints = "; ".join(", ".join(names) for names in g.joint_sets)
            click.echo(
                f"{_group_label(g.robot, g.task)}: {g.count} demonstrations "
                f"({g.n_with_endpoint} with endpoint), joints {joints}"
            )


@db_group.command(name="list")
@_DB_OPTION
@click.option("--limit", type=click.IntRange(min=0), default=None, help="Show at most N.")
@_where_option(
    "Only these: robot=NAME, task=NAME (empty: not recorded), other keys match metadata."
)
def db_list(db_path: str, limit: int | None, where: str | None) -> None:
    """One line per demonstration: id, samples, duration, endpoint, metadata; grouped by robot and task."""
    import json

    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db_path) as db, db.snapshot():
        if where is None:
            rows = db.list(limit=limit)
            total = len(db)
        else:
            chosen = set(_select_ids(db, where))
            rows = [s for s in db.list() if s.id in chosen]
            total = len(rows)
            rows = rows if limit is None else rows[:limit]

    def xyz(v: tuple[float, float, float] | None) -> str:
        return "-" if v is None else " ".join(f"{c:+.4f}" for c in v)

    labelled = any(s.robot is not None or s.task is not None for s in rows)
    if labelled:  # grouped: robot, then task, then id
        rows = sorted(rows, key=lambda s: (s.robot or "", s.task or "", s.id))
    click.echo(f"{'id':>6} {'samples':>7} {'dur_s':>6}  {'endpoint_m (x y z)':<23}  metadata")
    group: tuple[str | None, str | None] | None = None
    for s in rows:
        if labelled and (s.robot, s.task) != group:
            group = (s.robot, s.task)
            click.echo(f"# {_group_label(*group)}")
        meta = json.dumps(s.metadata, sort_keys=True)
        if len(meta) > 60:
            meta = meta[:57] + "..."
        click.echo(f"{s.id:>6} {s.n_samples:>7} {s.duration:>6.3f}  {xyz(s.endpoint):<23}  {meta}")
    if len(rows) < total:
        click.echo(f"({len(rows)} of {total} shown)")


@db_group.command(name="export")
@_DB_OPTION
@_out_option(
    "out_path",
    "Output: a .csv (long format) or .npz file, or a new folder for --format lerobot.",
    required=True,
    type=click.Path(),
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["auto", "csv", "npz", "lerobot"]),
    default="auto",
    show_default=True,
    help="auto: by the --out suffix (.csv, .npz); lerobot: a LeRobotDataset v3 folder.",
)
@_where_option("Export only these (as db list).")
@_quiet_option()
def db_export(db_path: str, out_path: str, fmt: str, where: str | None) -> None:
    """Write demonstrations to a .csv (long format), an .npz, or a LeRobot v3 dataset."""
    from gpdmp.learning.database import MovementDatabase

    if _same_file(out_path, db_path):
        raise UserError(f"--out is the database itself ({db_path!r}): nothing was written")
    if fmt == "lerobot":
        from gpdmp.formats.lerobot import write_lerobot

        out = Path(out_path)
        if out.exists() and (not out.is_dir() or any(out.iterdir())):
            raise UserError(f"--out {out_path!r} exists and is not an empty folder")
        _check_output_folder(out_path, "--out")
        with (
            _step("exporting to a LeRobot v3 dataset"),
            MovementDatabase.open(db_path, readonly=True) as db,
            db.snapshot(),
        ):
            ids = db.ids() if where is None else _select_ids(db, where)
            n = write_lerobot((db.get(i) for i in ids), out)  # one at a time
        click.echo(f"exported {n} demonstrations to the LeRobot v3 dataset {out_path}")
        return
    suffixes = (".csv", ".npz") if fmt == "auto" else (f".{fmt}",)
    _check_output_file(out_path, "--out", suffixes)
    with _step(f"exporting to {out_path}"), MovementDatabase.open(db_path) as db:
        n = db.export(out_path, ids=None if where is None else _select_ids(db, where))
    click.echo(f"exported {n} demonstrations to {out_path}")


_IMPORT_FORMATS = ["auto", "lerobot", "rosbag", "hdf5", "csv", "npz", "db"]


@db_group.command(name="import")
@_db_option("The movement database file (SQLite); created if missing.", exists=False)
@click.option(
    "--in",
    "in_path",
    required=True,
    type=click.Path(exists=True),
    help="Input: a LeRobot dataset folder, a ROS 2 bag (folder), an HDF5, CSV or .npz file, "
    "or another movement database.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(_IMPORT_FORMATS),
    default="auto",
    show_default=True,
    help="The input's format; auto: told by its layout, suffix or first bytes.",
)
@click.option(
    "--allow-duplicates",
    is_flag=True,
    help="Also add demonstrations the database already holds (default: skip them).",
)
@click.option(
    "--joints", default=None, metavar="NAME,...", help="Joints to store, by name, in this order."
)
@click.option(
    "--robot",
    default=None,
    help="Robot label (and, with --endpoint fk, the arm: a built-in name or an MJCF/URDF file).",
)
@click.option("--task", default=None, help="Task label of every imported demonstration.")
@click.option(
    "--endpoint",
    default=None,
    metavar="SOURCE",
    help="Where the endpoint comes from: none, fk (forward kinematics of --robot), or a "
    "feature (lerobot), topic (rosbag), dataset (hdf5); csv: map endpoint_x,... in --columns.",
)
@click.option(
    "--pose",
    default=None,
    metavar="SOURCE",
    help="rosbag: the final hand orientation from a topic (PoseStamped, Pose, "
    "TransformStamped, QuaternionStamped, Quaternion) or fk (tip_pose of --robot); csv: fk, "
    "or map qw,qx,qy,qz in --columns. An --endpoint pose topic gives it too.",
)
@click.option(
    "--pose-feature",
    default=None,
    metavar="NAME|fk",
    help="lerobot: the feature of the final hand orientation: a quaternion [4], position + "
    "quaternion [7] or a rotation matrix [9] / [3, 3]; or fk.",
)
@click.option(
    "--pose-dataset",
    default=None,
    metavar="PATH|fk",
    help="hdf5: the dataset (per demo group) of the hand orientation, rows as --pose-feature.",
)
@click.option(
    "--quat-order",
    type=click.Choice(["xyzw", "wxyz"]),
    default=None,
    help="lerobot/hdf5: the quaternion's component order [xyzw, as ROS and scipy].",
)
@click.option(
    "--rate",
    "rate_hz",
    type=_BoundedFloat(1.0, 10_000.0, unit="Hz"),
    default=None,
    help="Resample onto this uniform rate, Hz (default: the recording's).",
)
@click.option(
    "--resample",
    type=click.Choice(["pchip", "linear", "cubic"]),
    default=None,
    help="Interpolation of non-uniform samples (default pchip: never overshoots).",
)
@click.option(
    "--feature", default=None, help="lerobot: the joint-position feature [observation.state]."
)
@click.option(
    "--topic", default=None, help="rosbag: the sensor_msgs/JointState topic [/joint_states]."
)
@click.option(
    "--segment",
    type=click.Choice(["none", "gap", "velocity", "marker"]),
    default=None,
    help="rosbag: split the recording by gaps, by speed (hysteresis) or by a marker topic.",
)
@click.option(
    "--gap",
    "gap_s",
    type=_BoundedFloat(0.0, 3600.0, lo_open=True, unit="s"),
    default=None,
    help="rosbag/csv: a pause longer than this starts a new demonstration, s.",
)
@click.option(
    "--start-speed",
    "start_rad_s",
    type=_BoundedFloat(0.0, 100.0, lo_open=True, unit="rad/s"),
    default=None,
    help="rosbag --segment velocity: a movement starts above this joint speed.",
)
@click.option(
    "--stop-speed",
    "stop_rad_s",
    type=_BoundedFloat(0.0, 100.0, lo_open=True, unit="rad/s"),
    default=None,
    help="rosbag --segment velocity: ... and stops below this one.",
)
@click.option(
    "--hold",
    "hold_s",
    type=_BoundedFloat(0.0, 60.0, unit="s"),
    default=None,
    help="rosbag --segment velocity: for this long, s.",
)
@click.option(
    "--min-duration",
    "min_duration_s",
    type=_BoundedFloat(0.0, 600.0, unit="s"),
    default=None,
    help="rosbag: drop shorter demonstrations, s.",
)
@click.option("--marker-topic", default=None, help="rosbag --segment marker: the marker topic.")
@click.option(
    "--time-source",
    type=click.Choice(["header", "log"]),
    default=None,
    help="rosbag: sample times from header.stamp (default) or the log time.",
)
@click.option(
    "--dataset", default=None, help="hdf5: the datasets' path pattern [data/demo_*/obs/joint_pos]."
)
@click.option(
    "--time", default=None, help="hdf5: the time-stamp dataset, relative to each demo group."
)
@click.option(
    "--columns",
    default=None,
    metavar="KEY=COL,...|FILE",
    help="csv: column mapping, e.g. time=t,demo=episode,shoulder=q1 (or a .json/.toml file).",
)
@click.option(
    "--angle-unit",
    type=click.Choice(["rad", "deg"]),
    default=None,
    help="csv: unit of the joint columns [rad].",
)
@click.option(
    "--time-unit",
    type=click.Choice(["s", "ms", "us", "ns"]),
    default=None,
    help="csv: unit of the time column [s].",
)
@click.option(
    "--length-unit",
    type=click.Choice(["m", "cm", "mm"]),
    default=None,
    help="csv: unit of the endpoint columns [m].",
)
@click.option("--delimiter", default=None, help="csv: the field separator (default: sniffed).")
@click.option(
    "--batch-size",
    type=click.IntRange(1, 100_000),
    default=64,
    show_default=True,
    help="Demonstrations per transaction.",
)
@click.option(
    "--no-progress",
    is_flag=True,
    help="No progress bar (as --quiet; there is none when stderr is not a terminal).",
)
@_quiet_option()
def db_import(
    db_path: str,
    in_path: str,
    fmt: str,
    allow_duplicates: bool,
    joints: str | None,
    batch_size: int,
    no_progress: bool,
    **options: Any,
) -> None:
    """Add the demonstrations of a dataset, bag or file (all checked before any is written).

    Examples: --format lerobot --in DATASET --robot panda --endpoint fk;
    --format rosbag --in BAG --joints j1,j2 --segment velocity --endpoint /target;
    --format hdf5 --in demo.hdf5 --dataset 'data/demo_*/obs/joint_pos' --rate 20;
    --format csv --in log.csv --columns time=t,shoulder=q1,elbow=q2 --angle-unit deg.
    The final hand orientation (for learn --context position_yaw|pose): --pose-feature
    (lerobot), --pose TOPIC|fk (rosbag), --pose-dataset (hdf5), qw,qx,qy,qz in --columns (csv).
    """
    from gpdmp.formats import import_demonstrations, open_reader
    from gpdmp.learning.database import MovementDatabase

    if _same_file(in_path, db_path):
        raise UserError(f"--in and --db are the same file ({db_path!r}): nothing to import")
    if _is_url(db_path):
        pass  # a server database: MovementDatabase creates the tables
    elif not Path(db_path).exists():
        _check_output_file(db_path, "--db")
    elif not Path(db_path).is_file():
        raise UserError(f"--db {db_path!r} is not a regular file")
    if joints is not None:
        options["joints"] = [j.strip() for j in joints.split(",") if j.strip()]
    # the reader checks its options, the file's layout, topics and joints before reading
    reader = open_reader(in_path, fmt, **options)
    kwargs: dict[str, Any] = {"allow_duplicates": True} if allow_duplicates else {}
    with _import_progress(not no_progress and _progress_wanted()) as progress:
        with _new_database(db_path), MovementDatabase(db_path) as db:
            report = import_demonstrations(
                db, reader, batch_size=batch_size, progress=progress, **kwargs
            )
            total = len(db)
    ids = report.result.ids
    skipped = report.result.skipped_duplicates
    span = f" (ids {ids[0]}..{ids[-1]})" if ids else ""
    dup = f", skipped {skipped} already in the database" if skipped else ""
    click.echo(f"imported {len(ids)} demonstrations{span}{dup}; {db_path} now holds {total}")
    for note in report.notes:
        click.echo(f"note: {note}")


@db_group.command(name="delete")
@_DB_OPTION
@click.option(
    "--id",
    "id_values",
    multiple=True,
    required=True,
    metavar="ID[,ID|A-B...]",
    help="The demonstrations to delete (repeatable; lists and ranges).",
)
def db_delete(db_path: str, id_values: tuple[str, ...]) -> None:
    """Delete demonstrations by id, in one transaction (an unknown id deletes nothing)."""
    from gpdmp.learning.database import MovementDatabase

    ids = _parse_ids(id_values)
    with MovementDatabase.open(db_path) as db:
        n = db.delete_many(ids)
        total = len(db)
    click.echo(f"deleted {n} demonstrations; {db_path} now holds {total}")


@db_group.command(name="filter")
@_DB_OPTION
@_where_option(
    "robot=NAME, task=NAME (empty: not recorded), other keys match metadata values.",
    required=True,
)
@click.option(
    "--delete", "delete", is_flag=True, help="Delete the matching demonstrations (one transaction)."
)
def db_filter(db_path: str, where: str, delete: bool) -> None:
    """List the ids of the demonstrations that match (or delete them with --delete)."""
    from gpdmp.learning.database import MovementDatabase

    with MovementDatabase.open(db_path, readonly=not delete) as db:
        ids = _select_ids(db, where)
        if delete:
            n = db.delete_many(ids)
            total = len(db)
            click.echo(f"deleted {n} demonstrations; {db_path} now holds {total}")
            return
    click.echo(" ".join(map(str, ids)) if ids else "(none)")
    click.echo(f"{len(ids)} demonstrations match", err=True)


@db_group.command(name="copy")
@click.option(
    "--from",
    "src",
    required=True,
    type=_DbTarget(exists=True, dir_okay=False),
    help="The database to copy: a SQLite file or a postgresql:// URL.",
)
@click.option(
    "--to",
    "dst",
    required=True,
    type=_DbTarget(dir_okay=False),
    help="Where to copy it: a SQLite file (created if missing) or a postgresql:// URL.",
)
@click.option(
    "--batch-size",
    type=click.IntRange(1, 100000),
    default=256,
    show_default=True,
    help="Demonstrations per transaction at the destination.",
)
def db_copy(src: str, dst: str, batch_size: int) -> None:
    """Copy every demonstration of one database into another (SQLite <-> PostgreSQL).

    The source is read in one snapshot (writers may go on); every row is
    verified (checksums, limits) before it is written; robots, tasks, metadata
    and camera endpoints come along, ids are reassigned. Demonstrations already
    in the destination are skipped, so a copy interrupted half-way can be run
    again.
    """
    from gpdmp.learning.database import MovementDatabase

    if str(src) == str(dst) or (not _is_url(src) and not _is_url(dst) and _same_file(src, dst)):
        raise UserError(f"--from and --to are the same database ({src}): nothing to copy")
    if not _is_url(dst) and not Path(dst).exists():
        _check_output_file(dst, "--to")
    with MovementDatabase.open(src, readonly=True) as source, source.snapshot():
        ids = source.ids()
        with _new_database(dst), MovementDatabase(dst) as dest:
            result = dest.add_stream((source.get(i) for i in ids), batch_size=batch_size)
            total = len(dest)
    dup = (
        f", skipped {result.skipped_duplicates} already there" if result.skipped_duplicates else ""
    )
    click.echo(
        f"copied {len(result)} of {len(ids)} demonstrations from {src} to {dst}{dup}; "
        f"{dst} now holds {total}"
    )
