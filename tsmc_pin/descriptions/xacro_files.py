"""xacro files, expanded in-process with the ``xacro`` package, as untrusted input.

A xacro file is a program: it includes other files, reads YAML files, looks packages up and
evaluates Python expressions. Stock xacro (2.1) is not safe on untrusted files: its ``${...}``
evaluator blocks names with ``__`` but exposes ``python.vars`` and ``python.type``, through
which ``vars(type)['__subclasses__'](int.mro()[1])`` reaches every class of the process (and
from there code execution); ``$(eval ...)`` runs Python's ``eval`` with the real built-ins
(``open``, ``exec``); ``xacro.load_yaml`` and ``<xacro:include>`` read any file; ``$(env)``
reads the environment. :func:`expand_xacro` runs xacro with all of these replaced:

* **files**: the root file is the text tsmc_pin already read and checked; every
  ``<xacro:include>`` (globs too) and ``xacro.load_yaml`` file must lie inside the allowed
  folders (:class:`~tsmc_pin.descriptions.folders.MeshFolders`: the description's folder, its
  enclosing package, ``--package-dir``, the ROS package paths), is read with the same size and
  entity rules as a URDF, and counts against :data:`MAX_XACRO_FILES`;
* **packages**: ``$(find PKG)`` is resolved by tsmc_pin in those folders
  (:meth:`~tsmc_pin.descriptions.folders.MeshFolders.package_roots`), never by ament or rospkg;
* **expressions** (``${...}``, ``$(eval ...)``, YAML units): parsed with :mod:`ast` and
  refused unless made of literals, names, operators, calls, subscripts, comprehensions and
  lambdas; no name or attribute starting with ``_``, no string holding ``__``; attributes only
  of xacro's namespaces and of a list of plain methods of strings, numbers, lists and dicts
  (never of a class, a function or a module); ``python.type``, ``python.vars`` and the real
  built-ins are out of reach; ``**``, ``*``, ``<<`` and ``range`` are bounded, and so is the
  work of one expansion (:data:`MAX_XACRO_STEPS` comprehension steps and lambda calls,
  :data:`MAX_XACRO_MACRO_CALLS` macro calls);
* **environment**: ``$(env NAME)`` is refused and ``$(optenv NAME DEFAULT)`` is ``DEFAULT``;
  values come from ``xacro_args`` (``--xacro-arg NAME:=VALUE``) only;
* **output**: what xacro prints is logged; a failure is one :class:`~tsmc_pin.errors.UrdfError`
  line with xacro's own message. The expanded text then goes through the URDF checks.

xacro keeps its state in module globals, so expansions are serialized by a lock, and the
replacements are in place only during an expansion.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import io
import itertools
import logging
import math
import re
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from ..errors import ParameterError, UrdfError
from ._text import clip, one_line
from .folders import MeshFolders, lexical_path, linked_out_hint, linked_out_reason
from .xml import _DECLARATION, has_xacro_elements, read_urdf_text

logger = logging.getLogger(__name__)

#: Most files one expansion may read besides the root file (includes and YAML files).
MAX_XACRO_FILES = 1000
#: Most macro calls of one expansion (an exponentially recursive macro stops here). Real arms
#: make tens to hundreds; xacro takes about 1 ms a call.
MAX_XACRO_MACRO_CALLS = 10_000
#: Most comprehension steps and lambda calls of all the expressions of one expansion.
MAX_XACRO_STEPS = 1_000_000
#: Longest string, list or tuple an expression may build by ``*``, longest ``range``.
MAX_XACRO_SEQUENCE = 10_000_000
#: Largest integer an expression may build, in bits (``**``, ``*``, ``<<``).
MAX_XACRO_INT_BITS = 100_000

#: What a xacro argument's name may be: ``$(arg NAME)`` splits on white space, and ROS names
#: are identifiers (``use_gripper``, ``robot.prefix``, ``arm-id``).
XACRO_ARG_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]{0,199}")
#: Most xacro arguments of one expansion, and the longest value of one.
MAX_XACRO_ARGS = 1000
MAX_XACRO_ARG_CHARS = 10_000

_LOCK = threading.RLock()


class XacroRefused(Exception):
    """What tsmc_pin refuses in a xacro file (raised inside xacro, reported as a UrdfError)."""


def is_xacro(path: Path, root: Any) -> bool:
    """True if the file is a xacro file: named ``*.xacro`` or using xacro elements."""
    return path.name.lower().endswith(".xacro") or has_xacro_elements(root)


def check_xacro_args(values: Any, name: str = "xacro_args") -> dict[str, str]:
    """The ``<xacro:arg>`` values of a scenario, a sweep or the command line, checked.

    Args:
        values: A mapping of argument name to value (a string; a TOML number or boolean is
            written as xacro reads it: ``true``, ``1.5``).
        name: What to call the values in an error (``"[model] xacro_args"``).

    Returns:
        The values as strings, by name.

    Raises:
        ParameterError: If ``values`` is not a mapping, a name is not an identifier
            (:data:`XACRO_ARG_NAME`), a value is not a string, number or boolean, holds a
            control character, or is longer than :data:`MAX_XACRO_ARG_CHARS`, or there are
            more than :data:`MAX_XACRO_ARGS`.
    """
    if not isinstance(values, Mapping):
        raise ParameterError(name, values, "a table of NAME = VALUE (xacro's NAME:=VALUE)")
    if len(values) > MAX_XACRO_ARGS:
        raise ParameterError(name, f"{len(values)} arguments", f"at most {MAX_XACRO_ARGS}")
    checked: dict[str, str] = {}
    for key, value in values.items():
        if not isinstance(key, str) or not XACRO_ARG_NAME.fullmatch(key):
            raise ParameterError(
                name, key, "argument names of letters, digits, '_', '.' or '-' (at most 200)"
            )
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (int, float)) and math.isfinite(value):
            text = repr(value)
        elif isinstance(value, str):
            text = value
        else:
            raise ParameterError(name, {key: value}, "values that are strings (or numbers)")
        if len(text) > MAX_XACRO_ARG_CHARS or any(ord(c) < 32 or ord(c) == 127 for c in text):
            raise ParameterError(
                name,
                {key: text},
                f"values of at most {MAX_XACRO_ARG_CHARS} characters, no control characters",
            )
        checked[key] = text
    return checked


class _Arguments(dict):  # type: ignore[type-arg]
    """The ``<xacro:arg>`` values handed to xacro, recording which names xacro asked about
    (a ``<xacro:arg>`` declaration tests ``name in``, ``$(arg NAME)`` reads ``[name]``)."""

    def __init__(self, values: Mapping[str, str]) -> None:
        super().__init__(values)
        self.asked: set[str] = set()

    def __contains__(self, key: object) -> bool:
        self.asked.add(str(key))
        return super().__contains__(key)

    def __getitem__(self, key: str) -> str:
        self.asked.add(str(key))
        return super().__getitem__(key)

    def get(self, key: str, default: Any = None) -> Any:
        self.asked.add(str(key))
        return super().get(key, default)


def expand_xacro(
    path: Path,
    text: str,
    package_dirs: Any = None,
    xacro_args: Mapping[str, str] | None = None,
) -> str:
    """The URDF text of a xacro file, expanded in-process under the rules of the module.

    Args:
        path: The xacro file (lexical, absolute): includes and ``$(dirname)`` are relative to
            it, and it sets the allowed folders.
        text: Its text, already read and checked (:func:`~tsmc_pin.descriptions.xml.read_urdf_text`,
            no DOCTYPE or entities).
        package_dirs: The user's package folders (``--package-dir``).
        xacro_args: ``<xacro:arg>`` values, name -> value (``--xacro-arg NAME:=VALUE``).

    Raises:
        UrdfError: If xacro is not installed, xacro fails (its message, in one line), or the
            file does something refused (a file outside the allowed folders, an expression
            outside the allowed subset, ``$(env)``, too much work).
    """
    try:
        import xacro
        from xacro import substitution_args
    except ImportError:
        raise UrdfError(
            path,
            "this is a xacro file and the xacro package is not installed",
            hint="pip install xacro (a dependency of tsmc_pin), or expand it first: "
            f"xacro {path.name} > robot.urdf",
        ) from None
    given = check_xacro_args(xacro_args or {})
    args = _Arguments(given)
    folders = MeshFolders.of(path.parent, package_dirs)
    budget = _Budget()
    with _LOCK, _captured_output(path) as _, _patched(xacro, substitution_args, folders, budget):
        try:
            import xml.dom.minidom

            doc = xml.dom.minidom.parseString(text)
            xacro.init_stacks(str(path))
            xacro.all_includes = []
            xacro.process_doc(doc, mappings=args)
            expanded = doc.toxml()
        except RecursionError:
            raise UrdfError(path, "xacro: the macros or properties recurse without end") from None
        except UrdfError:
            raise
        except Exception as err:  # xacro raises XacroException and whatever Python raised
            raise UrdfError(path, f"xacro: {_xacro_reason(err)}") from None
        finally:
            xacro.init_stacks(None)
    unknown = sorted(set(given) - args.asked)
    if unknown:
        raise UrdfError(
            path,
            f"xacro argument {', '.join(unknown)} is neither declared (<xacro:arg>) nor used "
            "by the file",
            hint="check the name against the file's <xacro:arg name=...> elements",
        )
    logger.debug("expanded %s with xacro (%d files read)", path, budget.files)
    return expanded


def _xacro_reason(err: BaseException) -> str:
    """xacro's message in one line (an XacroException, or what it wraps)."""
    cause = err
    for _ in range(10):  # XacroException(exc=...) wraps; "from" chains too
        inner = getattr(cause, "exc", None) or cause.__cause__
        if isinstance(inner, (XacroRefused, UrdfError)):
            cause = inner
            break
        if inner is None or inner is cause:
            break
        cause = inner
    if isinstance(cause, UrdfError):
        return cause.reason
    if isinstance(cause, XacroRefused):
        return clip(one_line(str(cause)), 600)
    text = re.sub(r"<class '[\w.]+'>: ", "", one_line(str(err))) or type(err).__name__
    half = len(text) // 2  # xacro repeats the message of what it wraps: "m (file) m (file)"
    if len(text) % 2 == 1 and text[:half] == text[half + 1 :]:
        text = text[:half]
    return clip(text, 600)


class _Budget:
    """The work of one expansion: files read, macro calls, expression steps."""

    def __init__(self) -> None:
        self.files = 0
        self.macro_calls = 0
        self.steps = 0

    def file(self, name: str) -> None:
        self.files += 1
        if self.files > MAX_XACRO_FILES:
            raise XacroRefused(
                f"{name}: more than {MAX_XACRO_FILES} files included or loaded by one xacro file"
            )

    def macro_call(self) -> None:
        self.macro_calls += 1
        if self.macro_calls > MAX_XACRO_MACRO_CALLS:
            raise XacroRefused(
                f"more than {MAX_XACRO_MACRO_CALLS} macro calls: a macro that expands without end?"
            )

    def step(self) -> None:
        self.steps += 1
        if self.steps > MAX_XACRO_STEPS:
            raise XacroRefused(
                f"the expressions take more than {MAX_XACRO_STEPS} steps (comprehension "
                "steps and lambda calls)"
            )


@contextlib.contextmanager
def _captured_output(path: Path) -> Iterator[None]:
    """xacro prints its warnings and messages: log them instead (library code never prints)."""
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            yield
    finally:
        for line in (out.getvalue() + err.getvalue()).splitlines():
            line = re.sub(r"\x1b\[[0-9;]*m", "", line).strip()
            if line:
                logger.warning("%s: xacro: %s", path, line)


# What xacro may read.


def _read_contained(name: str, folders: MeshFolders, what: str, budget: _Budget) -> str:
    """The text of a file xacro includes or loads: inside the allowed folders, checked like a
    URDF (size, UTF-8; no DOCTYPE or entity for XML)."""
    candidate = lexical_path(name)
    if folders.contains_lexically(candidate) and not folders.links_inside(candidate):
        raise XacroRefused(
            f"{what} {clip(name, 160)!r} {linked_out_reason(candidate)} (hint: "
            f"{linked_out_hint(candidate)})"
        )
    if not folders.contains(candidate):
        raise XacroRefused(
            f"{what} {clip(name, 160)!r} is outside the description's folder and the package "
            "folders (hint: pass the folder that holds it as --package-dir)"
        )
    budget.file(name)
    try:
        _, text = read_urdf_text(candidate)
    except UrdfError as err:
        raise XacroRefused(f"{what} {clip(name, 160)!r}: {err.reason}") from None
    return text


def _contained_parse(folders: MeshFolders, budget: _Budget, original: Any) -> Any:
    def parse(inp: Any, filename: str | None = None) -> Any:
        if inp is not None:
            return original(inp, filename)
        import xml.dom.minidom

        text = _read_contained(str(filename), folders, "the included file", budget)
        if _DECLARATION.search(text):
            raise XacroRefused(
                f"the included file {clip(str(filename), 160)!r} declares a DOCTYPE or entities"
            )
        return xml.dom.minidom.parseString(text)

    return parse


class _ContainedGlob:
    """``glob`` for ``<xacro:include filename="*.xacro">``: only inside the allowed folders."""

    def __init__(self, folders: MeshFolders) -> None:
        self.folders = folders

    def glob(self, pattern: str) -> list[str]:
        import glob

        base = re.split(r"[*?[]", pattern, maxsplit=1)[0]
        if not self.folders.contains(lexical_path(base or ".")):
            raise XacroRefused(
                f"the include pattern {clip(pattern, 160)!r} is outside the description's "
                "folder and the package folders"
            )
        found = glob.glob(pattern)
        return [name for name in found if self.folders.contains(lexical_path(name))][
            : MAX_XACRO_FILES + 1
        ]


def _contained_load_yaml(folders: MeshFolders, budget: _Budget, xacro: Any) -> Any:
    def load_yaml(filename: str) -> Any:
        import yaml

        for unit in xacro.ConstructUnits:
            yaml.SafeLoader.add_constructor(unit.value.tag, unit.constructor)
        name = xacro.abs_filename_spec(str(filename))
        text = _read_contained(name, folders, "the YAML file", budget)
        xacro.all_includes.append(name)
        try:
            return xacro.YamlListWrapper.wrap(yaml.safe_load(text))
        except yaml.YAMLError as err:
            raise XacroRefused(f"the YAML file {clip(name, 160)!r}: {one_line(str(err))}") from None

    return load_yaml


def _find_package(folders: MeshFolders) -> Any:
    def find(package: str) -> str:
        for root in folders.package_roots(str(package)):
            if root.is_dir():
                return str(root)
        raise XacroRefused(
            f"$(find {clip(str(package), 80)}): no package of that name in --package-dir, "
            "ROS_PACKAGE_PATH, AMENT_PREFIX_PATH or the description's own tree (hint: pass "
            "the folder that contains it as --package-dir)"
        )

    return find


def _current_dirname(xacro: Any) -> Any:
    """``$(dirname)``: the folder of the file being processed (xacro never sets the one its
    substitution arguments look for)."""

    def dirname(filename: str | None = None) -> str:
        current = xacro.filestack[-1] if xacro.filestack else filename
        if not current:
            raise XacroRefused("$(dirname) has no file to take the folder of")
        return str(lexical_path(current).parent)

    return dirname


def _no_env(name: str) -> str:
    raise XacroRefused(
        f"$(env {clip(str(name), 80)}): tsmc_pin does not read environment variables for "
        "xacro files (hint: give the value as --xacro-arg NAME:=VALUE)"
    )


def _optenv_default(name: str, default: str = "") -> str:
    return default


# Expressions.

#: Methods and attributes an expression may use on strings, numbers, lists, tuples, dicts.
SAFE_ATTRIBUTES = frozenset(
    """capitalize casefold center count endswith find index isalnum isalpha isdecimal isdigit
    islower isnumeric isspace istitle isupper join ljust lower lstrip partition removeprefix
    removesuffix replace rfind rindex rjust rpartition rsplit rstrip split splitlines
    startswith strip swapcase title upper zfill get keys values items real imag conjugate
    is_integer bit_length""".split()
)
#: String methods whose result can be far longer than the string (bounded before the call).
_GROWING_METHODS = frozenset({"center", "ljust", "rjust", "zfill", "join", "replace"})
#: Integer functions whose result can have millions of digits (bounded before the call).
_INTEGER_FUNCTIONS = (math.factorial, math.comb, math.perm, math.prod, math.lcm)
#: Entries of xacro's namespaces no expression may reach.
_DENIED_NAMES = frozenset({"type", "vars"})

_ALLOWED_NODES: tuple[type, ...] = (
    ast.Expression,
    ast.BoolOp,
    ast.BinOp,
    ast.UnaryOp,
    ast.Compare,
    ast.IfExp,
    ast.Call,
    ast.keyword,
    ast.Constant,
    ast.Name,
    ast.Load,
    ast.Store,
    ast.Attribute,
    ast.Subscript,
    ast.Slice,
    ast.List,
    ast.Tuple,
    ast.Dict,
    ast.Set,
    ast.ListComp,
    ast.SetComp,
    ast.DictComp,
    ast.GeneratorExp,
    ast.comprehension,
    ast.Lambda,
    ast.arguments,
    ast.arg,
    ast.JoinedStr,
    ast.FormattedValue,
    ast.Starred,
    ast.operator,
    ast.cmpop,
    ast.boolop,
    ast.unaryop,
    ast.expr_context,
)


def check_expression(expression: str) -> ast.Expression:
    """Parse an expression and refuse anything outside the allowed subset.

    Raises:
        XacroRefused: Naming what is not allowed.
        SyntaxError: If it is not a Python expression.
    """
    tree = ast.parse(expression.strip(), "<expression>", "eval")
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise XacroRefused(
                f"the expression {clip(expression, 80)!r} uses {type(node).__name__}, which "
                "tsmc_pin does not evaluate in a xacro file"
            )
        name = None
        if isinstance(node, ast.Name):
            name = node.id
        elif isinstance(node, ast.Attribute):
            name = node.attr
        elif isinstance(node, ast.arg):
            name = node.arg
        elif isinstance(node, ast.keyword):
            name = node.arg
        if name is not None and name.startswith("_"):
            raise XacroRefused(
                f"the expression {clip(expression, 80)!r} uses the name {name!r}: names "
                "starting with '_' are refused"
            )
        if isinstance(node, ast.Constant) and isinstance(node.value, (str, bytes)):
            value = node.value if isinstance(node.value, str) else node.value.decode("latin-1")
            if "__" in value:
                raise XacroRefused(
                    f"the expression {clip(expression, 80)!r} holds a string with '__'"
                )
    return tree


class _Guard(ast.NodeTransformer):
    """Route attribute access, subscripts, the unbounded operators, comprehension steps and
    lambda calls through the runtime checks of :class:`_Runtime`."""

    def _call(self, name: str, *args: ast.expr) -> ast.Call:
        return ast.Call(ast.Name(f"_tsmc_{name}", ast.Load()), list(args), [])

    def visit_Attribute(self, node: ast.Attribute) -> Any:
        self.generic_visit(node)
        if not isinstance(node.ctx, ast.Load):  # pragma: no cover - no statements in eval
            raise XacroRefused("an expression may not assign attributes")
        return self._call("getattr", node.value, ast.Constant(node.attr))

    def visit_Subscript(self, node: ast.Subscript) -> Any:
        self.generic_visit(node)
        return self._call("getitem", node.value, node.slice)

    def visit_BinOp(self, node: ast.BinOp) -> Any:
        self.generic_visit(node)
        for op, name in (
            (ast.Pow, "pow"),
            (ast.Mult, "mul"),
            (ast.LShift, "lshift"),
            (ast.Add, "add"),
            (ast.Mod, "mod"),
        ):
            if isinstance(node.op, op):
                return self._call(name, node.left, node.right)
        return node

    def visit_FormattedValue(self, node: ast.FormattedValue) -> Any:
        self.generic_visit(node)
        if node.format_spec is None:
            return node
        spec = node.format_spec
        node.format_spec = None
        node.value = self._call("format", node.value, spec, ast.Constant(node.conversion))
        node.conversion = -1
        return node

    def visit_comprehension(self, node: ast.comprehension) -> Any:
        self.generic_visit(node)
        node.iter = self._call("iter", node.iter)
        return node

    def visit_Lambda(self, node: ast.Lambda) -> Any:
        self.generic_visit(node)
        node.body = self._call("tick", node.body)
        return node


class _Runtime:
    """The runtime checks the guarded expressions call."""

    def __init__(self, budget: _Budget, namespaces: tuple[type, ...]) -> None:
        self.budget = budget
        self.namespaces = namespaces

    def getattr(self, obj: Any, name: str) -> Any:
        if isinstance(obj, self.namespaces):  # xacro's namespaces, YAML dicts
            if name in _DENIED_NAMES:
                raise XacroRefused(f"{name!r} is not available in tsmc_pin's xacro expressions")
            if name == "range":
                return self.range
            return self.guarded(getattr(obj, name))
        if isinstance(obj, (str, int, float, complex, list, tuple, dict, set, frozenset)):
            if name in SAFE_ATTRIBUTES and not isinstance(obj, type):
                if isinstance(obj, str) and name in _GROWING_METHODS:
                    return functools.partial(self.string_method, obj, name)
                return getattr(obj, name)
        raise XacroRefused(
            f"attribute {name!r} of a {type(obj).__name__} is not available in tsmc_pin's "
            "xacro expressions"
        )

    def getitem(self, obj: Any, key: Any) -> Any:
        if isinstance(key, str) and key.startswith("_"):
            raise XacroRefused(f"the key {key!r} is refused (it starts with '_')")
        if isinstance(obj, type) or type(obj).__name__ == "mappingproxy":
            raise XacroRefused("subscripting a class is not available in xacro expressions")
        if isinstance(obj, self.namespaces) and key in _DENIED_NAMES:
            raise XacroRefused(f"{key!r} is not available in tsmc_pin's xacro expressions")
        return obj[key]

    def pow(self, a: Any, b: Any) -> Any:
        if isinstance(a, int) and isinstance(b, int) and b > 0 and abs(a) > 1:
            if b * math.log2(abs(a)) > MAX_XACRO_INT_BITS:
                raise XacroRefused(f"{a} ** {b} is too large")
        return a**b

    def mul(self, a: Any, b: Any) -> Any:
        for seq, count in ((a, b), (b, a)):
            if isinstance(seq, (str, bytes, list, tuple)) and isinstance(count, int):
                if len(seq) * count > MAX_XACRO_SEQUENCE:
                    raise XacroRefused(
                        f"a sequence of {len(seq)} repeated {count} times is too long"
                    )
        if isinstance(a, int) and isinstance(b, int):
            if a.bit_length() + b.bit_length() > MAX_XACRO_INT_BITS:
                raise XacroRefused("an integer product is too large")
        return a * b

    def add(self, a: Any, b: Any) -> Any:
        if isinstance(a, (str, bytes, list, tuple)) and isinstance(b, (str, bytes, list, tuple)):
            if len(a) + len(b) > MAX_XACRO_SEQUENCE:
                raise XacroRefused(f"a sequence of {len(a) + len(b)} items is too long")
        return a + b

    def mod(self, a: Any, b: Any) -> Any:
        if isinstance(a, (str, bytes)):  # printf-style formatting: its widths and precisions
            text = a if isinstance(a, str) else a.decode("latin-1")
            values = b if isinstance(b, tuple) else (b,)
            specs = re.findall(r"%[-#0 +]*(\d*)(?:\.(\d*))?", text)
            sizes = [int(number) for spec in specs for number in spec if number]
            if "*" in text:
                sizes += [abs(v) for v in values if isinstance(v, int)]
            self.text_size(len(text) + sum(sizes) + sum(self.size(v) for v in values))
        return a % b

    def format(self, value: Any, spec: str, conversion: int) -> str:
        """``f"{value!r:spec}"``: the spec's width and precision bounded."""
        if conversion != -1:
            value = (
                repr(value)
                if conversion == ord("r")
                else ascii(value)
                if conversion == ord("a")
                else str(value)
            )
        self.text_size(sum(int(n) for n in re.findall(r"\d+", spec)) + self.size(value))
        return format(value, spec)

    def string_method(self, text: str, name: str, *args: Any, **kwargs: Any) -> Any:
        """A string method that can make a longer string, its result's length bounded first."""
        if name in ("center", "ljust", "rjust", "zfill"):
            width = args[0] if args else kwargs.get("width", 0)
            if isinstance(width, int):
                self.text_size(width)
        elif name == "join" and args:
            items = list(self.iter(args[0]))
            total = sum(len(i) if isinstance(i, (str, bytes)) else 0 for i in items)
            self.text_size(total + len(text) * max(0, len(items) - 1))
            return text.join(items)
        elif name == "replace" and len(args) >= 2:
            old, new = args[0], args[1]
            if isinstance(old, str) and isinstance(new, str):
                count = len(text) + 1 if old == "" else text.count(old)
                self.text_size(len(text) + count * max(0, len(new) - len(old)))
        return getattr(text, name)(*args, **kwargs)

    def text_size(self, size: int) -> None:
        if size > MAX_XACRO_SEQUENCE:
            raise XacroRefused(f"a string of {size} characters is too long")

    def size(self, value: Any) -> int:
        """The items and characters of ``value``, nested containers counted through (a list
        of 10**7 references to one list of 10**7 items is short, its text is not); each
        container is walked once, and the count stops past :data:`MAX_XACRO_SEQUENCE`."""
        memo: dict[int, int] = {}
        containers = (list, tuple, set, frozenset, dict)

        def count(item: Any) -> int:
            if isinstance(item, (str, bytes)):
                return len(item)
            if not isinstance(item, containers):
                return 1
            known = memo.get(id(item))
            if known is not None:
                return known
            memo[id(item)] = MAX_XACRO_SEQUENCE + 1  # a cycle counts as too long
            children = [*item.keys(), *item.values()] if isinstance(item, dict) else item
            total = len(children)
            for child in children:
                if isinstance(child, (str, bytes, *containers)):
                    total += count(child)
                    if total > MAX_XACRO_SEQUENCE:
                        break
            memo[id(item)] = total
            return total

        try:
            return count(value)
        except RecursionError:
            return MAX_XACRO_SEQUENCE + 1

    def checked(self, value: Any) -> Any:
        """An expression's result, which xacro turns into text, bounded."""
        if isinstance(value, (list, tuple, set, frozenset, dict)):
            size = self.size(value)
            if size > MAX_XACRO_SEQUENCE:
                raise XacroRefused(f"a value of more than {MAX_XACRO_SEQUENCE} items is too long")
        return value

    def guarded(self, value: Any) -> Any:
        """``value``, or its bounded stand-in when it is a function that can build huge
        results (``str``, ``repr`` of nested lists; ``factorial``, ``comb``, ``perm``,
        ``prod``, ``lcm``; ``sum`` of lists)."""
        if value is str or value is repr:
            return functools.partial(self.stringify, value)
        if value is sum:
            return self.sum
        if any(value is function for function in _INTEGER_FUNCTIONS):
            return functools.partial(self.integer_function, value)
        return value

    def stringify(self, function: Any, *args: Any, **kwargs: Any) -> Any:
        if args and not isinstance(args[0], (str, bytes)):
            self.text_size(3 * self.size(args[0]))
        return function(*args, **kwargs)

    def sum(self, iterable: Any, start: Any = 0) -> Any:
        if not isinstance(start, (list, tuple)):  # numbers: the built-in's own summation
            return sum(iterable, start)
        items = list(self.iter(iterable))  # sum(lists, []) copies quadratically: chain them
        length = len(start) + sum(len(i) if isinstance(i, (list, tuple)) else 0 for i in items)
        if length > MAX_XACRO_SEQUENCE:
            raise XacroRefused(f"a sequence of {length} items is too long")
        if all(type(item) is type(start) for item in items):
            return type(start)(itertools.chain(start, *items))
        return sum(items, start)  # mixed types: the built-in's own error

    def integer_function(self, function: Any, *args: Any) -> Any:
        """``math.factorial``, ``comb``, ``perm``, ``prod``, ``lcm`` with the result's bits
        estimated first (n! has about n log2 n bits)."""
        numbers = [a for a in args if isinstance(a, int)]
        bits: float
        if function is math.prod or function is math.lcm:
            items = list(self.iter(args[0])) if function is math.prod and args else numbers
            bits = sum(abs(int(i)).bit_length() for i in items if isinstance(i, int))
            args = (items, *args[1:]) if function is math.prod else args
        elif function is math.factorial and numbers:
            n = numbers[0]
            bits = n * math.log2(n) if n > 1 else 0
        elif numbers:  # comb(n, k), perm(n, k): at most k log2 n bits
            n = numbers[0]
            k = numbers[1] if len(numbers) > 1 else n
            if function is math.comb:
                k = min(k, n - k)
            bits = max(k, 0) * math.log2(n) if n > 1 else 0
        else:
            bits = 0
        if bits > MAX_XACRO_INT_BITS:
            raise XacroRefused(f"{function.__name__}{tuple(args)!r:.60} is too large")
        return function(*args)

    def lshift(self, a: Any, b: Any) -> Any:
        if isinstance(b, int) and b > MAX_XACRO_INT_BITS:
            raise XacroRefused(f"<< {b} is too large")
        return a << b

    def range(self, *args: Any) -> range:
        found = range(*args)
        if len(found) > MAX_XACRO_SEQUENCE:
            raise XacroRefused(f"a range of {len(found)} numbers is too long")
        return found

    def iter(self, iterable: Any) -> Iterator[Any]:
        for item in iterable:
            self.budget.step()
            yield item

    def tick(self, value: Any) -> Any:
        self.budget.step()
        return value

    def helpers(self) -> dict[str, Any]:
        return {
            f"_tsmc_{name}": getattr(self, name)
            for name in (
                "getattr",
                "getitem",
                "pow",
                "mul",
                "lshift",
                "add",
                "mod",
                "format",
                "iter",
                "tick",
            )
        }


class _Scope(dict):  # type: ignore[type-arg]
    """The globals of a guarded expression: the helpers, then xacro's symbols; no built-ins."""

    def __init__(self, symbols: Any, helpers: Mapping[str, Any], runtime: _Runtime) -> None:
        super().__init__()
        dict.__setitem__(self, "__builtins__", {})
        self.symbols = symbols
        self.extra = dict(helpers)
        self.extra["range"] = runtime.range
        self.runtime = runtime

    def __getitem__(self, key: str) -> Any:
        if key == "__builtins__":
            return {}
        if key in self.extra:
            return self.extra[key]
        return self.runtime.guarded(self.symbols[key])


def guarded_eval(expression: str, symbols: Any, runtime: _Runtime) -> Any:
    """Evaluate a xacro expression under the rules of the module.

    Raises:
        XacroRefused: If it leaves the allowed subset or its bounds.
    """
    tree = _Guard().visit(check_expression(expression))
    code = compile(ast.fix_missing_locations(tree), "<expression>", "eval")
    scope = _Scope(symbols, runtime.helpers(), runtime)
    return runtime.checked(eval(code, scope))  # checked and guarded above


@contextlib.contextmanager
def _patched(
    xacro: Any, substitution_args: Any, folders: MeshFolders, budget: _Budget
) -> Iterator[None]:
    """xacro with tsmc_pin's file access, package lookup, environment and evaluator."""
    runtime = _Runtime(budget, (xacro.Table, xacro.YamlDictWrapper))
    symbols = xacro._global_symbols
    load_yaml = _contained_load_yaml(folders, budget, xacro)
    find = _find_package(folders)

    def safe_eval(expr: str, globals: Any, locals: Any = None) -> Any:
        return guarded_eval(expr, globals if locals is None else locals, runtime)

    def substitution_eval(expr: str, context: dict[str, Any]) -> str:
        values = {
            "true": True,
            "false": False,
            "True": True,
            "False": False,
            "list": list,
            "dict": dict,
            "map": map,
            "str": str,
            "float": float,
            "int": int,
            "find": find,
            "env": _no_env,
            "optenv": _optenv_default,
            "arg": lambda name: substitution_args.convert_value(
                substitution_args._eval_arg(name, context.get("arg", {})), "auto"
            ),
            "dirname": lambda: substitution_args._eval_dirname(None),
        }
        values.update((k, v) for k, v in vars(math).items() if not k.startswith("_"))
        names = _ArgNames(context.get("arg", {}), values, substitution_args)
        return str(guarded_eval(expr, names, runtime))

    original_call = xacro.handle_macro_call

    def handle_macro_call(node: Any, macros: Any, symbols: Any) -> Any:
        handled = original_call(node, macros, symbols)
        if handled:
            budget.macro_call()
        return handled

    replacements = [
        (xacro, "safe_eval", safe_eval),
        (xacro, "parse", _contained_parse(folders, budget, xacro.parse)),
        (xacro, "glob", _ContainedGlob(folders)),
        (xacro, "load_yaml", load_yaml),
        (xacro, "handle_macro_call", handle_macro_call),
        (xacro, "verbosity", 1),
        (substitution_args, "_eval", substitution_eval),
        (substitution_args, "_eval_find", find),
        (substitution_args, "_eval_env", _no_env),
        (substitution_args, "_eval_optenv", _optenv_default),
        (substitution_args, "_eval_dirname", _current_dirname(xacro)),
    ]
    python, namespace = symbols["python"], symbols["xacro"]
    # Entries of xacro's symbol tables: None removes one (python.type and python.vars reach
    # every class of the process; the tables can be read as dicts, so they must not be there).
    table_entries = [
        (symbols, "load_yaml", load_yaml),
        (namespace, "load_yaml", load_yaml),
        (symbols, "range", runtime.range),
        (python, "range", runtime.range),
        *((python, name, None) for name in _DENIED_NAMES),
    ]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in replacements]
    saved_entries = [(table, key, dict.get(table, key)) for table, key, _ in table_entries]
    try:
        for owner, name, value in replacements:
            setattr(owner, name, value)
        for table, key, value in table_entries:
            if value is None:
                dict.pop(table, key, None)
            else:
                dict.__setitem__(table, key, value)
        yield
    finally:
        for owner, name, value in saved:
            setattr(owner, name, value)
        for table, key, value in saved_entries:
            if value is None:
                dict.pop(table, key, None)
            else:
                dict.__setitem__(table, key, value)


class _ArgNames(dict):  # type: ignore[type-arg]
    """The names of ``$(eval ...)``: its functions, then the ``<xacro:arg>`` values."""

    def __init__(self, args: Mapping[str, str], functions: Mapping[str, Any], sa: Any) -> None:
        super().__init__()
        self.args = args
        self.functions = functions
        self.sa = sa

    def __getitem__(self, key: str) -> Any:
        if key in self.functions:
            return self.functions[key]
        return self.sa.convert_value(self.args[key], "auto")
