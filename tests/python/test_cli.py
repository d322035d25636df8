"""The ``wheelleg`` command line end to end on generated frames and a generated video."""

from __future__ import annotations

import argparse
import csv
import importlib.metadata
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from frames import HORIZON, ROCKS, known_frame

import wheelleg
from wheelleg.cli import THESIS_TABLE_2, build_parser, main

cv2 = pytest.importorskip("cv2")
pytest.importorskip("matplotlib")


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def bgr(gray: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.repeat(gray[:, :, None], 3, axis=2))


# --- analyze -----------------------------------------------------------------------------------


def test_analyze_writes_a_figure_and_a_json_line_per_image(tmp_path: Path) -> None:
    first = tmp_path / "rocks.png"
    cv2.imwrite(str(first), bgr(known_frame()))
    second = tmp_path / "plain.png"
    cv2.imwrite(str(second), known_frame(rocks=()))
    out_dir = tmp_path / "out"
    code, out, err = run("analyze", str(first), str(second), "--out", str(out_dir))
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 2
    records = [json.loads(line) for line in lines]
    assert records[0]["image"] == str(first)
    assert records[0]["horizon"]["row"] == HORIZON
    assert records[0]["landmark_pixels"] == sum(r.area for r in ROCKS)
    assert records[1]["landmark_pixels"] == 0
    assert records[0]["region_count"] == len(ROCKS)
    assert [r["area"] for r in records[0]["regions"]] == sorted(
        (r.area for r in ROCKS), reverse=True
    )
    assert "verdict" not in records[0]
    assert records[0]["width"] == 80
    for record in records:
        figure = Path(record["figure"])
        assert figure.parent == out_dir
        assert cv2.imread(str(figure)) is not None
    saved = (out_dir / "analysis.jsonl").read_text().splitlines()
    assert saved == lines


def test_analyze_resizes_and_reports_bad_images(tmp_path: Path) -> None:
    image = tmp_path / "big.png"
    big = cv2.resize(known_frame(), (320, 240), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(image), big)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"nope")
    code, out, err = run(
        "analyze",
        str(image),
        str(broken),
        str(tmp_path / "missing.png"),
        "--out",
        str(tmp_path / "o"),
        "--size",
        "80x60",
    )
    assert code == 1
    record = json.loads(out.strip())
    assert (record["width"], record["height"]) == (80, 60)
    assert record["horizon"]["row"] == HORIZON
    assert "broken.png" in err
    assert "missing.png" in err
    assert "Traceback" not in err


def test_analyze_max_regions(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "r.png"), known_frame())
    code, out, _ = run(
        "analyze", str(tmp_path / "r.png"), "--out", str(tmp_path), "--max-regions", "1"
    )
    assert code == 0
    record = json.loads(out)
    assert record["region_count"] == 2
    assert [r["area"] for r in record["regions"]] == [max(r.area for r in ROCKS)]


def test_same_names_in_two_folders_get_two_figures(tmp_path: Path) -> None:
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        cv2.imwrite(str(tmp_path / sub / "x.png"), known_frame())
    code, out, _ = run(
        "analyze", str(tmp_path / "a/x.png"), str(tmp_path / "b/x.png"), "--out", str(tmp_path)
    )
    assert code == 0
    figures = {json.loads(line)["figure"] for line in out.splitlines()}
    assert len(figures) == 2


# --- watch -------------------------------------------------------------------------------------


def write_stuck_video(path: Path, fps: float, moving_s: float, stuck_s: float) -> None:
    scene = wheelleg.synth_scene(200, 150, seed=11)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (200, 150))
    assert writer.isOpened()
    frames_moving = round(moving_s * fps)
    for i in range(frames_moving + round(stuck_s * fps)):
        offset = 0.05 * min(i, frames_moving)
        writer.write(bgr(scene.render(offset, i)))
    writer.release()


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "rover.avi"
    write_stuck_video(path, fps=10.0, moving_s=7.0, stuck_s=8.0)
    return path


TIMELINE = re.compile(r"^\s*(\d+\.\d+) s  (moving|stuck|unknown)\b")


def timeline_of(out: str) -> list[tuple[float, str]]:
    """The (time, verdict) entries of the timeline ``watch`` printed."""
    found = (TIMELINE.match(line) for line in out.splitlines())
    return [(float(m.group(1)), m.group(2)) for m in found if m]


def test_watch_prints_the_verdict_timeline(video: Path, tmp_path: Path) -> None:
    code, out, err = run("watch", str(video), "--out", str(tmp_path), "--progress")
    assert code == 0, err
    timeline = timeline_of(out)
    kinds = [kind for _, kind in timeline]
    assert kinds == ["unknown", "moving", "stuck"], out
    stuck_at = timeline[2][0]
    # the rover stops at 7 s; with tau = 5 s it is judged stuck by 12 s, not before 7 s
    assert 7.0 <= stuck_at <= 12.5, out
    assert "150 frames" in out
    # the progress bar (the length of a video is known; --progress: stderr is not a terminal)
    assert "150/150 100%" in err
    rows = list(csv.reader((tmp_path / "reports.csv").read_text().splitlines()))
    assert rows[0][:3] == ["frame", "timestamp", "ground_mean"]
    assert len(rows) == 151
    assert rows[-1][7] == "stuck"
    annotated = tmp_path / "annotated.mp4"
    if annotated.exists():
        cap = cv2.VideoCapture(str(annotated))
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        ok, first = cap.read()
        cap.release()
        assert ok
        assert first.shape == (150, 200, 3)
        assert count == 150
    else:
        assert len(list((tmp_path / "annotated").glob("*.png"))) == 150


def test_watch_a_folder_with_fps_and_max_frames(tmp_path: Path) -> None:
    scene = wheelleg.synth_scene(160, 120, seed=2)
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(30):
        cv2.imwrite(str(folder / f"{i:04d}.png"), scene.render(0.0, i))
    code, out, err = run(
        "watch", str(folder), "--fps", "5", "--tau", "2", "--max-frames", "20", "--no-progress"
    )
    assert code == 0, err
    assert err == ""
    assert timeline_of(out) == [(0.0, "unknown"), (2.0, "stuck")], out
    assert "20 frames over 3.80 s" in out


def test_watch_errors(tmp_path: Path) -> None:
    code, _, err = run("watch", str(tmp_path / "missing.mp4"))
    assert code == 2
    assert "no such video" in err
    assert "Traceback" not in err
    code, _, err = run("watch", str(tmp_path), "--fps", "0")
    assert code == 2
    assert "positive" in err
    code, _, err = run("watch", str(tmp_path))
    assert code == 2
    assert "no image files" in err
    code, _, err = run("watch", str(tmp_path), "--tau", "-1")
    assert code == 2
    assert "tau" in err


# --- bench and usage ---------------------------------------------------------------------------


def test_bench_reports_the_three_thesis_sizes() -> None:
    code, out, err = run("bench", "--frames", "5")
    assert code == 0, err
    for (w, h), fps in THESIS_TABLE_2.items():
        line = next(line for line in out.splitlines() if line.split()[:1] == [f"{w}x{h}"])
        fields = line.split()
        assert float(fields[2]) > 0
        assert float(fields[3]) == fps


def test_bench_json() -> None:
    code, out, _ = run("bench", "--frames", "3", "--size", "64x48", "--json")
    assert code == 0
    record = json.loads(out)
    assert (record["width"], record["height"], record["frames"]) == (64, 48, 3)
    assert record["fps"] > 0
    assert record["thesis_fps"] is None


@pytest.mark.parametrize(
    "argv",
    [[], ["fly"], ["analyze", "x.png"], ["bench", "--size", "12"], ["bench", "--frames", "0"]],
)
def test_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert "usage:" in capsys.readouterr().err


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    assert "analyze" in capsys.readouterr().out


def test_console_script_and_module_entry_points(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "wheelleg", "bench", "--frames", "2", "--size", "32x24"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "32x24" in result.stdout


def test_watch_writes_pngs_when_the_codec_is_missing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(4):
        cv2.imwrite(str(folder / f"{i}.png"), known_frame())

    class NoCodec:
        """A VideoWriter whose codec is missing: it never opens."""

        def __init__(self, *args: object) -> None:
            pass

        @staticmethod
        def fourcc(*chars: str) -> int:
            return 0

        def isOpened(self) -> bool:
            return False

        def release(self) -> None:
            pass

    monkeypatch.setattr(cv2, "VideoWriter", NoCodec)
    out_dir = tmp_path / "out"
    code, _, err = run("watch", str(folder), "--out", str(out_dir), "--no-progress")
    assert code == 0, err
    assert "no mp4 codec" in err
    pngs = sorted((out_dir / "annotated").glob("*.png"))
    assert len(pngs) == 4
    assert not (out_dir / "annotated.mp4").exists()
    image = cv2.imread(str(pngs[0]))
    assert image.shape == (60, 80, 3)


def test_analyze_bad_parameters_exit_2(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "r.png"), known_frame())
    code, out, err = run("analyze", str(tmp_path / "r.png"), "--out", str(tmp_path), "--mu1", "3")
    assert code == 2
    assert "mu1" in err
    assert out == ""
    code, _, err = run(
        "analyze", str(tmp_path / "r.png"), "--out", str(tmp_path), "--max-regions", "-1"
    )
    assert code == 2


# --- stderr: the progress bar only on a terminal, OpenCV quiet ------------------------------------


class Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def watch_stderr(video: Path, err: io.StringIO, *flags: str) -> str:
    code = main(
        ["watch", str(video), "--max-frames", "30", *flags], stdout=io.StringIO(), stderr=err
    )
    assert code == 0, err.getvalue()
    return err.getvalue()


def test_watch_draws_no_progress_bar_into_a_file_or_pipe(video: Path) -> None:
    err = watch_stderr(video, io.StringIO())
    assert err == ""


def test_watch_draws_the_progress_bar_on_a_terminal_unless_told_not_to(video: Path) -> None:
    err = watch_stderr(video, Terminal())
    assert "\r" in err
    assert "30/30 100%" in err
    assert watch_stderr(video, Terminal(), "--no-progress") == ""
    forced = watch_stderr(video, io.StringIO(), "--progress")
    assert "30/30 100%" in forced


def watch_camera_0(log_level: str | None) -> list[str]:
    """The stderr lines of ``wheelleg watch 0`` (no camera there), with ``OPENCV_LOG_LEVEL``
    unset or set as given."""
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_LOG_LEVEL"}
    if log_level is not None:
        env["OPENCV_LOG_LEVEL"] = log_level
    result = subprocess.run(
        [sys.executable, "-m", "wheelleg", "watch", "0", "--max-frames", "1"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
        env=env,
    )
    assert result.returncode == 2, result.stderr
    return result.stderr.splitlines()


@pytest.mark.skipif(Path("/dev/video0").exists(), reason="a camera answers at index 0 here")
def test_a_camera_that_does_not_open_is_one_line_on_stderr() -> None:
    lines = watch_camera_0(None)
    assert len(lines) == 1, lines
    assert lines[0].startswith("wheelleg: error: OpenCV could not open 0")
    # the user's own log level is kept: OpenCV's V4L2 and FFmpeg back ends then warn first
    chatty = watch_camera_0("WARNING")
    assert chatty[-1] == lines[0]
    if sys.platform == "linux":
        assert len(chatty) > 1, chatty
        assert all("WARN" in line for line in chatty[:-1])


def test_opencv_s_log_level_is_the_user_s_when_set(monkeypatch: pytest.MonkeyPatch) -> None:
    from wheelleg import sources

    monkeypatch.setenv("OPENCV_LOG_LEVEL", "INFO")
    sources._quiet_opencv()
    assert os.environ["OPENCV_LOG_LEVEL"] == "INFO"
    monkeypatch.delenv("OPENCV_LOG_LEVEL")
    sources._quiet_opencv()
    assert os.environ["OPENCV_LOG_LEVEL"] == "ERROR"


# --- --version and --help -------------------------------------------------------------------------


def test_version_is_the_package_metadata_s() -> None:
    code, out, err = run("--version")
    assert code == 0, err
    assert out == f"wheelleg {importlib.metadata.version('wheelleg')}\n"


def all_parsers(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    found = [(parser.prog, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found.extend(all_parsers(sub))
    return found


def test_every_argument_has_help_text_beyond_its_default() -> None:
    parsers = all_parsers(build_parser())
    assert len(parsers) == 7  # wheelleg and its six commands
    for prog, parser in parsers:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                continue
            name = "/".join(action.option_strings) or action.dest
            text = action.help or ""
            # "(six-leg,four-leg)" alone says the default, not what the option is
            assert re.sub(r"\([^)]*\)", "", text).strip(), f"{prog} {name} has no help text"


def test_help_texts_say_what_the_arguments_are() -> None:
    watch = dict(all_parsers(build_parser()))["wheelleg watch"].format_help()
    assert "a camera index (0), a video file, a stream URL or a folder of images" in " ".join(
        watch.split()
    )
    drive = dict(all_parsers(build_parser()))["wheelleg drive"].format_help()
    assert "crates/rover-hal/examples/rover.toml" in drive  # not broken at its hyphen
