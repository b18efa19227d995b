"""``tsmc-pin simulate``: one closed-loop run on the paper arm or any URDF arm."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from .._text import printable
from .._validation import check_range
from ..controllers import CONTROLLERS, all_gains
from ..descriptions.resources import PAPER_URDF
from ..errors import ParameterError, RunInterrupted, SimulationDiverged
from ..fileio import write_json
from ..outputs import Output, describe
from ..plots import figure_paths, plot_result
from ..result import Result
from ..scenario import Run, Scenario, load_scenario, renamed
from ..scenario.plant import ENGINES, PlantSpec
from ..simulation import MujocoPlant
from ..simulation.integrators import SCHEMES
from ..simulation.mujoco_plant import CONTACTS
from ..viz import check_replay
from ._common import (
    add_allow_dir_argument,
    add_gain_arguments,
    add_lock_argument,
    add_urdf_arguments,
    check_outputs,
    file_states,
    finite_float,
    format_table,
    gains_from_args,
    handled,
    interrupted_by,
    interrupted_status,
    nonnegative_int,
    stopped_by,
    vector,
)
from ._reference import add_reference_arguments, named, reference_files, reference_table
from ._reference import given as reference_options_given
from .view import HTML_SUFFIXES, add_html_argument, check_html_visuals, write_html


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a controller on the paper arm or any URDF arm",
        description="Run one closed-loop simulation and print IAE, RMS error, the final error "
        "and the peak torque per joint. Without --urdf it is the paper's arm and scenario "
        "(q_d = 0.2 + 2 sin 2t, masses +10 %, noise 1e-4, q0 = v0 = 0, 10 s); with --urdf the "
        "plant is Pinocchio on that URDF and the reference a sinusoid per joint inside its "
        "limits. Every setting can be changed.",
    )
    add_urdf_arguments(parser)
    parser.add_argument(
        "--config",
        type=str,
        default=None,
        metavar="FILE.toml",
        help="run the scenario of a TOML file (URDF, locked joints, reference, gains, "
        "uncertainty, duration; see examples/panda_like_gripper.toml); only the output "
        "options go with it",
    )
    add_allow_dir_argument(parser)
    add_lock_argument(parser)
    parser.add_argument(
        "--controller",
        choices=tuple(CONTROLLERS),
        default="tsmc",
        help="tsmc (eq. 16), tsmc-discontinuous (eq. 14) or ctc (computed "
        "torque PD); default: tsmc",
    )
    parser.add_argument(
        "--law",
        choices=("derived", "printed"),
        default="derived",
        help="form of the |ė| term of the TSM laws (default: derived)",
    )
    parser.add_argument(
        "--model",
        choices=("closed-form", "pinocchio"),
        default=None,
        help="controller model: closed-form (paper arm only; its default) or pinocchio",
    )
    parser.add_argument(
        "--duration",
        type=finite_float,
        default=None,
        metavar="S",
        help="simulated time in s (default: 10 on the paper arm, 5 on a URDF)",
    )
    parser.add_argument(
        "--dt",
        type=finite_float,
        default=1e-3,
        metavar="S",
        help="fixed step and control period in s (default: 0.001)",
    )
    parser.add_argument(
        "--integrator",
        choices=tuple(SCHEMES),
        default="rk4",
        help="plant integrator: rk4 (default), euler (semi-implicit) or ode3 (Bogacki-Shampine, "
        "Simulink's ode3; not on MuJoCo); implicit and implicitfast are MuJoCo's (--plant mujoco)",
    )
    parser.add_argument(
        "--mass-scale",
        nargs="+",
        default=None,
        metavar="F",
        help="plant link-mass factors: one, one per link, or a percentage "
        "like 10%% drawn per link (default: 1.1 on the paper arm, 1 on a URDF)",
    )
    parser.add_argument(
        "--noise",
        type=finite_float,
        default=None,
        metavar="N",
        help="uniform measurement noise half-width on q and q̇ (default: 1e-4 "
        "on the paper arm, 0 on a URDF)",
    )
    parser.add_argument(
        "--control",
        choices=("zoh", "continuous"),
        default="zoh",
        help="zoh: torque held over each step (default); continuous: re-evaluated at every "
        "RK4 stage, like a continuous Simulink block",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        metavar="S",
        help="seed of the noise and of random mass factors (default: 0)",
    )
    parser.add_argument(
        "--q0",
        type=finite_float,
        nargs="+",
        default=None,
        metavar="X",
        help="initial joint positions, one or per joint (default: the reference's start; "
        "0 on the paper arm with its sinusoid)",
    )
    parser.add_argument(
        "--v0",
        type=finite_float,
        nargs="+",
        default=None,
        metavar="V",
        help="initial joint speeds, one or per joint",
    )
    parser.add_argument(
        "--torque-limit",
        nargs="+",
        default=None,
        metavar="N_M",
        help="clip |τ| to these limits (one, per joint, or 'urdf' for the URDF's effort limits)",
    )
    add_plant_arguments(parser)
    add_gain_arguments(parser)
    add_reference_arguments(parser)
    parser.add_argument(
        "--json",
        default=None,
        metavar="FILE.json",
        help="write the metrics as JSON ('-': to standard output, the report then goes to "
        "standard error)",
    )
    parser.add_argument(
        "--plots", default=None, metavar="DIR", help="write the figures (PNG) into DIR"
    )
    parser.add_argument(
        "--save",
        default=None,
        metavar="FILE.npz",
        help="save the arrays (.npz, and a .json summary beside it); a run "
        "that diverges saves its partial result",
    )
    add_html_argument(parser)
    parser.set_defaults(func=run)


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--plant`` and the MuJoCo plant's options (``[plant]`` of a scenario file)."""
    group = parser.add_argument_group(
        "plant (what the controller's model leaves out; --plant mujoco, docs/mujoco_plant.md)"
    )
    group.add_argument(
        "--plant",
        choices=ENGINES,
        default="pinocchio",
        help="the engine that simulates the arm: pinocchio (ABA, default) or mujoco "
        '(pip install "tsmc_pin[mujoco]"); with none of the options below, MuJoCo is the '
        "same arm to round-off",
    )
    for option, what in (
        ("damping", "viscous damping added per joint [N m s/rad]"),
        ("friction", "Coulomb friction added per joint [N m] (MuJoCo's frictionloss)"),
        ("armature", "rotor inertia added to each joint's diagonal of M [kg m^2]"),
    ):
        group.add_argument(
            f"--{option}",
            nargs="+",
            default=None,
            metavar="X",
            help=f"{what}: one for all, one per joint, or JOINT=X pairs",
        )
    group.add_argument(
        "--actuator-limit",
        nargs="+",
        default=None,
        metavar="N_M",
        help="the plant's motors clamp the torque at these (one, per joint, JOINT=X pairs, or "
        "'urdf' for the efforts); the controller does not know it",
    )
    group.add_argument(
        "--plant-description",
        action="store_true",
        help="also apply the description's own damping and friction (URDF <dynamics>) and, "
        "without --actuator-limit, its efforts as actuator limits",
    )
    group.add_argument(
        "--contacts",
        nargs="+",
        choices=CONTACTS,
        default=None,
        help="simulate contacts: floor (a plane at --floor-height) and/or self (links with "
        "one another); none by default",
    )
    group.add_argument(
        "--floor-height",
        type=finite_float,
        default=None,
        metavar="Z",
        help="height of the floor plane in m, in the base frame (default: 0)",
    )
    group.add_argument(
        "--joint-limits",
        action="store_true",
        help="enforce the description's position limits (MuJoCo limit constraints)",
    )
    group.add_argument(
        "--held-inputs",
        action="store_true",
        help="hold the disturbance over each step instead of writing it at each RK4 stage "
        "(faster; refuses --control continuous)",
    )


#: The MuJoCo plant's options on the command line: argparse name -> ``[plant]`` key.
PLANT_OPTIONS: dict[str, str] = {
    "damping": "damping",
    "friction": "friction",
    "armature": "armature",
    "actuator_limit": "actuator_limits",
    "plant_description": "description",
    "contacts": "contacts",
    "floor_height": "floor_height",
    "joint_limits": "joint_limits",
    "held_inputs": "stage_inputs",
}


def _per_joint(option: str, tokens: list[str], also: str = "") -> Any:
    """Numbers (one, or one per joint) or ``JOINT=X`` pairs of a ``nargs="+"`` option."""
    allowed = f"numbers (one, or one per joint) or JOINT=X pairs{also}"
    try:
        if all("=" in token for token in tokens):
            pairs = [token.split("=", 1) for token in tokens]
            named = {name: float(value) for name, value in pairs}
            if len(named) != len(pairs) or "" in named:
                raise ValueError
            return named
        return vector([float(token) for token in tokens])
    except ValueError:
        raise ParameterError(option, tokens, allowed) from None


def plant_from_args(args: argparse.Namespace) -> PlantSpec:
    """The plant the options describe.

    Raises:
        ParameterError: For a MuJoCo option without ``--plant mujoco``, or a refused value
            (named by its option).
    """
    given = [
        n for n in PLANT_OPTIONS if getattr(args, n) is not None and getattr(args, n) is not False
    ]
    if args.plant != "mujoco":
        if given:
            options = ", ".join(f"--{name.replace('_', '-')}" for name in given)
            raise ParameterError("--plant", args.plant, f"mujoco for {options}")
        return PlantSpec()
    table: dict[str, Any] = {"engine": "mujoco"}
    for name in ("damping", "friction", "armature"):
        if getattr(args, name) is not None:
            table[name] = _per_joint(f"--{name}", getattr(args, name))
    if args.actuator_limit is not None:
        limits = args.actuator_limit
        table["actuator_limits"] = (
            "urdf" if limits == ["urdf"] else _per_joint("--actuator-limit", limits, " or 'urdf'")
        )
    if args.contacts is not None:
        table["contacts"] = tuple(args.contacts)
    if args.floor_height is not None:
        table["floor_height"] = args.floor_height
    table["description"] = bool(args.plant_description)
    table["joint_limits"] = bool(args.joint_limits)
    table["stage_inputs"] = not args.held_inputs
    try:
        return PlantSpec.from_value(table)
    except ParameterError as err:
        raise renamed(err, OPTION_NAMES) from None


#: How the messages name the scenario's fields that are options of their own here (the
#: others keep the names the library gives them, as the API's messages do).
OPTION_NAMES: dict[str, str] = {
    "controller_model": "--model",
    "xacro_args": "--xacro-arg",
    **{key: f"--{name.replace('_', '-')}" for name, key in PLANT_OPTIONS.items()},
    "plant engine": "--plant",
}


def _mass_scale(spec: list[str] | None) -> Any:
    return None if spec is None else ",".join(spec)


def _torque_limits(spec: list[str] | None, nv: int | None = None) -> Any:
    if spec is None:
        return None
    if spec == ["urdf"]:
        return "urdf"
    try:
        values = [float(x) for x in spec]
    except ValueError:
        raise ParameterError("--torque-limit", spec, "numbers > 0 or 'urdf'") from None
    limits = vector(values)
    check_range("--torque-limit", limits, np.size(limits), low=0.0)  # 0: an arm that cannot move
    return limits


#: Options that describe the run, with their defaults: --config replaces them all.
RUN_OPTION_DEFAULTS: dict[str, Any] = {
    "urdf": None,
    "package_dir": [],
    "xacro_arg": [],
    "lock": [],
    "controller": "tsmc",
    "law": "derived",
    "model": None,
    "duration": None,
    "dt": 1e-3,
    "integrator": "rk4",
    "mass_scale": None,
    "noise": None,
    "control": "zoh",
    "seed": 0,
    "q0": None,
    "v0": None,
    "torque_limit": None,
    "plant": "pinocchio",
    **{
        name: False if name in ("plant_description", "joint_limits", "held_inputs") else None
        for name in PLANT_OPTIONS
    },
    **{gain.name: None for gain in all_gains()},
}


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The run the options describe (or the ``--config`` file's, with no run option beside it).

    Without ``--urdf`` it is the paper's arm and scenario (preset ``"paper"``); with it, any
    arm's defaults (preset ``"arm"``).

    Raises:
        ParameterError: For a run option beside ``--config``, a gain the controller does not
            take, or a refused value (named by its option).
    """
    if args.config:
        extra = [
            f"--{name.replace('_', '-')}"
            for name, default in RUN_OPTION_DEFAULTS.items()
            if getattr(args, name) != default
        ] + reference_options_given(args)
        if extra:
            raise ParameterError(
                "--config",
                args.config,
                f"no run options beside it (got {', '.join(extra)}): put them in the file",
            )
        return load_scenario(args.config, allowed_dirs=args.allow_dir)
    if args.allow_dir:
        raise ParameterError("--allow-dir", args.allow_dir[0], "--config beside it")
    try:
        reference = reference_table(args)
        return Scenario(
            urdf=args.urdf,
            package_dirs=tuple(args.package_dir),
            xacro_args=dict(args.xacro_arg),
            locked_joints=dict(args.lock),
            controller=args.controller,
            law=args.law,
            gains=gains_from_args(args, args.controller),
            controller_model=args.model,
            reference=reference,
            duration=args.duration,
            dt=args.dt,
            integrator=args.integrator,
            control=args.control,
            torque_limits=_torque_limits(args.torque_limit),
            torque_check="warn",
            q0=vector(args.q0),
            v0=vector(args.v0),
            mass_scale=_mass_scale(args.mass_scale),
            noise=args.noise,
            seed=args.seed,
            preset="paper" if args.urdf is None else "arm",
            plant=plant_from_args(args),
        )
    except ParameterError as err:
        raise renamed(err, OPTION_NAMES) from None


def build_run(args: argparse.Namespace, scenario: Scenario | None = None) -> Run:
    """The :class:`~tsmc_pin.scenario.Run` of the command line (see :func:`scenario_from_args`;
    or ``scenario``, already made from it); what the torque limits will clip is printed as a
    warning."""
    if scenario is None:
        scenario = scenario_from_args(args)
    try:
        built = scenario.build()
    except ParameterError as err:
        if args.config:
            raise
        raise named(renamed(err, OPTION_NAMES)) from None
    for warning in built.warnings:
        print(f"warning: {printable(warning)}", file=sys.stderr)
    return built


def check_run_outputs(args: argparse.Namespace, urdf: Any, reference: Any = None) -> dict[str, Any]:
    """The pre-flight check of ``--json``, ``--save``, ``--plots`` and ``--html`` (simulate and
    replicate): every file they would write, before the run; none may be an input (the
    ``--config`` file, the URDF, the files ``reference``'s table reads)."""

    figures = [path.name for path in figure_paths(".")]
    return check_outputs(
        [
            Output.file("--json", args.json, suffixes=(".json",), stream=True),
            Output.unit("--save", args.save, Result.files(args.save) if args.save else ()),
            Output.directory("--plots", args.plots, figures),
            Output.file("--html", args.html, suffixes=HTML_SUFFIXES),
        ],
        inputs={
            "--config": getattr(args, "config", None),
            "the URDF": urdf,
            **reference_files(reference),
        },
    )


def save_partial(result: Any, path: str, t: float | None) -> int:
    """Save the partial result of an interrupted run; a second interrupt says what is lost."""

    files = list(Result.files(path))
    before = file_states(files)
    received = handled()
    try:
        saved = result.save(path)
    except BaseException as error:
        if not interrupted_by(error, received):
            raise
        if file_states(files) == before:
            what = f"while saving: the partial result is lost ({printable(files[0])} is as it was)"
        else:
            what = f"after saving: the partial result was saved to {printable(files[0])}"
        print(f"tsmc-pin: interrupted again {what}", file=sys.stderr)
        return interrupted_status()
    print(
        f"tsmc-pin: {stopped_by()}"
        + ("" if t is None else f" at t = {t:.6g} s")
        + f"; partial result saved to {printable(saved)}",
        file=sys.stderr,
    )
    return interrupted_status()


def task_space_table(task: dict[str, Any]) -> str:
    """The frame's errors of a task-space run (:meth:`Result.task_space_summary`) as a table:
    the position in [m] (IAE in [m s]), the orientation in [rad] ("free": not tracked)."""
    rows = []
    for name in ("position", "orientation"):
        values = [task[f"{name}_{key}"] for key in ("iae", "rms", "max", "max_final")]
        label = name if any(v is not None for v in values) else f"{name} (free)"
        rows.append((label, *values))
    return format_table(
        [f"tool {task['frame']}", "IAE [m s, rad s]", "RMS [m, rad]", "max [m, rad]",
         "max last s"], rows,
    )  # fmt: skip


def _plant_name(setup: Run) -> str:
    """The plant in the report's first line: ``Pinocchio``, or MuJoCo and what it adds."""
    plant = setup.plant
    if not isinstance(plant, MujocoPlant):
        return "Pinocchio"
    added = [
        name
        for name, values in (
            ("damping", plant.damping),
            ("friction", plant.friction),
            ("armature", plant.armature),
        )
        if np.any(values)
    ]
    if np.any(np.isfinite(plant.actuator_limits)):
        added.append("actuator limits")
    if plant.options.contacts:
        added.append("contacts (" + ", ".join(plant.options.contacts) + ")")
    if plant.options.joint_limits:
        added.append("joint limits")
    return f"MuJoCo {plant.mujoco_version}" + (f" with {', '.join(added)}" if added else "")


def run(args: argparse.Namespace) -> int:

    scenario = scenario_from_args(args)  # the options and the file's values, nothing loaded
    outputs = check_run_outputs(args, scenario.urdf or PAPER_URDF, scenario.reference)
    setup = build_run(args, scenario)
    plant, controller = setup.plant_model, setup.controller
    visuals = check_html_visuals(args.html, plant)
    kwargs = setup.kwargs
    if args.html is not None:  # the replay's size, before the run
        check_replay(plant, kwargs["duration"], visuals=visuals)
    where = printable(args.config or args.urdf or "the paper arm")
    print(
        f"Simulating {controller.name} ({controller.parameters()}) on {where}: "
        f"{plant.nv} DOF, {kwargs['duration']:g} s at dt = {kwargs['dt']:g} s, "
        f"controller model {setup.controller_model}, plant {_plant_name(setup)}"
    )
    started = time.perf_counter()
    try:
        result = setup.simulate(progress=1.0)
    except SimulationDiverged as err:
        print(
            f"the run diverged at t = {err.t:.6g} s"
            + (f" (joint {printable(err.joint)})" if err.joint else "")
            + f": {printable(err.reason)}",
            file=sys.stderr,
        )
        if args.save and err.result is not None:
            path = err.result.save(args.save)
            print(
                f"partial result up to t = {err.result.t[-1]:.6g} s saved to {printable(path)}",
                file=sys.stderr,
            )
        if args.html and err.result is not None and len(err.result.t) > 1:
            write_html(args.html, err.result, plant, visuals)
        raise
    except RunInterrupted as stop:  # Ctrl-C or SIGTERM: save what was done, exit 130 or 143
        if args.save and stop.result is not None:
            return save_partial(stop.result, args.save, stop.t)
        raise
    elapsed = time.perf_counter() - started
    summary = result.summary()
    print()
    print(
        format_table(
            ["joint", "IAE [rad s]", "RMS e [rad]", "max |e| last s", "max |τ|"],
            [
                (name, a, b, c, d)
                for name, a, b, c, d in zip(
                    result.joint_names,
                    summary["iae"],
                    summary["rms_error"],
                    summary["max_abs_error_final"],
                    summary["torque_max"],
                )
            ],
        )
    )
    task = summary["task_space"]
    if task is not None:
        print()
        print(task_space_table(task))
    loop = result.metadata["wall_time"]
    print(
        f"\nsimulated in {elapsed:.3f} s (loop {loop:.3f} s, "
        f"{1e6 * loop / result.metadata['steps']:.1f} us per step)"
    )
    if result.metadata.get("clipped"):
        print(
            "torque limits reached: share of steps per joint "
            + ", ".join(f"{x:.3f}" for x in result.metadata["clipped_fraction"])
        )
    if args.save:
        print(f"run saved to {printable(result.save(args.save))}")
    if args.plots:
        paths = plot_result(result, args.plots)
        print(f"figures written: {', '.join(printable(p) for p in paths)}")
    write_html(args.html, result, plant, visuals)
    if args.json:
        write_json(
            outputs["--json"],
            {
                **summary,
                "controller": controller.describe(),
                "model": setup.controller_model,
                "mass_scale": setup.mass_scale,
                "settings": {k: v for k, v in kwargs.items() if k != "torque_limits"},
                "torque_limits": kwargs["torque_limits"],
                "wall_time": elapsed,
                "metadata": result.metadata,
            },
        )
        print(f"metrics written to {describe(outputs['--json'])}")
    return 0
