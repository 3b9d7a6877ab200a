"""The ``choreo`` command: a thin layer over the library.

Exit codes (the same for every subcommand):

    0  success; for ``validate``: no errors (and, with --strict, no warnings)
    1  ``validate`` found errors (or warnings with --strict)
    2  unusable input: a missing or malformed file, a bad argument; nothing written
    3  conflict: someone else wrote first, or holds the dataset lock; nothing written
    4  internal error (a bug): set CHOREO_DEBUG=1 to see the traceback
  130  interrupted
  141  the reader of stdout went away (``choreo validate DS | head -1``): stopped quietly
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

EXIT_OK, EXIT_FINDINGS, EXIT_INPUT, EXIT_CONFLICT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130
# Output into a closed pipe: 128 + SIGPIPE, what a shell reports for `cat`, `grep` or `yes` in the same place, so
# scripts under `set -o pipefail` see choreo as any other tool. Not the command's own code: its output was cut off,
# so a 0 would claim a result nobody received. (Python ignores SIGPIPE and raises BrokenPipeError instead; dying by
# the signal itself would also stop a command between its writes, so the runner catches the error.)
EXIT_CLOSED_PIPE = 141


def _err(msg: str) -> None:
    from choreo.dataset.store import printable

    print(printable(f"choreo: {msg}"), file=sys.stderr)


class _Escaping:
    """A text stream that escapes control characters (ESC, NUL, ...) before they reach the
    terminal: names and labels come from data, and data must not drive the terminal."""

    def __init__(self, inner):
        self._inner = inner

    def write(self, text: str) -> int:
        from choreo.dataset.store import printable

        return self._inner.write(printable(text))

    def __getattr__(self, name):
        return getattr(self._inner, name)


def cmd_demo(a: argparse.Namespace) -> int:
    from choreo.dataset.demo import build_demo

    ds = build_demo(Path(a.dst))
    print(f"wrote the demo dataset to {ds.root}")
    return EXIT_OK


def cmd_import(a: argparse.Namespace) -> int:
    from choreo.dataset.recipes.choreonet import import_release

    summary = import_release(
        Path(a.src),
        Path(a.dst),
        show_progress=sys.stderr.isatty(),
        decode_audio=not a.no_decode,
        follow_links=a.follow_links,
    )
    print(summary.as_text())
    return EXIT_OK


def cmd_export(a: argparse.Namespace) -> int:
    from choreo.dataset.recipes.choreonet import export_release
    from choreo.dataset.store import Dataset

    n = export_release(Dataset.open(a.ds), Path(a.out), copy_media=not a.no_media)
    print(f"wrote {n['dances']} dances, {n['clips']} clip rows and {n['media_files']} media files to {a.out}")
    return EXIT_OK


def cmd_validate(a: argparse.Namespace) -> int:
    from choreo.dataset.store import Dataset
    from choreo.dataset.validate import codes_table, summary_line, validate

    if a.list_codes:
        if a.format == "junit":
            raise _UsageError("--list-codes prints text or json, not junit")
        if a.format == "json":
            from choreo.dataset.validate import CODES

            print(json.dumps([{"code": c, "severity": sev, "meaning": m} for c, (sev, m) in CODES.items()], indent=2))
        else:
            print(codes_table())
        return EXIT_OK
    if not a.ds:
        raise _UsageError("validate needs a dataset directory")
    ds = Dataset.open(a.ds)
    report = validate(ds, check_files=not a.no_files, decode_audio=not a.no_decode, workers=a.workers)
    why = ds.refresh_card()  # a dataset received from elsewhere gets its card (README.md)
    if why:
        _err(f"note: the dataset card was not updated: {why}")
    if a.format == "json":
        print(json.dumps([f.as_dict() for f in report.findings], indent=2))
    elif a.format == "junit":
        from choreo.dataset.junit import junit_xml
        from choreo.dataset.records import TABLES

        print(
            junit_xml(report.findings, TABLES, strict=a.strict, elapsed_s=report.elapsed_s, name="choreo validate"),
            end="",
        )
    else:
        for f in report.findings:
            print(f.as_text())
        print(summary_line(report))
    return report.exit_code(strict=a.strict)


def cmd_card(a: argparse.Namespace) -> int:
    from choreo.dataset.store import Dataset

    ds = Dataset.open(a.ds)
    if a.title is not None or a.license is not None:
        ds.set_card(title=a.title, license=a.license)
    else:
        ds.write_card()
    print(ds.card_path)
    return EXIT_OK


def cmd_annotate(a: argparse.Namespace) -> int:
    from choreo.annotator.launch import launch

    return launch(Path(a.ds) if a.ds else None, port=a.port, address=a.address, headless=a.headless)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("choreo-toolkit")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


# Parts installed by extras: a command that needs one names the extra instead of failing inside.
OPTIONAL_MODULES = {
    "torch": "models",
    "safetensors": "models",
    "nltk": "models",
    "madmom": "models",
    "distributed": "models",
    "PIL": "models",
    "streamlit": "app",
}


class _UsageError(Exception):
    """A missing or contradictory argument (exit code 2)."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="choreo",
        description="Choreographic action unit (CAU) datasets: annotate, validate, import and export.",
        epilog="Exit codes: 0 ok, 1 validation errors, 2 unusable input, 3 conflict, 4 internal error.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("demo", help="write the built-in demo dataset")
    s.add_argument("dst", help="new directory")
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser("import-choreonet", help="import the ChoreoNet release into a dataset (safe to re-run)")
    s.add_argument("src", help="the release directory (choreography/, movement_interval.csv, music/, raw_c3d/)")
    s.add_argument("dst", help="dataset directory (created if absent)")
    s.add_argument("--no-decode", action="store_true", help="read audio headers only (faster; lengths not verified)")
    s.add_argument(
        "--follow-links",
        action="store_true",
        help="also read files that symbolic links in the release point at outside it",
    )
    s.set_defaults(func=cmd_import)

    s = sub.add_parser("export-choreonet", help="write a dataset in the ChoreoNet release layout")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("out", help="new directory")
    s.add_argument("--no-media", action="store_true", help="write JSON and CSV only, no music or C3D copies")
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("validate", help="check a dataset: schema, references, time, agreement, coverage, files")
    s.add_argument("ds", nargs="?", help="the dataset directory (not needed with --list-codes)")
    s.add_argument(
        "--format",
        choices=("text", "json", "junit"),
        default="text",
        help="junit: JUnit XML for CI, a test suite per table and a failed case per error (per warning too with "
        "--strict)",
    )
    s.add_argument("--strict", action="store_true", help="exit 1 on warnings too")
    s.add_argument("--no-files", action="store_true", help="skip the file checks (presence, checksums, decoding)")
    s.add_argument("--no-decode", action="store_true", help="check files but do not decode audio")
    s.add_argument("--workers", type=int, default=2, help="threads for file checks")
    s.add_argument("--list-codes", action="store_true", help="print the finding codes and exit")
    s.set_defaults(func=cmd_validate)

    s = sub.add_parser("card", help="write the dataset card README.md (Hugging Face layout); set its title or licence")
    s.add_argument("ds", help="the dataset directory")
    s.add_argument("--title", help="the dataset's title")
    s.add_argument("--license", help="SPDX licence identifier of the data, e.g. CC-BY-4.0")
    s.set_defaults(func=cmd_card)

    s = sub.add_parser("annotate", help="start the annotator app (the demo dataset when DS is not given)")
    s.add_argument("ds", nargs="?", help="the dataset directory (default: the built-in demo dataset)")
    s.add_argument("--port", type=int, default=8501)
    s.add_argument("--address", default="127.0.0.1", help="bind address (default: localhost only)")
    s.add_argument("--headless", action="store_true", help="do not open a browser")
    s.set_defaults(func=cmd_annotate)

    from choreo import cli_music

    cli_music.register(sub)

    from choreo import cli_models

    cli_models.register(sub)
    from choreo import cli_mocap

    cli_mocap.register(sub)
    from choreo import cli_agreement

    cli_agreement.register(sub)
    from choreo import cli_exchange

    cli_exchange.register(sub)
    from choreo import cli_dance_types

    cli_dance_types.register(sub)
    from choreo import cli_motion

    cli_motion.register(sub)
    from choreo import cli_users

    cli_users.register(sub)
    from choreo import cli_study

    cli_study.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``choreo ARGV``; the exit code."""
    try:
        rc = _main(argv)
        sys.stdout.flush()  # a closed pipe shows here, where it is handled, not in the interpreter's flush at exit
    except BrokenPipeError:  # from any command: a table, findings, a summary
        return _output_closed()
    return rc


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on bad usage, 0 on --help
        return int(exc.code or 0)
    from choreo.dataset.store import ConflictError, DatasetError

    stdout = sys.stdout
    sys.stdout = _Escaping(stdout)
    try:
        return args.func(args)
    except BrokenPipeError:
        raise  # not an error of the command: main handles it
    except ConflictError as exc:
        _err(f"conflict: {exc}")
        return EXIT_CONFLICT
    except DatasetError as exc:
        _err(f"error: {exc}")
        return EXIT_INPUT
    except _UsageError as exc:
        _err(f"error: {exc}")
        return EXIT_INPUT
    except KeyboardInterrupt:
        _err("interrupted; nothing half-written was kept")
        return EXIT_INTERRUPTED
    except ModuleNotFoundError as exc:
        extra = OPTIONAL_MODULES.get((exc.name or "").split(".")[0])
        if extra is None:
            if os.environ.get("CHOREO_DEBUG"):
                raise
            _err(f"internal error: {exc} (set CHOREO_DEBUG=1 for the traceback)")
            return EXIT_INTERNAL
        _err(
            f"error: 'choreo {args.command}' needs {exc.name}, which the [{extra}] extra installs: pip install "
            f"'choreo-toolkit[{extra}]'"
        )
        return EXIT_INPUT
    except OSError as exc:
        if exc.filename is None or os.environ.get("CHOREO_DEBUG"):  # not about a path the user gave: a bug
            return _internal(exc)
        _err(f"error: {_path_problem(exc)}; nothing written there")
        return EXIT_INPUT
    except Exception as exc:
        return _internal(exc)
    finally:
        sys.stdout = stdout


def _output_closed() -> int:
    """The reader of stdout went away: stop without a word (there is nobody to tell), exit 141.

    The Python documentation's recipe (signal module, "Note on SIGPIPE"): stdout's descriptor is pointed at
    /dev/null, so what is still buffered, flushed at exit, goes nowhere instead of raising BrokenPipeError again.
    """
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no descriptor (stdout replaced by a test's buffer)
        fd = None
    if fd is not None:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)
    return EXIT_CLOSED_PIPE


def _internal(exc: BaseException) -> int:
    if os.environ.get("CHOREO_DEBUG"):
        raise exc
    _err(f"internal error: {type(exc).__name__}: {exc} (set CHOREO_DEBUG=1 for the traceback)")
    return EXIT_INTERNAL


def _path_problem(exc: OSError) -> str:
    """A path that cannot be read or written, said as the user would fix it (an output under a file, say)."""
    path = exc.filename2 or exc.filename  # a failed move of a finished temporary file names its destination second
    if isinstance(exc, IsADirectoryError):
        return f"{path}: is a folder; give a file name"
    if isinstance(exc, (NotADirectoryError, FileExistsError)) and Path(path).is_file():
        return f"{path}: is a file, where a folder is needed"
    if isinstance(exc, PermissionError):
        return f"{path}: permission denied"
    if isinstance(exc, FileNotFoundError):
        return f"{path}: no such file or folder"
    return f"{path}: {exc.strerror or exc}"


def run() -> None:
    """The console entry point: ``main``, then exit without the interpreter's teardown.

    Arrow's native thread pool can abort the process while it is torn down at exit
    (``terminate called without an active exception``, exit -6, apache/arrow#34314), turning
    a finished command into a failure. Every write is committed before ``main`` returns, so
    the teardown has nothing left to do: flush the streams and the logs, then ``os._exit``.
    """
    import logging

    rc = main()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said on it
            pass
    os._exit(rc)


if __name__ == "__main__":
    sys.exit(main())
