"""The reference options every command that takes a reference shares (simulate, batch, drive).

    --reference eight|circle|line|FILE.csv|FILE.parquet
    --period S, --amplitude-x M, --amplitude-y M, --center-x M, --center-y M   (eight)
    --radius M, --period S, --center-x M, --center-y M, --phase RAD              (circle)
    --start-x M, --start-y M, --velocity-x M/S, --velocity-y M/S                 (line)
    --waypoints "X,Y X,Y ..." --speed M/S                                        (waypoints)
    --speed M/S                                       (a waypoint file: columns x, y, no t)

A flag that does not apply to the chosen reference is refused (one line), as is a bad file
(`ismc.references.tabulated.from_file`).
"""
from __future__ import annotations

import argparse

from ismc.errors import ParameterError

__all__ = ["add_reference_options", "reference_from_args", "REFERENCE_FLAGS"]

#: flag -> (dest, field, the references it applies to)
REFERENCE_FLAGS = {
    "--period": ("ref_period", "period", ("eight", "circle")),
    "--amplitude-x": ("ref_amplitude_x", "amplitude_x", ("eight",)),
    "--amplitude-y": ("ref_amplitude_y", "amplitude_y", ("eight",)),
    "--center-x": ("ref_center_x", "center_x", ("eight", "circle")),
    "--center-y": ("ref_center_y", "center_y", ("eight", "circle")),
    "--radius": ("ref_radius", "radius", ("circle",)),
    "--phase": ("ref_phase", "phase", ("circle",)),
    "--start-x": ("ref_start_x", "start_x", ("line",)),
    "--start-y": ("ref_start_y", "start_y", ("line",)),
    "--velocity-x": ("ref_velocity_x", "velocity_x", ("line",)),
    "--velocity-y": ("ref_velocity_y", "velocity_y", ("line",)),
}

_UNITS = {"period": "S", "radius": "M", "phase": "RAD", "velocity_x": "M/S", "velocity_y": "M/S"}


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def add_reference_options(parser: argparse.ArgumentParser, *, default: str | None = "eight",
                          default_text: str | None = None) -> None:
    """Add --reference, the analytic references' parameters, --waypoints and --speed to
    `parser` (`reference_from_args` reads them)."""
    parser.add_argument("--reference", default=None, metavar="NAME|FILE",
                        help="trajectory of the output point: eight (eq. 30), circle, line, or a CSV/Parquet "
                             "file with columns t,x,y (samples) or x,y (waypoints, with --speed) (default: "
                             f"{default_text or default})")
    group = parser.add_argument_group("reference parameters (default: the reference's own)")
    for flag, (dest, field, names) in REFERENCE_FLAGS.items():
        group.add_argument(flag, dest=dest, type=_number, default=None, metavar=_UNITS.get(field, "M"),
                           help=f"{field} of the {' and '.join(names)} [{_UNITS.get(field, 'M').lower()}]")
    group.add_argument("--waypoints", default=None, metavar="'X,Y X,Y ...'",
                       help="track a spline through these points [m] (at rest at both ends), with --speed")
    group.add_argument("--speed", type=_number, default=None, metavar="M/S",
                       help="peak speed of --waypoints or of a waypoint file [m/s]; the time law slows down "
                            "where a wheel speed, acceleration or torque limit binds")
    parser.set_defaults(reference_default=default)


def _waypoints(text: str):
    points = []
    for k, item in enumerate(text.replace(";", " ").split()):
        parts = item.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            points.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise ParameterError(f"--waypoints point {k + 1} {item!r} must be X,Y in metres, e.g. "
                                 f"--waypoints '0,0 1,0 1,1'") from None
    return points


def reference_from_args(args, *, robot=None, torque_limit: float | None = None):
    """The reference the options of `add_reference_options` name (None: the command's default
    when nothing is given and its default is None). ParameterError (one line, naming the flag)
    for a flag that does not apply, a bad value or a bad file. robot / torque_limit: the limits
    the waypoints' time law keeps within (default: the Koala's, `tabulated.from_waypoints`)."""
    from ismc.references.trajectories import REFERENCES

    given = {flag: getattr(args, dest) for flag, (dest, _, _) in REFERENCE_FLAGS.items()
             if getattr(args, dest, None) is not None}
    limits = {k: v for k, v in (("robot", robot), ("torque_limit", torque_limit)) if v is not None}
    if args.waypoints is not None:
        if args.reference is not None:
            raise ParameterError("give either --reference or --waypoints, not both")
        if given:
            raise ParameterError(f"{next(iter(given))} does not apply to --waypoints (its options: --speed)")
        if args.speed is None:
            raise ParameterError("--waypoints needs --speed M/S, the peak speed of the path")
        from ismc.references.tabulated import from_waypoints
        try:
            return from_waypoints(_waypoints(args.waypoints), speed=args.speed, **limits)
        except ParameterError as exc:
            raise ParameterError(f"--waypoints: {exc}") from None
    name = args.reference if args.reference is not None else args.reference_default
    if name is None:
        if given or args.speed is not None:
            flag = next(iter(given)) if given else "--speed"
            raise ParameterError(f"{flag} needs --reference (eight, circle or line) or --waypoints")
        return None
    if name in REFERENCES:
        if args.speed is not None:
            raise ParameterError(f"--speed applies to --waypoints and waypoint files, not {name}")
        kw = {}
        for flag, value in given.items():
            _, field, names = REFERENCE_FLAGS[flag]
            if name not in names:
                raise ParameterError(f"{flag} applies to {' and '.join(names)}, not {name}")
            kw[field] = value
        try:
            return REFERENCES[name](**kw)
        except ParameterError as exc:
            field = exc.path[-1] if exc.path else None
            flag = next((f for f, (_, fl, _) in REFERENCE_FLAGS.items() if fl == field), None)
            if flag and exc.detail:
                raise ParameterError(f"{flag} {exc.detail}") from None
            raise
    if "." not in name and "/" not in name:
        raise ParameterError(f"--reference must be one of {', '.join(REFERENCES)} or a .csv/.parquet file, "
                             f"got {name!r}")
    if given:
        raise ParameterError(f"{next(iter(given))} does not apply to a reference file (its option: --speed, "
                             f"for waypoints)")
    from ismc.references.tabulated import from_file
    return from_file(name, speed=args.speed, **limits)


def describe(reference) -> str:
    """The reference as a command's first line says it: its name, or the table's source."""
    return getattr(reference, "source", None) or reference.name if reference.name == "table" else reference.name
