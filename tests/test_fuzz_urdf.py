"""Mutation fuzz of URDF text: the loaders answer every mutant with a model or a toolkit error.

Seeded random mutations of the shipped urdf/planar_3dof.urdf (weird numbers, deleted,
duplicated and swapped lines, renamed links, flipped bytes, hostile snippets, other joint
types) are written to files and loaded by :meth:`PinocchioModel.from_urdf` and
:func:`tsmc_pin.descriptions.load_yourdfpy` in a separate process, so that a segfault or a hang in
Pinocchio or urdfdom fails the test (with the mutant that did it) instead of killing pytest.

Each mutant must give either a model that is sane (finite, non-negative masses; M symmetric
positive definite at the neutral and a random configuration; finite ABA) or a
:class:`~tsmc_pin.TsmcPinError`. Anything else (a raw exception, a crash, a hang past the time
bound, a garbage model) fails with the mutant's file kept for inspection.
"""

from __future__ import annotations

import json
import random
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import tsmc_pin as tp

SEED = 20261213
CASES = 400
#: Seconds allowed per mutant (loading takes milliseconds; this only catches hangs).
TIME_BOUND = 10.0

WEIRD_NUMBERS = [
    "nan", "-nan", "inf", "-inf", "1e999", "-1e999", "-1", "0", "", " ", "1e-300", "1e308",
    "abc", "1_0", "0x10", "-0", "1,5", "1.5.2", "+", "1e", "0 0", "1 2 3 4", "NaN", "Infinity",
]  # fmt: skip
SNIPPETS = [
    '<!DOCTYPE robot [<!ENTITY a "b">]>',
    '<!DOCTYPE robot SYSTEM "file:///etc/passwd">',
    "&a;",
    "&amp;",
    "<![CDATA[ <joint> ]]>",
    '<joint name="extra" type="floating"><parent link="base_link"/><child link="tip"/></joint>',
    '<link name="link2"/>',
    '<joint name="joint1" type="fixed"><parent link="link3"/><child link="link1"/></joint>',
    '<mimic joint="joint1" multiplier="nan"/>',
    '<mesh filename="../../../../etc/passwd"/>',
    '<mesh filename="package://x/../../../etc/shadow"/>',
    "<inertial><mass value='-5'/></inertial>",
    '<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="/etc/passwd" parse="text"/>',
    "<?xml-stylesheet href='http://127.0.0.1:9/x.xsl'?>",
    "\x00",
    "\ufeff",
]
JOINT_TYPES = ["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "ball", ""]

NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")
NAME = re.compile(r'(name|link|joint)="([^"]*)"')
TYPE = re.compile(r'type="([a-z]*)"')


def mutate(text: str, rng: random.Random) -> bytes:
    """Apply 1-3 random mutations to ``text``; returns bytes (some mutants are not UTF-8)."""
    for _ in range(rng.randint(1, 3)):
        lines = text.splitlines(keepends=True)
        op = rng.randrange(9)
        if op == 0:
            matches = list(NUMBER.finditer(text))
            m = rng.choice(matches)
            text = text[: m.start()] + rng.choice(WEIRD_NUMBERS) + text[m.end() :]
        elif op == 1:
            start = rng.randrange(len(text))
            text = text[:start] + text[start + rng.randint(1, 20) :]
        elif op == 2:
            i = rng.randrange(len(lines))
            lines.insert(i, lines[i])
            text = "".join(lines)
        elif op == 3:
            del lines[rng.randrange(len(lines))]
            text = "".join(lines)
        elif op == 4:
            i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
            text = "".join(lines)
        elif op == 5:
            matches = list(NAME.finditer(text))
            m = rng.choice(matches)
            other = rng.choice([g.group(2) for g in matches] + ["", "ghost", "a" * 300])
            text = text[: m.start(2)] + other + text[m.end(2) :]
        elif op == 6:
            i = rng.randrange(len(text))
            text = (
                text[:i] + chr(rng.choice([0x01, 0x3C, 0x3E, 0x22, 0x26, 0xE9, 0x2028])) + text[i:]
            )
        elif op == 7:
            i = rng.randrange(len(lines))
            lines.insert(i, rng.choice(SNIPPETS) + "\n")
            text = "".join(lines)
        else:
            matches = list(TYPE.finditer(text))
            m = rng.choice(matches)
            text = text[: m.start(1)] + rng.choice(JOINT_TYPES) + text[m.end(1) :]
    data = text.encode("utf-8", errors="surrogatepass")
    if rng.random() < 0.03:  # a stray byte that is not UTF-8
        i = rng.randrange(len(data))
        data = data[:i] + bytes([rng.choice([0x80, 0xC3, 0xFF])]) + data[i:]
    return data


WORKER = textwrap.dedent(
    """
    import json, sys, warnings
    from pathlib import Path
    import numpy as np
    import tsmc_pin as tp
    from tsmc_pin.descriptions import load_yourdfpy

    warnings.simplefilter("ignore")

    def sane(model):
        masses = np.asarray(model.masses)
        if not (np.all(np.isfinite(masses)) and np.all(masses >= 0)):
            return f"masses {masses}"
        rng = np.random.default_rng(0)
        for q in (model.neutral(), model.configuration(rng.uniform(-1, 1, model.nv))):
            m = model.mass_matrix(q)
            if not np.all(np.isfinite(m)) or np.abs(m - m.T).max() > 1e-9 * max(1, abs(m).max()):
                return "M not finite or not symmetric"
            if np.linalg.eigvalsh(m).min() <= 0:
                return "M not positive definite"
            a = model.forward_dynamics(q, np.zeros(model.nv), np.ones(model.nv))
            if not np.all(np.isfinite(a)):
                return "ABA not finite"
        return None

    dirs = [sys.argv[2]] if len(sys.argv) > 2 and sys.argv[2] else []
    meshes = len(sys.argv) > 3 and sys.argv[3] == "meshes"
    loaders = (
        ("pinocchio", lambda p: tp.PinocchioModel.from_urdf(p, package_dirs=dirs)),
        ("yourdfpy", lambda p: load_yourdfpy(p, package_dirs=dirs, load_meshes=meshes)),
    )
    for path in sorted(Path(sys.argv[1]).glob("*.urdf")):
        print(json.dumps({"start": path.name}), flush=True)
        outcome = {}
        for label, load in loaders:
            try:
                loaded = load(path)
            except tp.TsmcPinError as err:
                outcome[label] = "refused: " + type(err).__name__
            except Exception as err:
                outcome[label] = f"RAW {type(err).__name__}: {err}"[:300]
            else:
                bad = sane(loaded) if label == "pinocchio" else None
                outcome[label] = "model" if bad is None else "GARBAGE " + bad
        print(json.dumps({"done": path.name, **outcome}), flush=True)
    """
)


EXAMPLES = Path(tp.urdf_dir()) / "examples"

#: (id, URDF to mutate, number of mutants, package dir, load meshes in yourdfpy)
BASES = [
    ("paper_arm", Path(tp.PAPER_URDF), CASES, None, False),
    (
        "panda_like_with_meshes",
        EXAMPLES / "demo_arm_description" / "urdf" / "panda_like.urdf",
        CASES // 4,
        EXAMPLES,
        True,
    ),
]


@pytest.mark.parametrize(("name", "base", "cases", "package_dir", "meshes"), BASES,
                         ids=[b[0] for b in BASES])  # fmt: skip
def test_mutants_are_refused_or_give_sane_models(
    tmp_path: Path, name: str, base: Path, cases: int, package_dir: Path | None, meshes: bool
) -> None:
    original = base.read_text(encoding="utf-8")
    rng = random.Random(SEED)
    for i in range(cases):
        (tmp_path / f"mutant_{i:04d}.urdf").write_bytes(mutate(original, rng))
    argv = [str(tmp_path), str(package_dir or ""), "meshes" if meshes else ""]
    try:
        done = subprocess.run(
            [sys.executable, "-c", WORKER, *argv],
            capture_output=True,
            text=True,
            timeout=TIME_BOUND * cases / 10 + 60,
        )
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"the loader hung; last output: {(err.stdout or b'')[-500:]!r}")
    records = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    finished = {r["done"]: r for r in records if "done" in r}
    started = [r["start"] for r in records if "start" in r]
    if done.returncode != 0:
        crashed = next((n for n in started if n not in finished), None)
        pytest.fail(
            f"the loader process died with status {done.returncode} on {crashed} "
            f"(kept in {tmp_path}); stderr: {done.stderr[-800:]}"
        )
    assert len(finished) == cases
    problems = {
        n: r
        for n, r in finished.items()
        if not all(r[k] == "model" or r[k].startswith("refused") for k in ("pinocchio", "yourdfpy"))
    }
    assert problems == {}, f"mutants in {tmp_path}: {problems}"
    outcomes = [r["pinocchio"] for r in finished.values()]
    # The fuzz is worth something only if it reaches both sides of the loader.
    assert cases // 20 < outcomes.count("model") < cases - cases // 20


def test_mutation_is_seeded() -> None:
    original = Path(tp.PAPER_URDF).read_text(encoding="utf-8")
    first = [mutate(original, random.Random(7)) for _ in range(3)]
    again = [mutate(original, random.Random(7)) for _ in range(3)]
    assert first == again
    assert all(m != original.encode() for m in first)
