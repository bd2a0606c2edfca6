"""The ``fpca`` command line: an adapter from arguments and files to ``fpca`` calls and back to text/JSON.

One module per command group; each registers its subparser and turns argparse's Namespace into a frozen
dataclass of typed options before doing anything. A new command group is a module with a
``register(subparsers)`` function, added to :data:`COMMANDS`.

Every failure the user can cause ends as one line on stderr (``error: <file>, line N: <what>``, or
``error: --flag: <what>``) and exit status 2; an unexpected failure prints a short message (``--debug``
shows the traceback) and exits 1.
"""

from __future__ import annotations

import os

# One BLAS/OpenMP thread before any numerical library loads (numpy loads with ``fpca``, scipy later, the
# workers inherit it): the matrices are small, threads oversubscribe 2 cores, and plans stay bit-identical.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from collections.abc import Mapping, Sequence  # noqa: E402
from types import ModuleType  # noqa: E402

from fpca.errors import FpcaError, InputError  # noqa: E402
from service.cli import analyze, bag, data, demo, evaluate, fda, inspect, plan, remote, replay, serve, view  # noqa: E402

#: The command groups, in the order ``fpca --help`` lists them.
COMMANDS: tuple[ModuleType, ...] = (analyze, fda, demo, evaluate, plan, serve, remote, data, inspect, replay, view,
                                    bag)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fpca", description="Humanlike motion kernels from motion capture. The main job "
                                "is `fpca serve` (the service); `fpca demo` is the offline tour.")
    p.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", help="one of:")
    for command in COMMANDS:
        command.register(sub)
    for subparser in sub.choices.values():
        subparser.set_defaults(flags=_flag_names(subparser))
    return p


def _flag_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Field name -> the flag that sets it: by destination (``label`` -> ``--class``) and by the flag's own
    name (``class`` -> ``--class``, ``n_frames`` -> ``--n-frames``)."""
    names: dict[str, str] = {}
    for action in parser._actions:
        long = [o for o in action.option_strings if o.startswith("--")]
        if not long or action.dest == "help":
            continue
        names.setdefault(action.dest, long[0])
        for option in long:
            names.setdefault(option[2:].replace("-", "_"), option)
    return names


def error_message(exc: FpcaError, flags: Mapping[str, str]) -> str:
    """The one line of an error; a field a flag sets is named by the flag (``--class``, not ``field 'label'``)."""
    if isinstance(exc, InputError) and exc.field and exc.source is None and exc.line is None:
        flag = flags.get(exc.field)
        if flag is not None:
            return f"{flag}: {exc.reason}"
    return str(exc)


def _limit_blas_threads() -> None:
    """One BLAS/OpenMP thread: the matrices here are small, and threaded OpenBLAS makes each call ~8 ms slower."""
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        pass


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(plan.attach_pose_values(sys.argv[1:] if argv is None else argv))
    _limit_blas_threads()
    try:
        return int(args.run(args))
    except FpcaError as exc:
        print(f"error: {error_message(exc, args.flags)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback for users
        if args.debug:
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (run with --debug for details; please report it)",
              file=sys.stderr)
        return 1


__all__ = ["COMMANDS", "build_parser", "main"]
