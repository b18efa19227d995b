"""A simulation scenario in one TOML file: the arm, locks, reference, gains, uncertainty, run.

A user's experiment on their own arm is one file they can commit::

    [model]
    urdf = "demo_arm_description/urdf/panda_like_hand.urdf"   # relative to this file
    package_dirs = []                  # folders holding the packages of package:// meshes
    # xacro_args = { arm_id = "fr3" }  # a .xacro file's <xacro:arg> values (NAME:=VALUE)
    locked_joints = { panda_finger_joint1 = 0.02 }            # mimic joints follow

    [controller]
    name = "tsmc"                      # tsmc, tsmc-discontinuous or ctc
    law = "derived"
    k1 = 300.0                         # any gain left out takes its default

    [reference]                        # leave the table out for the default reference;
    # kind = "point-to-point"          # or a kind and its keys (docs/references.md)
    offset = [0.0, 0.0, 0.0, -1.5, 0.0, 1.8, 0.0]
    amplitude = 0.3
    omega = 1.0
    phase = 0.0
    limits = "refuse"                  # or "clip": shrink to the joint limits, with a warning

    [simulation]
    duration = 5.0
    dt = 0.001
    integrator = "rk4"
    control = "zoh"                    # or "continuous" (re-evaluated at every RK4 stage)
    torque_limits = "urdf"             # or a number, or one per joint; leave out for none
    # q0 = [...]; v0 = [...]           # default: the reference's start

    [uncertainty]
    mass_scale = "10%"                 # one factor, one per link, {link = factor}, or "p%"
    noise = 1e-4
    seed = 0

    [plant]                            # leave out for Pinocchio's ABA (see scenario.plant)
    engine = "mujoco"
    damping = 0.5                      # one, per joint, or { joint = value }
    contacts = ["floor"]

The tables and keys follow those of ``tsmc-pin sweep --config`` where they mean the same. A
file is untrusted input: it is read by :func:`tsmc_pin.fileio.read_toml` (a regular file, size
capped) and checked against a JSON Schema (:mod:`tsmc_pin.schema`: booleans and strings are not
numbers, unknown tables and keys are refused) before it becomes a
:class:`~tsmc_pin.scenario.Scenario` (preset ``"arm"``: values left out take the defaults of
any arm, also on the paper's arm when ``urdf`` is left out).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import InitVar, dataclass
from pathlib import Path
from typing import Any

from .. import schema
from ..controllers import all_gains
from ..errors import ParameterError
from ..fileio import read_toml
from ..references import reference_spec
from .folders import FileFolders
from .plant import PLANT_FIELD_NAMES, PLANT_TABLE
from .spec import Run, Scenario, renamed

#: A table's keys as ``key -> (field, type)`` (see :mod:`tsmc_pin.schema`).
Keys = dict[str, tuple[str, dict[str, Any]]]
#: The ``[model]`` keys that name the description, shared with sweep files.
DESCRIPTION_KEYS: Keys = {
    "urdf": ("urdf", schema.PATH),
    "package_dirs": ("package_dirs", schema.PATHS),
    "xacro_args": ("xacro_args", schema.NAMED_VALUES),
    "locked_joints": ("locked_joints", schema.NAMED_NUMBERS),
}
#: The ``[controller]`` keys besides its gains, shared with sweep files.
CONTROLLER_KEYS: Keys = {"name": ("controller", schema.STRING), "law": ("law", schema.STRING)}
#: The keys of a sinusoid ``[reference]``, shared with sweep files.
SINUSOID_TABLE: Keys = {
    key: (key, schema.NUMBERS) for key in ("offset", "amplitude", "omega", "phase")
}

#: Keys of each table, as ``key -> (Scenario field, type)`` (see :mod:`tsmc_pin.schema`).
TABLES: dict[str, Keys] = {
    "model": dict(DESCRIPTION_KEYS),
    "controller": dict(CONTROLLER_KEYS),
    "reference": {**SINUSOID_TABLE, "limits": ("reference_limits", schema.STRING)},
    "simulation": {
        "duration": ("duration", schema.NUMBER),
        "dt": ("dt", schema.NUMBER),
        "integrator": ("integrator", schema.STRING),
        "control": ("control", schema.STRING),
        "torque_limits": (
            "torque_limits",
            schema.one_of(
                "'urdf', a number or one number per joint", schema.STRING, schema.NUMBERS
            ),
        ),
        "q0": ("q0", schema.NUMBERS),
        "v0": ("v0", schema.NUMBERS),
        "check_torques": ("check_torques", schema.BOOLEAN),
    },
    "uncertainty": {
        "mass_scale": (
            "mass_scale",
            schema.one_of(
                "a factor, one per link, a table of link = factor, or a percentage like '10%'",
                schema.NUMBERS,
                schema.NAMED_NUMBERS,
                schema.STRING,
            ),
        ),
        "noise": ("noise", schema.NUMBER),
        "seed": ("seed", schema.INTEGER),
    },
}
_REFERENCE_KEYS = tuple(SINUSOID_TABLE)
#: How the messages name each field: its table and key.
FIELD_NAMES: dict[str, str] = {
    field: f"[{table}] {key}" for table, keys in TABLES.items() for key, (field, _) in keys.items()
} | {
    "controller": "[controller] name",
    "gain": "[controller] gain",
    "reference key": "[reference] key",
    "reference": "[reference]",
    "locked joint": "[model] locked_joints",
    **PLANT_FIELD_NAMES,
}


def _schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (:mod:`tsmc_pin.schema`)."""
    tables = {t: {k: kind for k, (_, kind) in keys.items()} for t, keys in TABLES.items()}
    tables["controller"].update({gain.name: schema.NUMBERS for gain in all_gains()})
    tables["plant"] = PLANT_TABLE
    return schema.table_schema(tables)


@dataclass(frozen=True)
class ScenarioConfig(Scenario):
    """A :class:`~tsmc_pin.scenario.Scenario` as a scenario file gives it (see the module
    docstring): values left out take the defaults of any arm.

    ``check_torques`` (the file's key) sets :attr:`torque_check`: True refuses a reference
    that needs more torque than the limits, False does not check.
    """

    check_torques: InitVar[bool | None] = None

    def __post_init__(self, check_torques: bool | None) -> None:
        if check_torques is not None:
            if not isinstance(check_torques, bool):
                raise ParameterError("[simulation] check_torques", check_torques, "true or false")
            object.__setattr__(self, "torque_check", "refuse" if check_torques else "off")
        try:
            super().__post_init__()
        except ParameterError as err:
            raise renamed(err, FIELD_NAMES) from None

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        base_dir: str | Path | None = None,
        *,
        folders: FileFolders | None = None,
    ) -> ScenarioConfig:
        """Build a scenario from the tables of a parsed TOML document.

        Args:
            data: The document.
            base_dir: Folder that relative ``urdf``, ``package_dirs`` and ``[reference]``
                paths are relative to (not checked: the caller wrote the values).
            folders: Instead of ``base_dir``, where the paths may lie (a file's folders, see
                :mod:`tsmc_pin.scenario.folders`).

        Raises:
            ParameterError: If a table or key is unknown, a value has the wrong type (see
                :mod:`tsmc_pin.schema`) or is refused, or a path lies outside ``folders``.
        """
        if folders is None:
            folders = FileFolders(Path(base_dir) if base_dir is not None else None)
        kind_table = reference_kind_table(data.get("reference"), folders)
        if kind_table is not None:  # checked by the registry's parameter specs when built
            data = {table: content for table, content in data.items() if table != "reference"}
        schema.validate(data, _schema())
        kwargs: dict[str, Any] = {}
        gains: dict[str, Any] = {}
        reference: dict[str, Any] = {}
        for table, content in data.items():
            if table == "plant":
                kwargs["plant"] = dict(content)
                continue
            for key, value in content.items():
                if table == "controller" and key not in TABLES["controller"]:
                    gains[key] = value
                elif table == "reference" and key in _REFERENCE_KEYS:
                    reference[key] = value
                else:
                    kwargs[TABLES[table][key][0]] = value
        if kwargs.get("urdf") is not None:
            kwargs["urdf"] = folders.resolve("[model] urdf", kwargs["urdf"])
        if "package_dirs" in kwargs:
            dirs = kwargs["package_dirs"]
            dirs = [dirs] if isinstance(dirs, str) else dirs
            kwargs["package_dirs"] = tuple(folders.resolve("[model] package_dirs", d) for d in dirs)
        if gains:
            kwargs["gains"] = gains
        if reference:
            kwargs["reference"] = reference
        if kind_table is not None:
            kwargs["reference"] = kind_table
        return cls(**kwargs)

    @classmethod
    def from_toml(
        cls, path: str | Path, *, allowed_dirs: Sequence[str | Path] = ()
    ) -> ScenarioConfig:
        """Read a scenario from a TOML file; relative paths are relative to its folder.

        The paths it names must lie inside its folder, the working directory or one of
        ``allowed_dirs`` (:mod:`tsmc_pin.scenario.folders`); nothing else is read.

        Raises:
            InputError: If the file is missing, not a regular file, too large or not TOML
                (see :func:`tsmc_pin.fileio.read_toml`).
            ParameterError: If :meth:`from_dict` refuses it, or a path lies outside.
        """
        source = Path(path).expanduser()
        folders = FileFolders.of_file(source, allowed_dirs)
        return cls.from_dict(read_toml(source), folders=folders)

    def build(self, model: Any = None) -> Run:
        try:
            return super().build(model)
        except ParameterError as err:
            raise renamed(err, FIELD_NAMES) from None


def load_scenario(path: str | Path, *, allowed_dirs: Sequence[str | Path] = ()) -> ScenarioConfig:
    """Read a scenario TOML file (see :class:`ScenarioConfig` and the module docstring)."""
    return ScenarioConfig.from_toml(path, allowed_dirs=allowed_dirs)


def reference_kind_table(table: Any, folders: FileFolders) -> dict[str, Any] | None:
    """A ``[reference]`` table with a ``kind`` (its kind checked, its paths made relative to
    the file's folder and checked against ``folders``), or None for a sinusoid table (checked
    by the schema).

    Raises:
        ParameterError: If the kind is not a registered one, or a path lies outside.
    """
    if not isinstance(table, dict) or "kind" not in table:
        return None
    spec = reference_spec(table["kind"], where="[reference] kind")
    resolved = dict(table)
    for parameter in spec.all_parameters:
        value = resolved.get(parameter.name)
        if parameter.kind == "path" and isinstance(value, str) and value and "\0" not in value:
            resolved[parameter.name] = folders.resolve(f"[reference] {parameter.name}", value)
    return resolved


__all__: Sequence[str] = ("ScenarioConfig", "load_scenario")
