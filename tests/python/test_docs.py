"""The documentation runs as written: README.md's Python examples and ``wheelleg`` command lines,
the examples in the modules' docstrings, and the stubs' constructor docs."""

from __future__ import annotations

import ast
import doctest
import importlib
import io
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import wheelleg
from wheelleg.cli import main
from wheelleg.emulator import RoboClawEmulator, Ssc32Emulator
from wheelleg.sources import VideoSource

cv2 = pytest.importorskip("cv2")
pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
EXAMPLE_CONFIG = ROOT / "crates" / "rover-hal" / "examples" / "rover.toml"
STUBS = ROOT / "python" / "wheelleg" / "_native"


def fenced_blocks(language: str) -> list[str]:
    """The README's fenced code blocks in ``language``, in order."""
    text = README.read_text(encoding="utf-8")
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.DOTALL | re.MULTILINE)


def readme_command_lines() -> list[str]:
    """Every ``wheelleg ...`` line of the README's shell blocks, without its comment."""
    lines = []
    for block in fenced_blocks("sh"):
        for line in block.splitlines():
            command = line.split("#", 1)[0].strip()
            if command.startswith("wheelleg "):
                lines.append(command)
    return lines


def write_scene_image(path: Path, seed: int) -> None:
    """A synthetic terrain photograph (BGR, 320x240) at ``path``."""
    gray = wheelleg.synth_scene(320, 240, seed=seed).render(0.0, 0)
    assert cv2.imwrite(str(path), cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))


VIDEO_FRAMES = 100


def write_video(path: Path) -> None:
    """A 10 s video at 10 fps of a rover that drives for 2 s and then stands still."""
    scene = wheelleg.synth_scene(320, 240, seed=5)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (320, 240))
    assert writer.isOpened()
    for i in range(VIDEO_FRAMES):
        gray = scene.render(0.5 * min(i, 20), i)
        writer.write(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))
    writer.release()


def make_inputs(argv: list[str], where: Path, ports: dict[str, str]) -> None:
    """Create the files a README command line names: images, a video, and the example rover
    configuration with its serial ports replaced by ``ports`` (``{old: new}``)."""
    for arg in argv:
        suffix = Path(arg).suffix.lower()
        if suffix in (".jpg", ".jpeg", ".png"):
            write_scene_image(where / arg, seed=len(arg))
        elif suffix == ".mp4":
            write_video(where / arg)
        elif suffix == ".toml":
            text = EXAMPLE_CONFIG.read_text(encoding="utf-8")
            for old, new in ports.items():
                assert f'port = "{old}"' in text, old
                text = text.replace(f'port = "{old}"', f'port = "{new}"')
            (where / arg).write_text(text, encoding="utf-8")


def option(argv: list[str], name: str) -> str | None:
    return argv[argv.index(name) + 1] if name in argv else None


# --- README.md --------------------------------------------------------------------------------


def test_the_readme_python_examples_run(tmp_path: Path) -> None:
    blocks = fenced_blocks("python")
    assert blocks, "README.md has no ```python block any more: update this test"
    for block in blocks:
        for name in set(re.findall(r"[\w./-]+\.(?:jpg|jpeg|png)", block)):
            write_scene_image(tmp_path / name, seed=3)
        result = subprocess.run(
            [sys.executable, "-c", block],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert result.returncode == 0, f"{block}\n{result.stderr}"
        if "report.verdict.kind" in block:
            # A single frame has nothing `tau` seconds older to compare with.
            assert result.stdout.split()[-1] == "unknown", result.stdout


def test_every_readme_command_line_is_covered() -> None:
    subcommands = {shlex.split(line)[1] for line in readme_command_lines()}
    assert subcommands, "README.md has no `wheelleg ...` command line any more"
    assert subcommands <= {"analyze", "watch", "drive", "bench"}, (
        f"new README command {subcommands}: teach test_a_readme_command_line_runs about it"
    )


@pytest.mark.parametrize("line", readme_command_lines())
def test_a_readme_command_line_runs(line: str, tmp_path: Path) -> None:
    """Each line as written, in a folder holding the files it names. Two stand-ins: the rover's
    serial devices are emulators (the example configuration's ports point at them), and the
    camera, where the line names none, is a recorded video."""
    argv = shlex.split(line)[1:]
    with Ssc32Emulator() as servos, RoboClawEmulator() as motors:
        make_inputs(argv, tmp_path, {"/dev/ttyUSB0": servos.port, "/dev/ttyACM0": motors.port})
        if argv[0] == "drive" and option(argv, "--camera") is None:
            write_video(tmp_path / "camera.mp4")
            argv += ["--camera", "camera.mp4"]
        result = subprocess.run(
            [sys.executable, "-m", "wheelleg", *argv],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        motor_state = motors.state()
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    out = option(argv, "--out")
    if argv[0] == "analyze":
        assert out is not None
        images = [a for a in argv[1:] if Path(a).suffix.lower() in (".jpg", ".png")]
        for image in images:
            assert (tmp_path / out / f"{Path(image).stem}_fig8.png").is_file()
        records = (tmp_path / out / "analysis.jsonl").read_text().splitlines()
        assert len(records) == len(images)
        assert len(result.stdout.splitlines()) == len(images)
    elif argv[0] == "watch":
        assert out is not None
        assert (tmp_path / out / "annotated.mp4").is_file()
        rows = (tmp_path / out / "reports.csv").read_text().splitlines()
        assert len(rows) == 1 + VIDEO_FRAMES
        # Standing still from 2 s on: from about 7 s the frame 5 s earlier looks the same.
        assert "stuck" in result.stdout
    elif argv[0] == "drive" and "--dry-run" in argv:
        assert "[dry-run] motors set_duty" in result.stdout
        assert motor_state["commands"] == []
    elif argv[0] == "drive":
        # Driven on the wheels, and stopped when the video ended.
        assert "duty M1 M2 (34)" in motor_state["commands"]
        assert motor_state["stopped"]
    elif argv[0] == "bench":
        for size in ("200x150", "320x240", "640x480"):
            assert size in result.stdout


# --- docstrings and stubs -----------------------------------------------------------------------


@pytest.mark.parametrize("module", ["wheelleg.emulator", "wheelleg.sim", "wheelleg.sources"])
def test_module_doc_examples_run(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), raise_on_error=False)
    assert result.attempted > 0
    assert result.failed == 0


@pytest.mark.parametrize("stub", ["__init__.pyi", "emulator.pyi"])
def test_every_stub_constructor_documents_its_parameters(stub: str) -> None:
    """Editors show the stubs: the docstring of each class with a ``__new__`` names every
    parameter of it. (pyo3 gives every ``__new__`` CPython's generic docstring, so the
    parameters are in the class docstring, at run time as in the stubs: test_help.py.)"""
    tree = ast.parse((STUBS / stub).read_text(encoding="utf-8"))
    checked = 0
    for cls in (node for node in tree.body if isinstance(node, ast.ClassDef)):
        for fn in cls.body:
            if not (isinstance(fn, ast.FunctionDef) and fn.name == "__new__"):
                continue
            args = fn.args
            names = [a.arg for a in [*args.posonlyargs, *args.args, *args.kwonlyargs]][1:]
            doc = ast.get_docstring(cls) or ""
            assert doc, f"{cls.name} has no docstring"
            missing = [n for n in names if f"`{n}`" not in doc]
            assert not missing, f"{cls.name}'s docstring does not describe {missing}"
            checked += 1
    assert checked > 0


# --- messages that say what to do -----------------------------------------------------------------


def test_a_missing_configuration_points_at_the_example(tmp_path: Path) -> None:
    out, err = io.StringIO(), io.StringIO()
    code = main(
        ["drive", "--config", str(tmp_path / "rover.toml"), "--dry-run"], stdout=out, stderr=err
    )
    assert code == 2
    message = err.getvalue()
    assert "rover.toml" in message
    hint = "crates/rover-hal/examples/rover.toml"
    assert hint in message
    assert (ROOT / hint).is_file()


def test_a_camera_index_that_does_not_open_says_what_else_works() -> None:
    with pytest.raises(wheelleg.FrameError, match="no camera answers at that index") as caught:
        VideoSource(987)
    assert "a video file" in str(caught.value)
