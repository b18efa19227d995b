"""``tsmc-pin inspect``: joints, links, degrees of freedom and meshes of a URDF."""

from __future__ import annotations

import argparse
from typing import Any

from .._text import printable
from ..fileio import write_json
from ..inspection import inspect_urdf
from ..outputs import Output, describe
from ._common import (
    add_lock_argument,
    add_urdf_arguments,
    check_outputs,
    description_options,
    format_table,
)


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "inspect",
        help="list the joints, links, degrees of freedom and meshes of a URDF",
        description="Read a URDF with the toolkit's checks, yourdfpy and Pinocchio, and print "
        "its joints (type, axis, limits, effort), links (mass, centre of mass), degrees of "
        "freedom (a continuous joint has nq = 2, nv = 1), the mesh and texture files that are "
        "missing, outside the allowed folders, broken or too large for the viewer (the "
        "dynamics do not need them), and whether tsmc-pin can simulate it (and if not, why "
        "and what to do: every problem at once). Exit status 1 when such a file is listed or the "
        "arm cannot be loaded as asked, 2 only when the file cannot be read at all.",
    )
    add_urdf_arguments(parser, required=True)
    add_lock_argument(parser)
    parser.add_argument(
        "--json",
        type=str,
        default=None,
        metavar="FILE.json",
        help="also write the report as JSON ('-': to standard output, the tables then go to "
        "standard error)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    outputs = check_outputs(
        [Output.file("--json", args.json, suffixes=(".json",), stream=True)],
        inputs={"--urdf": args.urdf},
    )
    report = inspect_urdf(
        args.urdf, locked_joints=dict(args.lock) or None, **description_options(args)
    )
    counts = report.counts
    kinds = ", ".join(f"{counts[k]} {k}" for k in ("revolute", "continuous", "prismatic", "fixed"))
    mimic = f"; {counts['mimic']} mimic" if counts["mimic"] else ""
    label = {"mjcf": "MJCF", "xacro": "xacro"}.get(report.format, "URDF")
    print(
        f"{label} {printable(report.urdf)}: robot {report.robot!r}, root link {report.root_link!r}"
    )
    print(f"\nJoints ({len(report.joints)}: {kinds}{mimic}):")
    print(
        format_table(
            [
                "joint",
                "type",
                "parent",
                "child",
                "axis",
                "lower",
                "upper",
                "effort",
                "velocity",
                "mimics",
            ],
            [
                (
                    j.name,
                    j.type,
                    j.parent,
                    j.child,
                    _axis(j.axis),
                    j.lower,
                    j.upper,
                    j.effort,
                    j.velocity,
                    j.mimic,
                )
                for j in report.joints
            ],
        )
    )
    print(f"\nLinks ({len(report.links)}, {report.total_mass:.6g} kg in all):")
    print(
        format_table(
            ["link", "mass [kg]", "centre of mass [m]", "meshes"],
            [(link.name, link.mass, _axis(link.com), link.meshes) for link in report.links],
        )
    )
    print(
        f"\nDegrees of freedom of the URDF: nq = {report.nq}, nv = {report.nv}"
        + (f" ({counts['mimic']} of them mimic joints, which follow their master)" if mimic else "")
    )
    meshes = [m for m in report.meshes if m.element != "texture"]
    textures = [m for m in report.meshes if m.element == "texture"]
    problems = report.mesh_problems
    line = f"Meshes: {len(meshes)} referenced, {sum(m.ok for m in meshes)} found"
    if textures:
        line += f"; textures: {len(textures)} referenced, {sum(m.ok for m in textures)} found"
    named = {(m.uri, f.reference) for m in report.meshes for f in m.files}
    if named:
        line += f"; files named by the meshes: {len(named)}"
    dropped = report.dropped_files
    count = len(problems) + len(dropped)
    print(line + (f"; {count} missing or refused:" if count else ""))
    if count:
        rows = [(m.link, m.element, m.uri, m.status, m.reason) for m in problems]
        rows += [
            (m.link, f"{m.element} ({f.kind})", f"{f.reference} (in {m.uri})", f.status, f.reason)
            for m, f in dropped
        ]
        print(format_table(["link", "element", "file", "status", "why"], rows))
        hints = sorted({m.hint for m in problems if m.hint})
        for hint in hints:
            print(f"  hint: {printable(hint)}")
        print(
            "  (the dynamics do not need these files; the viewer draws a placeholder for a "
            "visual mesh it cannot draw and drops a file a mesh names)"
        )
    print()
    if report.loadable:
        locks = ", ".join(f"{printable(k)}={v:g}" for k, v in report.locked_joints.items())
        print(
            f"tsmc-pin can simulate it: nq = {report.loaded_nq}, nv = {report.loaded_nv}"
            + (f" with {locks} locked" if locks else "")
            + f"; end-effector frame {report.end_effector!r}"
        )
    else:
        count = len(report.problems)
        print(
            "tsmc-pin cannot simulate it as asked" + (f" ({count} problems):" if count > 1 else ":")
        )
        for problem in report.problems:
            print(f"  - {printable(str(problem['reason']))}")
            if problem["hint"]:
                print(f"    hint: {printable(str(problem['hint']))}")
    for note in report.notes:
        print(f"note: {printable(note)}")
    if args.json:
        write_json(outputs["--json"], report.to_dict())
        print(f"\nreport written to {describe(outputs['--json'])}")
    return 0 if report.ok else 1


def _axis(values: Any) -> str | None:
    if values is None:
        return None
    return "(" + " ".join(f"{float(v):.4g}" for v in values) + ")"
