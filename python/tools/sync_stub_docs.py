"""Copy the run-time docstrings of ``wheelleg._native`` into its type stubs.

The docstrings of the Rust extension are its doc comments (crates/pybind/src); the stubs
(python/wheelleg/_native/*.pyi) are what editors show, so they carry the same text. This script
writes, into each stub, the docstring of every class, function, method and property that the
built module has:

- a stub class or function that exists at run time gets the run-time docstring (none if the
  run-time object has none);
- a member of a stub-only base class (``_Device``, ``_Emulator``, ...) gets the docstring its
  run-time subclasses share (all of them must agree);
- ``__new__`` gets none: pyo3 gives every constructor CPython's generic docstring, so the
  constructor's parameters are described in the class docstring;
- slot methods (``__len__``, ``__eq__``, ...) keep theirs: at run time they are CPython's slot
  wrappers with CPython's generic text.

Everything else in the stubs (signatures, types, comments, the module docstrings and the
docstrings of stub-only classes) is left as it is.

Run it against an installed build, from the repository root::

    python python/tools/sync_stub_docs.py          # rewrite the stubs
    python python/tools/sync_stub_docs.py --check  # exit 1, listing what differs

``tests/python/test_stub_docs.py`` fails while a stub differs from the build it runs on.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import subprocess
import sys
import types
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

#: The stubs, beside the package, and the run-time module each describes.
STUB_DIR = Path(__file__).resolve().parents[1] / "wheelleg" / "_native"
STUBS = {"__init__.pyi": "wheelleg._native", "emulator.pyi": "wheelleg._native.emulator"}

#: The line length of the project (pyproject.toml, ``[tool.ruff]``).
LINE_LENGTH = 100


def runtime_module(name: str) -> types.ModuleType:
    """The built module ``name`` (the ``emulator`` submodule is an attribute of ``_native``)."""
    native = importlib.import_module("wheelleg._native")
    if name == "wheelleg._native":
        return native
    return getattr(native, name.rsplit(".", 1)[1])


def _clean(doc: str | None) -> str | None:
    """``doc`` as ``inspect.getdoc`` gives it (indentation removed), or None if it is empty."""
    if not doc:
        return None
    return inspect.cleandoc(doc) or None


def _member_doc(cls: type, name: str) -> tuple[bool, str | None]:
    """(whether ``cls`` has ``name`` with a docstring of its own, the docstring)."""
    if name == "__new__":
        return True, None
    raw = inspect.getattr_static(cls, name, None)
    if raw is None:
        return False, None
    if isinstance(raw, types.WrapperDescriptorType):
        return False, None  # a slot: CPython's generic text
    if isinstance(raw, (staticmethod, classmethod)):
        raw = raw.__func__
    return True, _clean(getattr(raw, "__doc__", None))


@dataclass
class Target:
    """One stub definition and the docstring it must have."""

    qualname: str
    node: ast.ClassDef | ast.FunctionDef
    doc: str | None


def _stub_docstring(node: ast.ClassDef | ast.FunctionDef) -> str | None:
    return _clean(ast.get_docstring(node, clean=False))


def targets(stub: str, module: types.ModuleType) -> Iterator[Target]:
    """Every definition of the stub text ``stub`` whose docstring comes from ``module``."""
    tree = ast.parse(stub)
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    # The run-time classes deriving from each stub-only base, as the stub declares them.
    subclasses: dict[str, list[type]] = {}
    for node in classes.values():
        runtime = getattr(module, node.name, None)
        for base in node.bases:
            if isinstance(base, ast.Name) and isinstance(runtime, type):
                subclasses.setdefault(base.id, []).append(runtime)
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            fn = getattr(module, node.name, None)
            if fn is not None:
                yield Target(node.name, node, _clean(fn.__doc__))
        elif isinstance(node, ast.ClassDef):
            runtime = getattr(module, node.name, None)
            if isinstance(runtime, type):
                yield Target(node.name, node, _clean(runtime.__doc__))
                owners = [runtime]
            else:
                owners = subclasses.get(node.name, [])
            if not owners:
                continue
            for member in node.body:
                if not isinstance(member, ast.FunctionDef):
                    continue
                found = [_member_doc(owner, member.name) for owner in owners]
                docs = {doc for has, doc in found if has}
                if not any(has for has, _ in found):
                    continue
                if len(docs) > 1:
                    raise SystemExit(
                        f"{node.name}.{member.name}: its run-time classes disagree on the "
                        f"docstring; give each class its own stub method: {sorted(map(str, docs))}"
                    )
                yield Target(f"{node.name}.{member.name}", member, docs.pop())


def mismatches(stub: str, module: types.ModuleType) -> list[str]:
    """What differs between the docstrings of the stub text ``stub`` and ``module``."""
    out = []
    for t in targets(stub, module):
        have = _stub_docstring(t.node)
        if have != t.doc:
            if have is None:
                out.append(f"{t.qualname}: the stub has no docstring")
            elif t.doc is None:
                out.append(f"{t.qualname}: the stub has a docstring, the module none")
            else:
                out.append(f"{t.qualname}: the stub's docstring differs from the module's")
    return out


def _literal(doc: str, indent: int) -> list[str]:
    """The lines of a triple-quoted docstring holding ``doc`` at ``indent`` columns."""
    text = doc.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')
    if text.endswith('"'):
        text = text[:-1] + '\\"'
    pad = " " * indent
    lines = text.split("\n")
    if len(lines) == 1 and indent + len(text) + 6 <= LINE_LENGTH:
        return [f'{pad}"""{text}"""']
    if indent + 3 + len(lines[0]) <= LINE_LENGTH:
        head = [f'{pad}"""{lines[0]}']
    else:
        head = [f'{pad}"""', f"{pad}{lines[0]}"]
    body = [f"{pad}{line}" if line else "" for line in lines[1:]]
    return [*head, *body, f'{pad}"""']


def rewrite(stub: str, module: types.ModuleType) -> str:
    """``stub`` with every docstring taken from ``module``."""
    lines = stub.split("\n")
    edits: list[tuple[int, int, list[str]]] = []  # (first line, end line, new lines), 0-based
    for t in targets(stub, module):
        if _stub_docstring(t.node) == t.doc:
            continue
        node = t.node
        indent = node.col_offset + 4
        first = node.body[0]
        has_doc = ast.get_docstring(node, clean=False) is not None
        new = _literal(t.doc, indent) if t.doc is not None else []
        if has_doc:
            start, end = first.lineno - 1, first.end_lineno or first.lineno
            if not new and not node.body[1:]:
                # The docstring was the whole body: `def f(...) -> T: ...` again.
                header = start - 1
                edits.append((header, end, [lines[header] + " ..."]))
            else:
                edits.append((start, end, new))
            continue
        # No docstring yet: the body is `...` (a one-line body after the colon) or statements.
        if (
            isinstance(first, ast.Expr)
            and isinstance(first.value, ast.Constant)
            and first.value.value is Ellipsis
            and len(node.body) == 1
        ):
            row = first.lineno - 1
            head = lines[row][: first.col_offset].rstrip()
            if head.strip():
                # `def f(...) -> T: ...`: drop the `...`, the docstring is the body.
                edits.append((row, row + 1, [head, *new]))
            else:
                edits.append((row, row + 1, new))
        else:
            # A class with members and no docstring: the docstring and a blank line go first.
            edits.append((first.lineno - 1, first.lineno - 1, [*new, ""]))
    # Bottom up, so that the line numbers still hold; at one line, a replacement goes before an
    # insertion there (a class's new docstring above its first member's edit).
    for start, end, new in sorted(edits, key=lambda e: (e[0], e[1]), reverse=True):
        lines[start:end] = new
    return "\n".join(lines)


def _ruff_format(paths: list[Path]) -> None:
    """Format the rewritten stubs as the project does (a long signature may need wrapping)."""
    try:
        subprocess.run([sys.executable, "-m", "ruff", "format", *map(str, paths)], check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"could not run ruff format ({exc}): run it on the stubs", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--check", action="store_true", help="change nothing; exit 1 listing what differs"
    )
    args = parser.parse_args(argv)
    status = 0
    rewritten = []
    for name, module_name in STUBS.items():
        path = STUB_DIR / name
        text = path.read_text(encoding="utf-8")
        module = runtime_module(module_name)
        if args.check:
            for problem in mismatches(text, module):
                print(f"{path.name}: {problem}", file=sys.stderr)
                status = 1
            continue
        new = rewrite(text, module)
        if new != text:
            path.write_text(new, encoding="utf-8")
            rewritten.append(path)
            print(f"rewrote {path.name}")
    if rewritten:
        _ruff_format(rewritten)
    for name, module_name in STUBS.items():
        path = STUB_DIR / name
        for problem in mismatches(path.read_text(encoding="utf-8"), runtime_module(module_name)):
            print(f"{path.name}: still: {problem}", file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(main())
