"""``tsmc-pin view``: watch a run in the browser (live Meshcat) or write it as one HTML file."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from typing import Any

from .. import viz
from .._text import printable
from ..errors import ModelError, ParameterError
from ..outputs import Output
from ..result import Result
from ..scenario import Scenario
from ._common import add_lock_argument, add_urdf_arguments, check_outputs, finite_float
from ._reference import add_reference_arguments, named, reference_table
from ._reference import given as reference_options_given

#: Suffixes an ``--html`` file may have.
HTML_SUFFIXES = (".html", ".htm")


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "view",
        help="watch a run in the browser, or write it as one self-contained HTML file",
        description="Show the arm following a run in Meshcat: the arm, its reference as a "
        "translucent ghost, and the end-effector paths (actual in red, desired in blue). "
        "Without --result the default run is simulated first (the paper's scenario, or the "
        "default reference on --urdf). With --html the replay is written to one HTML file "
        "that opens from disk with no server and no network, already playing; otherwise a "
        "Meshcat server is started on 127.0.0.1 only (or --zmq-url attaches to a running one), "
        "its URL printed, and the replay served until Ctrl-C.",
    )
    add_urdf_arguments(parser)
    add_lock_argument(parser)
    parser.add_argument(
        "--result",
        type=Path,
        default=None,
        metavar="FILE.npz",
        help="a run saved by 'simulate --save' or 'replicate --save' (default: simulate one)",
    )
    parser.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the replay as one self-contained HTML file instead of serving it",
    )
    parser.add_argument(
        "--open", action="store_true", help="open the page (or the file) in the web browser"
    )
    parser.add_argument(
        "--zmq-url",
        type=zmq_address,
        default=None,
        metavar="URL",
        help="attach to a running Meshcat server (tcp://127.0.0.1:PORT) instead of starting one",
    )
    parser.add_argument(
        "--speed",
        type=finite_float,
        default=1.0,
        metavar="X",
        help="playback speed factor (default: 1, real time)",
    )
    parser.add_argument(
        "--fps",
        type=finite_float,
        default=30.0,
        metavar="N",
        help="frames per second of the recorded replay (default: 30)",
    )
    add_reference_arguments(parser)
    parser.set_defaults(func=run)


def zmq_address(text: str) -> str:
    """argparse type of ``--zmq-url``: ``tcp://HOST:PORT`` or ``ipc://PATH``, checked here so
    that a typo is refused before anything is simulated (ZeroMQ would only fail at connect)."""
    import re

    match = re.fullmatch(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):([0-9]{1,5})", text)
    if match is not None and 1 <= int(match.group(2)) <= 65535:
        return text
    if re.fullmatch(r"ipc://[^\x00-\x1f]+", text):
        return text
    raise argparse.ArgumentTypeError(
        f"{text[:80]!r} is not a ZeroMQ address: expected tcp://HOST:PORT or ipc://PATH"
    )


def default_scenario(args: argparse.Namespace) -> Scenario:
    """The run ``view`` shows without ``--result``: the paper's scenario on the paper arm (no
    ``--urdf``, no ``--lock``), else the defaults of any arm on ``--urdf``."""
    paper = args.urdf is None and not args.lock
    return Scenario(
        urdf=args.urdf,
        package_dirs=tuple(args.package_dir),
        xacro_args=dict(args.xacro_arg),
        locked_joints=dict(args.lock),
        reference=reference_table(args),
        preset="paper" if paper else "arm",
    )


def load_model(args: argparse.Namespace) -> Any:
    """The arm to draw: ``--urdf`` (with ``--package-dir`` and ``--lock``) or the paper arm."""
    return default_scenario(args).load_model()


def default_setup(args: argparse.Namespace, model: Any) -> Any:
    """The default run (see :func:`default_scenario`) built on the loaded ``model``: a
    refused ``--reference`` option is named here, before anything is simulated."""
    try:
        return default_scenario(args).build(model)
    except ParameterError as err:
        raise named(err) from None


def default_run(args: argparse.Namespace, model: Any) -> Any:
    """Simulate the default run (see :func:`default_scenario`) on the loaded ``model``."""
    return default_setup(args, model).simulate(progress=1.0)


def _check_result(result: Any, model: Any, path: Path) -> None:

    if result.q.shape[1] != model.nq:
        raise ModelError(
            f"{path} holds a run with nq = {result.q.shape[1]}, the arm has nq = {model.nq}",
            hint="pass the --urdf (and --lock) the run was made with",
        )
    names = tuple(getattr(result, "joint_names", ()) or ())
    if names and names != tuple(model.joint_names):
        raise ModelError(
            f"{path} holds a run of the joints {', '.join(names)}, the arm has "
            f"{', '.join(model.joint_names)}",
            hint="pass the --urdf (and --lock) the run was made with",
        )


def run(args: argparse.Namespace) -> int:

    check_outputs(
        [Output.file("--html", args.html, suffixes=HTML_SUFFIXES)],
        inputs={"--urdf": args.urdf, "--result": args.result},
    )
    target = viz.check_output_path(args.html) if args.html is not None else None
    if args.result is not None and reference_options_given(args):
        raise ParameterError(
            "--result",
            str(args.result),
            f"no reference option beside it (got {', '.join(reference_options_given(args))}): "
            "the file holds the run",
        )
    table = reference_table(args)  # a bad option is refused before the arm is loaded
    model = load_model(args)
    # The meshes are checked and loaded once, here: a broken or oversized one is refused
    # before the run, and the scene is drawn from these.
    visuals = viz.load_visuals(model)
    replay = {"fps": args.fps, "speed": args.speed, "visuals": visuals}
    if args.result is not None:
        result = Result.load(args.result)
        _check_result(result, model, args.result)
        viz.check_replay(model, result.duration, **replay)
        where = printable(args.result)
    else:
        setup = default_setup(args, model)
        viz.check_replay(model, setup.options.duration, **replay)
        where = "the default run" if table is None else f"the {table['kind']} reference"
        print(f"Simulating {where} on {printable(args.urdf or 'the paper arm')}...", flush=True)
        result = setup.simulate(progress=1.0)
    trajectory = viz.Trajectory.from_result(result, model)
    options = {"fps": args.fps, "speed": args.speed}

    if target is not None:
        export = viz.export_trajectory_html(model, trajectory, target, visuals=visuals, **options)
        print(
            f"replay of {where} ({export.duration:g} s, {export.frames} frames) written to "
            f"{printable(export.path)} ({export.size / 1e6:.2f} MB)"
        )
        if args.open:
            import webbrowser

            webbrowser.open(export.path.resolve().as_uri(), new=2)
        return 0

    def stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        with viz.LiveViewer(model, zmq_url=args.zmq_url, visuals=visuals) as live:
            live.show(trajectory, **options)
            server = live.server
            owner = f"Meshcat server (pid {server.pid})" if server else "Meshcat server"
            print(f"{owner} serving the replay of {where} at", flush=True)
            print(live.url, flush=True)
            print("open it in a browser; press Ctrl-C to stop", flush=True)
            if args.open:
                live.open()
            try:
                while True:
                    time.sleep(3600)
            except KeyboardInterrupt:
                pass
        print("viewer stopped", file=sys.stderr)
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


# For the other subcommands: `--html FILE` on `simulate` and `replicate`.


def add_html_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--html FILE``: also write the run's replay as one self-contained HTML file."""
    parser.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="also write the run's replay (arm, reference ghost, tip paths) as one "
        "self-contained HTML file that opens from disk (see 'tsmc-pin view')",
    )


def check_html_visuals(path: Path | None, model: Any) -> viz.VisualGeometry | None:
    """Before a run whose replay goes to ``path`` (if given): refuse now what the page would
    refuse (a broken mesh, meshes beyond the bounds), and warn about what it will not draw.

    Returns:
        The loaded visuals, for :func:`write_html` and :func:`tsmc_pin.viz.check_replay`
        (so the meshes are checked once), or None without ``path``.

    Raises:
        MeshError: If a visual mesh of ``model``'s description is refused.
    """
    return viz.load_visuals(model) if path is not None else None


def write_html(
    path: Path | None, result: Any, model: Any, visuals: viz.VisualGeometry | None = None
) -> None:
    """Write ``result``'s replay to ``path`` (if given) and print where it went.

    Args:
        path: The ``--html`` argument, or None to do nothing.
        result: The :class:`~tsmc_pin.Result` of the run.
        model: The arm it ran on (the plant, or any model of the same URDF and locks).
        visuals: Its visual geometry, as :func:`check_html_visuals` loaded it (else loaded).

    Raises:
        OutputError: If ``path`` is a folder, lacks ``.html``, or cannot be written.
    """
    if path is None:
        return

    export = viz.export_result_html(result, model, viz.check_output_path(path), visuals=visuals)
    print(
        f"replay ({export.duration:g} s, {export.frames} frames) written to "
        f"{printable(export.path)} ({export.size / 1e6:.2f} MB)"
    )
