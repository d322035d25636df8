"""The Python API explains itself: ``help()`` on every native class describes each constructor
parameter, and the stubs (what editors show) carry the run-time docstrings."""

from __future__ import annotations

import importlib.util
import inspect
import pydoc
import sys
from pathlib import Path
from types import ModuleType

import pytest

import wheelleg
from wheelleg import _native

ROOT = Path(__file__).resolve().parents[2]
STUB_DIR = ROOT / "python" / "wheelleg" / "_native"
SYNC_SCRIPT = ROOT / "python" / "tools" / "sync_stub_docs.py"


def native_classes() -> list[type]:
    """Every class of ``wheelleg._native`` and its ``emulator`` submodule, errors excepted."""
    found = []
    for module in (_native, _native.emulator):
        for name in sorted(dir(module)):
            obj = getattr(module, name)
            if isinstance(obj, type) and not issubclass(obj, BaseException):
                found.append(obj)
    return found


def constructor_parameters(cls: type) -> list[str]:
    return list(inspect.signature(cls).parameters)


CONSTRUCTIBLE = [cls for cls in native_classes() if constructor_parameters(cls)]


def test_the_classes_with_constructor_parameters_are_found() -> None:
    names = {cls.__name__ for cls in CONSTRUCTIBLE}
    expected = {
        "Pipeline",
        "ImmobilityDetector",
        "ReconfigController",
        "SimConfig",
        "ClosedLoop",
        "Ssc32",
        "Maestro",
        "RoboClaw",
        "Sabertooth",
        "CameraModel",
        "Verdict",
        "GroundSignature",
        "RoboClawEmulator",
        "SabertoothEmulator",
        "MaestroEmulator",
    }
    assert expected <= names, expected - names


@pytest.mark.parametrize("cls", CONSTRUCTIBLE, ids=lambda c: c.__name__)
def test_help_describes_every_constructor_parameter(cls: type) -> None:
    """pyo3 drops the doc comment of ``#[new]``, so the class docstring carries the parameters:
    each is named as `name` in ``inspect.getdoc(cls)`` and so in ``help(cls)``."""
    doc = inspect.getdoc(cls) or ""
    missing = [p for p in constructor_parameters(cls) if f"`{p}`" not in doc]
    assert not missing, f"help({cls.__name__}) does not describe {missing}"
    shown = pydoc.render_doc(cls, renderer=pydoc.plaintext)
    first_parameter = constructor_parameters(cls)[0]
    assert f"`{first_parameter}`" in shown
    assert "Create and return a new object" not in shown.split("Methods defined here")[0]


def native_callables() -> list[tuple[str, object]]:
    """Every public function of the native modules and every public method of their classes."""
    found: list[tuple[str, object]] = []
    for module in (_native, _native.emulator):
        for name in sorted(dir(module)):
            obj = getattr(module, name)
            if callable(obj) and not isinstance(obj, type) and not name.startswith("_"):
                found.append((name, obj))
    for cls in native_classes():
        for name in sorted(vars(cls)):
            if not name.startswith("_") and callable(getattr(cls, name)):
                found.append((f"{cls.__name__}.{name}", getattr(cls, name)))
    return found


def parameters_of(obj: object) -> list[str]:
    try:
        signature = inspect.signature(obj)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return []
    return [p for p in signature.parameters if p not in ("self", "cls")]


WITH_PARAMETERS = [(name, obj) for name, obj in native_callables() if parameters_of(obj)]


def test_the_functions_and_methods_with_parameters_are_found() -> None:
    names = {name for name, _ in WITH_PARAMETERS}
    assert {"synth_scene", "run_experiment", "Pipeline.process", "Ssc32.group_move"} <= names
    assert len(WITH_PARAMETERS) > 40


@pytest.mark.parametrize(("name", "obj"), WITH_PARAMETERS, ids=[n for n, _ in WITH_PARAMETERS])
def test_help_describes_every_function_and_method_parameter(name: str, obj: object) -> None:
    doc = inspect.getdoc(obj) or ""
    missing = [p for p in parameters_of(obj) if f"`{p}`" not in doc]
    assert not missing, f"help({name}) does not describe {missing}"


def test_help_on_the_pipeline_explains_the_detector_parameters() -> None:
    shown = pydoc.render_doc(wheelleg.ImmobilityDetector, renderer=pydoc.plaintext)
    for text in (
        "`horizon_tolerance`: rows the horizon may move",
        "`landmark_tolerance`: pixels a matched landmark's centroid may move",
        "`match_radius`: the largest centroid distance (pixels)",
        "`min_area_ratio`: the smallest `min(area) / max(area)`",
        "`max_landmarks`: how many of the largest are compared",
        "`history_len`: frame summaries kept to span `tau`",
    ):
        assert text in " ".join(shown.split()), text
    pipeline = inspect.getdoc(wheelleg.Pipeline) or ""
    assert "help(wheelleg.ImmobilityDetector)" in pipeline


# --- the stubs carry the run-time docstrings ------------------------------------------------------


def sync_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("sync_stub_docs", SYNC_SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up
    spec.loader.exec_module(module)
    return module


SYNC = sync_script()


@pytest.mark.parametrize(("stub", "module"), sorted(SYNC.STUBS.items()))
def test_the_stub_docstrings_are_the_run_time_ones(stub: str, module: str) -> None:
    """Run ``python python/tools/sync_stub_docs.py`` after changing a doc comment in
    crates/pybind/src."""
    runtime = SYNC.runtime_module(module)
    text = (STUB_DIR / stub).read_text(encoding="utf-8")
    problems = SYNC.mismatches(text, runtime)
    assert not problems, "\n".join(problems)
    checked = list(SYNC.targets(text, runtime))
    with_doc = [t for t in checked if t.doc]
    assert len(with_doc) > (150 if stub == "__init__.pyi" else 8)


def test_a_stub_member_gets_the_docstring_of_its_run_time_object() -> None:
    text = (STUB_DIR / "__init__.pyi").read_text(encoding="utf-8")
    docs = {t.qualname: t.doc for t in SYNC.targets(text, _native)}
    assert docs["Pipeline"] == inspect.getdoc(wheelleg.Pipeline)
    assert docs["Pipeline.process"] == inspect.getdoc(wheelleg.Pipeline.process)
    assert docs["GroundSignature.mean"] == inspect.getdoc(wheelleg.GroundSignature.mean)
    assert docs["denoise"] == inspect.getdoc(wheelleg.denoise)
    # a stub-only base class's member: the text its run-time subclasses share
    assert docs["_ServoController.group_move"] == inspect.getdoc(wheelleg.Maestro.group_move)
    assert docs["_ServoController.group_move"] == inspect.getdoc(wheelleg.Ssc32.group_move)
    # constructors: pyo3 gives CPython's generic text, so the class docstring says it all
    assert docs["Pipeline.__new__"] is None


def test_a_missing_or_stale_stub_docstring_is_found_and_rewritten() -> None:
    text = (STUB_DIR / "__init__.pyi").read_text(encoding="utf-8")
    process_doc = inspect.getdoc(wheelleg.Pipeline.process)
    reset_doc = inspect.getdoc(wheelleg.Pipeline.reset_detector)
    assert process_doc
    assert reset_doc
    first_line = process_doc.splitlines()[0]
    assert first_line in text
    stale = text.replace(first_line, "Something else.", 1)
    assert SYNC.mismatches(stale, _native) == [
        "Pipeline.process: the stub's docstring differs from the module's"
    ]
    with_doc = f'    def reset_detector(self) -> None:\n        """{reset_doc}"""\n'
    assert with_doc in text
    bare = text.replace(with_doc, "    def reset_detector(self) -> None: ...\n", 1)
    assert SYNC.mismatches(bare, _native) == ["Pipeline.reset_detector: the stub has no docstring"]
    for broken in (stale, bare):
        assert SYNC.rewrite(broken, _native) == text


def test_rewriting_adds_docstrings_to_bare_stubs() -> None:
    stub = (
        "class GroundSignature:\n"
        "    def __new__(cls, mean: float, std: float, count: int = 0) -> GroundSignature:\n"
        '        """Stale."""\n'
        "    @property\n"
        "    def mean(self) -> float: ...\n"
        "\n"
        "def noise_sigma(frame: object, first_row: int = 0) -> float | None: ...\n"
    )
    assert len(SYNC.mismatches(stub, _native)) == 4
    fixed = SYNC.rewrite(stub, _native)
    assert SYNC.mismatches(fixed, _native) == []
    compile(fixed, "<stub>", "exec")
    assert '"""Stale."""' not in fixed
    assert fixed.count('"""') >= 6
