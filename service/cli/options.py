"""What every command module shares: checks of option values, made at the boundary with the flag's name.

Each command module turns argparse's Namespace into a frozen dataclass of typed options right away; these
helpers raise the one-line errors (``--frame-rate must be > 0, got 0``) while doing so.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING, TypeVar

from fpca.errors import InputError

if TYPE_CHECKING:
    from fpca.io.arm import ArmSelection
    from service.recording import RecordingTarget

_N = TypeVar("_N", int, float)


def flag_error(flag: str, message: str) -> InputError:
    """An error about a command-line option, worded ``--flag: what is wrong``."""
    return InputError(f"{flag}: {message}")


def positive(value: _N, flag: str) -> _N:
    """``value`` if it is a finite number > 0, else an error naming ``flag``."""
    if not math.isfinite(value):
        raise InputError(f"{flag} must be a finite number > 0, got {value:g}")
    if not value > 0:
        raise InputError(f"{flag} must be > 0, got {value:g}")
    return value


def positive_or_none(value: _N | None, flag: str) -> _N | None:
    return None if value is None else positive(value, flag)


def non_negative(value: _N, flag: str) -> _N:
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"{flag} must be a finite number >= 0, got {value:g}")
    return value


def fraction(value: float | None, flag: str) -> float | None:
    """A fraction strictly between 0 and 1 (or None)."""
    if value is not None and not 0.0 < value < 1.0:
        raise InputError(f"{flag} must be between 0 and 1 (exclusive), got {value:g}")
    return value


def show_progress(requested: bool, machine_output: bool) -> bool:
    """Progress on stderr: when asked for, or by default on a terminal unless the output is JSON."""
    return requested or (not machine_output and sys.stderr.isatty())


def add_arm_options(parser: argparse.ArgumentParser) -> None:
    """``--arm``, ``--side`` and ``--unit``: which arm of a BVH recording, and its length unit."""
    parser.add_argument("--arm", metavar="SHOULDER,UPPER_ARM,FOREARM,HAND",
                        help="the arm's joints, or a preset (bandai, cmu, bandai-left, cmu-right, ...); "
                             "default: found by the skeleton (fpca inspect shows what it finds)")
    parser.add_argument("--side", choices=["right", "left"], default="right",
                        help="which arm (default right, as in the thesis; a left arm is mirrored)")
    parser.add_argument("--unit", choices=["mm", "cm", "m", "in"],
                        help="length unit of the recordings (default: detected from the arm's size)")


def arm_selection(ns: argparse.Namespace) -> ArmSelection:
    """The arm options of a command as the readers take them."""
    from fpca.io.arm import ArmSelection

    return ArmSelection(arm=ns.arm, side=ns.side, unit=ns.unit)


def add_recording_options(parser: argparse.ArgumentParser, what: str, default: str | None = None) -> None:
    """``--rerun PATH|URL`` and ``--spawn``: where the Rerun recording of ``what`` goes."""
    where = f" (default {default})" if default else ""
    parser.add_argument("--rerun", metavar="PATH|URL",
                        help=f"Rerun recording of {what}: an .rrd file to write{where}, or a viewer to stream to live "
                        "(rerun+http://HOST:PORT/proxy, e.g. `fpca view` or `rerun --serve-grpc`)")
    parser.add_argument("--spawn", action="store_true", help=f"stream the recording of {what} to a Rerun viewer "
                        "spawned for it (the native viewer; needs a display)")


def recording_target(where: str | None, spawn: bool) -> RecordingTarget | None:
    """The destination ``--rerun`` / ``--spawn`` name, checked (None when neither was given)."""
    if where is None and not spawn:
        return None
    from service.recording import RecordingTarget

    return RecordingTarget.parse(where, spawn)
