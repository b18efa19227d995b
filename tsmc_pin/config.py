"""A simulation scenario in one TOML file: the URDF, locks, reference, gains, uncertainty, run.

A user's experiment on their own arm is one file they can commit::

    [model]
    urdf = "demo_arm_description/urdf/panda_like_hand.urdf"   # relative to this file
    package_dirs = []                  # folders holding the packages of package:// meshes
    locked_joints = { panda_finger_joint1 = 0.02 }            # mimic joints follow

    [controller]
    name = "tsmc"                      # tsmc, tsmc-discontinuous or ctc
    law = "derived"
    k1 = 300.0                         # any gain left out takes its default

    [reference]                        # leave the table out for the default reference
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

The tables and keys follow those of ``tsmc-pin sweep --config`` where they mean the same.
:meth:`ScenarioConfig.build` returns the plant, controller, reference and the keyword
arguments of :func:`tsmc_pin.simulate`; :meth:`ScenarioConfig.run` runs it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import schema
from ._validation import as_finite
from .errors import ParameterError

logger = logging.getLogger(__name__)

#: Keys of each table, as ``key -> (ScenarioConfig field, type)`` (see :mod:`tsmc_pin.schema`).
_TABLES: dict[str, dict[str, tuple[str, dict[str, Any]]]] = {
    "model": {
        "urdf": ("urdf", schema.PATH),
        "package_dirs": ("package_dirs", schema.PATHS),
        "locked_joints": ("locked_joints", schema.NAMED_NUMBERS),
    },
    "controller": {"name": ("controller", schema.STRING), "law": ("law", schema.STRING)},
    "reference": {
        "offset": ("offset", schema.NUMBERS),
        "amplitude": ("amplitude", schema.NUMBERS),
        "omega": ("omega", schema.NUMBERS),
        "phase": ("phase", schema.NUMBERS),
        "limits": ("reference_limits", schema.STRING),
    },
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
_REFERENCE_KEYS = ("offset", "amplitude", "omega", "phase")


def _schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (:mod:`tsmc_pin.schema`)."""
    tables = {t: {k: kind for k, (_, kind) in keys.items()} for t, keys in _TABLES.items()}
    gains = sorted({g for names in _controller_gains().values() for g in names})
    tables["controller"].update({gain: schema.NUMBERS for gain in gains})
    return schema.table_schema(tables)


def _controller_gains() -> dict[str, tuple[str, ...]]:
    from .experiments.paper import COMPARISON_GAINS

    return {name: tuple(gains) for name, gains in COMPARISON_GAINS.items()}


@dataclass(frozen=True)
class ScenarioConfig:
    """One simulation on a URDF arm, as read from a TOML file (see the module docstring).

    Attributes:
        urdf: The URDF (None: the paper's arm, with the defaults of any arm).
        package_dirs: Folders that contain the packages of ``package://`` meshes.
        locked_joints: Joints to lock, name -> position in [rad] or [m].
        controller: ``"tsmc"``, ``"tsmc-discontinuous"`` or ``"ctc"``.
        law: ``"derived"`` or ``"printed"`` (TSM controllers).
        gains: Gains that replace the defaults (:func:`tsmc_pin.defaults.default_gains` for
            TSMC, the comparison gains of :mod:`tsmc_pin.experiments.paper` otherwise).
        reference: ``offset``, ``amplitude``, ``omega``, ``phase`` of a
            :class:`~tsmc_pin.Sinusoid`, or None for :func:`~tsmc_pin.defaults.default_reference`.
        reference_limits: ``"refuse"`` or ``"clip"`` a reference that leaves the joint limits.
        duration: Simulated time in [s].
        dt: Step in [s].
        integrator: ``"rk4"`` or ``"euler"``.
        control: ``"zoh"`` (held over each step, as on a robot) or ``"continuous"``.
        torque_limits: ``"urdf"``, a number or one per joint in [N m]; None for none.
        check_torques: With torque limits, refuse a reference whose inverse dynamics needs
            more (saying which joint, when and how much) instead of running it.
        q0: Initial joint positions (tangent coordinates); None: the reference's start.
        v0: Initial joint speeds; None: the reference's.
        mass_scale: Plant mass factors (see :func:`~tsmc_pin.defaults.mass_scales`); None: 1.
        noise: Half-width of the uniform measurement noise on q and q̇.
        seed: Seed of the noise and of random mass factors.
    """

    urdf: str | None = None
    package_dirs: tuple[str, ...] = ()
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    controller: str = "tsmc"
    law: str = "derived"
    gains: Mapping[str, Any] = field(default_factory=dict)
    reference: Mapping[str, Any] | None = None
    reference_limits: str = "refuse"
    duration: float | None = None
    dt: float = 1e-3
    integrator: str = "rk4"
    control: str = "zoh"
    torque_limits: Any = None
    check_torques: bool = True
    q0: Any = None
    v0: Any = None
    mass_scale: Any = None
    noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        from .simulation import MAX_NOISE

        gains = _controller_gains()
        if self.controller not in gains:
            raise ParameterError("[controller] name", self.controller, ", ".join(gains))
        unknown = sorted(set(self.gains) - set(gains[self.controller]))
        if unknown:
            raise ParameterError(
                "[controller] gain",
                unknown,
                f"gains of {self.controller}: {', '.join(gains[self.controller])}",
            )
        if self.law not in ("derived", "printed"):
            raise ParameterError("[controller] law", self.law, "'derived' or 'printed'")
        if self.reference_limits not in ("refuse", "clip"):
            raise ParameterError("[reference] limits", self.reference_limits, "'refuse' or 'clip'")
        if self.reference is not None:
            extra = sorted(set(self.reference) - set(_REFERENCE_KEYS))
            if extra:
                raise ParameterError("[reference] key", extra, ", ".join(_REFERENCE_KEYS))
        if self.integrator not in ("rk4", "euler"):
            raise ParameterError("[simulation] integrator", self.integrator, "'rk4' or 'euler'")
        if self.duration is not None and not as_finite("[simulation] duration", self.duration) > 0:
            raise ParameterError("[simulation] duration", self.duration, "> 0 [s]")
        if self.control not in ("zoh", "continuous"):
            raise ParameterError("[simulation] control", self.control, "'zoh' or 'continuous'")
        if not as_finite("[simulation] dt", self.dt) > 0:
            raise ParameterError("[simulation] dt", self.dt, "> 0 [s]")
        if not 0 <= as_finite("[uncertainty] noise", self.noise) <= MAX_NOISE:
            raise ParameterError("[uncertainty] noise", self.noise, f"in [0, {MAX_NOISE:g}]")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("[uncertainty] seed", self.seed, "an integer >= 0")
        if not isinstance(self.check_torques, bool):
            raise ParameterError("[simulation] check_torques", self.check_torques, "true or false")
        for name, value in self.locked_joints.items():
            as_finite(f"[model] locked_joints.{name}", value)
        if isinstance(self.package_dirs, (str, bytes)) or not all(
            isinstance(folder, (str, Path)) for folder in self.package_dirs
        ):
            raise ParameterError("[model] package_dirs", self.package_dirs, "a list of folders")

    # Reading.

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], base_dir: str | Path | None = None
    ) -> ScenarioConfig:
        """Build a scenario from the tables of a parsed TOML document.

        Args:
            data: The document.
            base_dir: Folder that relative ``urdf`` and ``package_dirs`` are relative to.

        Raises:
            ParameterError: If a table or key is unknown, a value has the wrong type (see
                :mod:`tsmc_pin.schema`) or is refused.
        """
        schema.validate(data, _schema())
        kwargs: dict[str, Any] = {}
        gains: dict[str, Any] = {}
        reference: dict[str, Any] = {}
        for table, content in data.items():
            for key, value in content.items():
                if table == "controller" and key not in _TABLES["controller"]:
                    gains[key] = value
                elif table == "reference" and key in _REFERENCE_KEYS:
                    reference[key] = value
                else:
                    kwargs[_TABLES[table][key][0]] = value
        base = Path(base_dir) if base_dir is not None else None
        if kwargs.get("urdf") is not None:
            kwargs["urdf"] = _relative_to(base, kwargs["urdf"])
        if "package_dirs" in kwargs:
            dirs = kwargs["package_dirs"]
            dirs = [dirs] if isinstance(dirs, str) else dirs
            kwargs["package_dirs"] = tuple(_relative_to(base, d) for d in dirs)
        if gains:
            kwargs["gains"] = gains
        if reference:
            kwargs["reference"] = reference
        try:
            return cls(**kwargs)
        except TypeError as err:  # pragma: no cover - every key maps to a field
            raise ParameterError("scenario", kwargs, str(err)) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> ScenarioConfig:
        """Read a scenario from a TOML file; relative paths are relative to its folder.

        Raises:
            InputError: If the file is missing, not a regular file, too large or not TOML
                (see :func:`tsmc_pin.io.read_toml`).
            ParameterError: If :meth:`from_dict` refuses it.
        """
        from .io import read_toml

        source = Path(path).expanduser()
        return cls.from_dict(read_toml(source), base_dir=source.parent)

    # Building and running.

    def build(self) -> dict[str, Any]:
        """The pieces of the run, in the shape the ``simulate`` command uses.

        Returns:
            ``{"plant", "controller", "reference", "model": "pinocchio", "mass_scale",
            "kwargs"}``, where ``kwargs`` are the keyword arguments of
            :func:`tsmc_pin.simulate` besides the first three.

        Raises:
            UrdfError: If the URDF cannot be loaded as asked.
            ParameterError: If the reference leaves the joint limits (``limits = "refuse"``),
                needs more torque than the limits (``check_torques``), or a value is refused.
        """
        from . import defaults
        from .controllers import TSMC, ComputedTorque, DiscontinuousTSMC
        from .descriptions.resources import PAPER_URDF
        from .experiments.paper import COMPARISON_GAINS
        from .models import PinocchioModel
        from .references import Sinusoid
        from .simulation import check_run_size

        model = PinocchioModel.from_urdf(
            self.urdf if self.urdf is not None else PAPER_URDF,
            list(self.package_dirs) or None,
            dict(self.locked_joints) or None,
        )
        duration = float(self.duration if self.duration is not None else defaults.DEFAULT_DURATION)
        check_run_size(
            model.nq, model.nv, duration, self.dt, continuous=self.control == "continuous"
        )
        if self.reference is None:
            reference: Any = defaults.default_reference(model)
        else:
            reference = Sinusoid(**dict(self.reference))
            if reference.size not in (None, model.nv):
                raise ParameterError(
                    "[reference]", dict(self.reference), f"scalars or {model.nv} values per key"
                )
        reference = defaults.check_reference_limits(
            model, reference, duration, mode=self.reference_limits
        )  # type: ignore[arg-type]
        if self.controller == "tsmc":
            gains = {**defaults.default_gains(model), **self.gains}
        else:
            gains = {**COMPARISON_GAINS[self.controller], **self.gains}
        if self.controller == "tsmc":
            controller: Any = TSMC(model, law=self.law, **gains)  # type: ignore[arg-type]
        elif self.controller == "tsmc-discontinuous":
            controller = DiscontinuousTSMC(model, law=self.law, **gains)  # type: ignore[arg-type]
        else:
            controller = ComputedTorque(model, **gains)
        scale: Any = 1.0
        if self.mass_scale is not None:
            scale = defaults.mass_scales(model, self.mass_scale, seed=self.seed)
        plant = model.with_mass_scale(scale)
        limits = self.torque_limits
        if isinstance(limits, str):
            if limits != "urdf":
                raise ParameterError(
                    "[simulation] torque_limits", limits, "'urdf', a number or one per joint"
                )
            limits = defaults.torque_limits_from_urdf(model)
        if limits is not None and self.check_torques:
            defaults.check_reference_torques(model, reference, duration, torque_limits=limits)
        return {
            "plant": plant,
            "controller": controller,
            "reference": reference,
            "model": "pinocchio",
            "mass_scale": scale,
            "kwargs": {
                "duration": duration,
                "dt": float(self.dt),
                "q0": self.q0,
                "v0": self.v0,
                "noise": float(self.noise),
                "seed": self.seed,
                "integrator": self.integrator,
                "control": self.control,
                "torque_limits": limits,
            },
        }

    def run(self, progress: bool | float = False) -> Any:
        """Build and simulate; returns the :class:`~tsmc_pin.Result`."""
        from .simulation import simulate

        setup = self.build()
        return simulate(
            setup["plant"],
            setup["controller"],
            setup["reference"],
            progress=progress,
            **setup["kwargs"],
        )


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read a scenario TOML file (see :class:`ScenarioConfig` and the module docstring)."""
    return ScenarioConfig.from_toml(path)


def _relative_to(base: Path | None, value: str) -> str:
    path = Path(value).expanduser()
    if base is None or path.is_absolute():
        return str(path)
    return str(base / path)


__all__: Sequence[str] = ("ScenarioConfig", "load_scenario")
