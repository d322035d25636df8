"""The digital twin from Python: the bindings (SimConfig, ClosedLoop, run_sim, run_experiment),
``wheelleg sim`` and ``wheelleg experiment`` end to end."""

from __future__ import annotations

import csv
import io
import itertools
import json
import threading
from pathlib import Path

import numpy as np
import pytest

import wheelleg
from wheelleg.cli import main
from wheelleg.sim import (
    DETECTION_NAME,
    GIF_NAME,
    PLOT_NAME,
    TIMELINE_CSV_NAME,
    ClosedLoop,
    ExperimentResult,
    SimConfig,
    annotate_frame,
    banner_height,
    record,
    run_experiment,
    run_sim,
    steady_grey,
)

Image = pytest.importorskip("PIL.Image")
pytest.importorskip("matplotlib")

TILE_COURSE = """
name = "tile-strip"
description = "Two metres of tiled floor."
start_x = 0.0

[[zones]]
kind = "tile"
length = 2.0
"""


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def demo() -> wheelleg.sim.SimResult:
    """The demo run (solid ground then a dune, four-leg gait): under a second of real time."""
    return run_sim(SimConfig())


# --- bindings: configuration -------------------------------------------------------------------


def test_config_defaults_are_the_demo() -> None:
    c = SimConfig()
    assert (c.course, c.gait, c.lighting_percent) == ("solid-then-dune", "four-leg", 100)
    assert (c.width, c.height, c.fps, c.duration_s, c.seed) == (200, 150, 10.0, 240.0, 1)
    assert c.stop_past_barriers_m == pytest.approx(0.3)
    assert set(SimConfig.builtin_courses()) == {"tile-obstacle", "sand", "solid-then-dune"}
    kinds = [z["kind"] for z in c.zones]
    assert "dune" in kinds
    dune = next(z for z in c.zones if z["kind"] == "dune")
    assert dune["stalls_wheels"]
    assert c.start_x < dune["start"] < dune["end"] <= c.end_x


def test_config_accepts_names_percentages_and_gait_objects() -> None:
    assert SimConfig(lighting="lamp").lighting_percent == 50
    assert SimConfig(lighting="5%").lighting_percent == 5
    assert SimConfig(lighting=50).lighting_percent == 50
    assert SimConfig(confirm_stuck_s=0.0).confirm_stuck_s == 0.0
    assert SimConfig(gait=wheelleg.Gait.builtin("six-leg")).gait == "six-leg"
    custom = SimConfig(course_toml=TILE_COURSE, featureless=True, seed=9)
    assert (custom.course, custom.featureless, custom.seed) == ("tile-strip", True, 9)
    assert custom.end_x == pytest.approx(2.0)
    assert "SimConfig(course='tile-strip'" in repr(custom)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"course": "moon"}, "moon"),
        ({"course_toml": "name = [broken"}, "TOML"),
        ({"course_toml": 'name = "x"\n[[zones]]\nkind = "lava"\nlength = 1.0\n'}, "lava"),
        ({"gait": "eight-leg"}, "eight-leg"),
        ({"gait": 3}, "gait"),
        ({"lighting": 42}, "5, 50 or 100"),
        ({"lighting": True}, "5, 50 or 100"),
        ({"lighting": "candle"}, "candle"),
        ({"fps": 0.0}, "fps"),
        ({"fps": 1000.0}, "fps"),
        ({"duration_s": -1.0}, "duration_s"),
        ({"duration_s": float("nan")}, "duration_s"),
        ({"width": 0}, "width"),
        ({"height": -3}, "height"),
        ({"seed": -1}, "seed"),
        ({"seed": 2**64}, "seed"),
        ({"width": 100_000, "height": 100_000}, "larger"),
        ({"width": 5000, "height": 5000}, "larger"),
        ({"stop_past_barriers_m": -0.5}, "stop_past_barriers_m"),
        ({"physics_dt": 0.0}, "physics_dt"),
        ({"confirm_stuck_s": -1.0}, "confirm_stuck_s"),
        ({"keep_frames": -1}, "keep_frames"),
        ({"keep_frames": 10, "keep_changes": 0}, "keep_changes"),
        ({"keep_frames": 10**8}, "keep_frames"),
        ({"frame_loss": 1.0}, "frame_loss"),
        ({"frame_loss": float("nan")}, "frame_loss"),
    ],
)
def test_bad_configs_raise_config_error(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(wheelleg.ConfigError, match=words):
        SimConfig(**kwargs)  # type: ignore[arg-type]


def test_a_config_error_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="moon"):
        SimConfig("moon")


# --- bindings: stepping the loop --------------------------------------------------------------


def test_a_bounded_streamed_run_counts_everything_and_measures_the_same(tmp_path: Path) -> None:
    """A run keeping 20 frames streams every one of them; its counters agree with the stream and
    its metrics with the same run keeping everything."""
    kwargs: dict[str, object] = {"duration_s": 40.0, "frame_loss": 0.05, "seed": 3}
    bounded = SimConfig(**kwargs, keep_frames=20, keep_changes=5)  # type: ignore[arg-type]
    assert (bounded.keep_frames, bounded.keep_changes, bounded.frame_loss) == (20, 5, 0.05)
    full_config = SimConfig(**kwargs)  # type: ignore[arg-type]
    assert (full_config.keep_frames, full_config.keep_changes) == (None, None)
    path = tmp_path / "run.jsonl"
    with ClosedLoop(bounded, stream=path) as loop:
        while loop.step() is not None:
            assert loop.counters["frames_judged"] == loop.frames
        result = loop.finish()
    full = run_sim(full_config)
    c = result.counters
    assert c["frames"] == 401 == c["frames_judged"] + c["frames_dropped"]
    assert c["frames_dropped"] > 0
    assert len(result) == 20
    assert len(full) == c["frames_judged"]
    assert result.metrics == full.metrics
    assert {k: v for k, v in c.items() if k != "frames_overrun"} == {
        k: v for k, v in full.counters.items() if k != "frames_overrun"
    }
    assert len(result.events) == 5
    assert len(full.events) == c["events"]
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    indices = sorted(x["index"] for x in lines if x["type"] in ("frame", "dropped"))
    assert indices == list(range(c["frames"]))
    frames = [x for x in lines if x["type"] == "frame"]
    for kind in ("moving", "stuck", "unknown"):
        assert sum(f["verdict"] == kind for f in frames) == c["verdicts"][kind]
    actions = [a["kind"] for f in frames for a in f["actions"]]
    assert {k: actions.count(k) for k in c["actions"]} == c["actions"]
    assert lines[-1]["type"] == "end"
    assert lines[-1]["counters"]["frames"] == c["frames"]
    # Keeping nothing: the last frame is still there to look at.
    with ClosedLoop(SimConfig(duration_s=1.0, keep_frames=0)) as loop:
        assert loop.latest() is not None
        assert loop.step() is not None
        assert loop.counters["frames"] == 2
        assert len(loop.finish()) == 0


def test_a_stream_that_cannot_be_created_raises_os_error(tmp_path: Path) -> None:
    with pytest.raises(OSError, match="cannot create"):
        ClosedLoop(SimConfig(duration_s=1.0), stream=tmp_path / "no-such-dir" / "run.jsonl")


def test_stepping_a_few_seconds_on_tile() -> None:
    config = SimConfig(course_toml=TILE_COURSE, duration_s=3.0)
    with ClosedLoop(config) as loop:
        assert loop.is_open
        first = loop.latest(with_frame=True)
        assert first is not None
        assert (first.time, first.mode, first.verdict.kind) == (0.0, "driving", "unknown")
        assert first.verdict.reason == "no_reference"
        frames = [first]
        while (f := loop.step(with_frame=len(frames) % 2 == 0)) is not None:
            frames.append(f)
        assert loop.end_reason == "time limit"
        result = loop.finish()
        assert not loop.is_open
    times = np.array([f.time for f in frames])
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-6)
    assert times[-1] == pytest.approx(3.0, abs=1e-6)
    xs = np.array([f.x for f in frames])
    assert np.all(np.diff(xs) >= -1e-9), "the rover never goes backwards on tile"
    assert xs[-1] > 0.2, "it drives"
    assert all(f.mode == "driving" and f.deployments == 0 for f in frames)
    assert not any(f.truly_stuck for f in frames)
    images = [f.frame for f in frames]
    assert images[1] is None
    grey = images[2]
    assert grey is not None
    assert (grey.shape, grey.dtype) == ((150, 200), np.uint8)
    assert not grey.flags.writeable
    assert frames[2].frame is grey, "the SimFrame keeps one array, no copy per access"
    assert frames[2].signature is not None
    assert frames[2].regions is not None
    assert not np.array_equal(images[0], grey), "the view changes while the rover moves"
    truth = frames[-1].truth
    assert truth["x"] == pytest.approx(frames[-1].x)
    assert set(truth) >= {"speed", "commanded_speed", "sinkage", "zone", "truly_stuck"}
    assert frames[0].actions[0]["kind"] in {"drive", "reset_detector"}
    # The result has every frame, the initial one included.
    assert len(result) == len(frames)
    columns = result.timeline
    np.testing.assert_allclose(columns["time"], times)
    np.testing.assert_allclose(columns["x"], xs)
    assert columns["truly_stuck"].dtype == np.bool_
    assert columns["mode"] == [f.mode for f in frames]
    assert columns["verdict"] == [f.verdict.kind for f in frames]
    m = result.metrics
    assert (m["deployments"], m["wheels_stopped"], m["legs_deployed"]) == (0, False, False)
    assert m["frames"] == len(frames)
    assert m["detection_latency_mean_s"] is None
    assert result.detection is None
    assert result.stuck_intervals == []
    assert result.events[-1]["kind"] == "ended"
    assert result.events[-1]["reason"] == "time limit"
    assert "deployments: 0" in result.summary()


def test_a_finished_loop_refuses_more_work() -> None:
    loop = ClosedLoop(SimConfig(duration_s=1.0))
    result = loop.run()
    assert result.end_reason == "time limit"
    assert len(result) == 11
    with pytest.raises(wheelleg.WheellegError, match="finished or closed"):
        loop.step()
    with pytest.raises(wheelleg.WheellegError, match="finished or closed"):
        loop.finish()
    loop.close()  # idempotent
    assert repr(loop) == "ClosedLoop(closed)"


def test_the_demo_stalls_at_the_dune_deploys_and_gets_past(
    demo: wheelleg.sim.SimResult,
) -> None:
    m = demo.metrics
    assert demo.end_reason == "past the last barrier"
    assert m["wheels_stopped"]
    assert m["legs_deployed"]
    assert m["deployments"] >= 1
    assert m["continued_progress"]
    assert m["false_deployments"] == 0
    dune = next(z for z in SimConfig().zones if z["kind"] == "dune")
    assert m["end_x_m"] > dune["end"]
    intervals = demo.stuck_intervals
    assert intervals
    assert intervals[0]["latency"] == pytest.approx(
        intervals[0]["detected_at"] - intervals[0]["start"]
    )
    assert m["detection_latency_mean_s"] is not None
    assert 0.0 < m["detection_latency_mean_s"] < 15.0
    # The detection snapshot: the frame of the first Stuck verdict, inside the first interval.
    d = demo.detection
    assert d is not None
    assert d.verdict.kind == "stuck"
    assert intervals[0]["start"] <= d.time
    assert d.frame.shape == d.landmark_mask.shape == (150, 200)
    assert set(np.unique(d.landmark_mask)) <= {0, 255}
    assert not d.frame.flags.writeable
    assert d.frame is d.frame
    assert d.x == pytest.approx(d.truth["x"])
    kinds = [e["kind"] for e in demo.events]
    assert "first_truly_stuck" in kinds
    assert "first_stuck_verdict" in kinds
    deploys = [e for e in demo.events if e["kind"] == "transition" and e["to"] == "stopping_wheels"]
    assert len(deploys) == m["deployments"]
    # The short timeline: the first frame, then one per change of mode, verdict or deployments.
    changes = demo.changes()
    assert changes[0].time == 0.0
    keys = [(f.mode, f.verdict.kind, f.deployments) for f in changes]
    assert all(a != b for a, b in itertools.pairwise(keys))
    assert {"driving", "stopping_wheels", "deploying", "stepping", "retracting"} <= {
        f.mode for f in changes
    }
    assert "truly stuck" in str(next(f for f in changes if f.truly_stuck))


def test_runs_are_deterministic_and_seeds_matter(demo: wheelleg.sim.SimResult) -> None:
    again = run_sim(SimConfig())
    np.testing.assert_array_equal(again.timeline["x"], demo.timeline["x"])
    assert again.metrics == demo.metrics
    other = run_sim(SimConfig(seed=2, duration_s=6.0))
    assert other.seed == 2
    assert len(other) == 61


def test_run_sim_calls_back_for_every_frame_after_the_first() -> None:
    seen: list[float] = []
    result = run_sim(SimConfig(duration_s=2.0), on_frame=lambda f: seen.append(f.time))
    assert len(seen) == len(result) - 1
    assert seen == pytest.approx([f.time for f in result.frames[1:]])


def test_a_failing_callback_stops_the_run() -> None:
    def boom(frame: wheelleg.sim.SimFrame) -> None:
        if frame.time > 0.5:
            raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        run_sim(SimConfig(duration_s=5.0), on_frame=boom)


def test_the_gil_is_released_while_the_twin_runs() -> None:
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1

    worker = threading.Thread(target=count)
    worker.start()
    try:
        result = run_sim(SimConfig(duration_s=60.0))
    finally:
        done.set()
        worker.join()
    assert len(result) == 601
    # A thread holding the GIL for the whole run would leave the counter near zero.
    assert ticks > 1000


def test_annotated_frames_are_scaled_palette_images() -> None:
    with ClosedLoop(SimConfig(duration_s=1.0)) as loop:
        f = loop.step(with_frame=True)
        assert f is not None
        image = annotate_frame(f, scale=2)
        plain = loop.step()
        assert plain is not None
        with pytest.raises(ValueError, match="with_frame"):
            annotate_frame(plain)
    assert image.size == (400, 300 + banner_height(2))
    assert image.mode == "P"
    pixels = np.asarray(image)[banner_height(2) :]
    assert len(np.unique(pixels)) > 10, "the camera view, not a blank image"


def test_steady_grey_holds_noise_and_passes_real_changes() -> None:
    rng = np.random.default_rng(3)
    base = rng.integers(40, 200, size=(30, 40), dtype=np.uint8)
    noisy = np.clip(base.astype(int) + rng.integers(-3, 4, size=base.shape), 0, 255).astype(
        np.uint8
    )
    moved = noisy.copy()
    moved[10:20, 10:20] = 255
    out = steady_grey(base, moved, 4)
    np.testing.assert_array_equal(out[10:20, 10:20], 255)
    mask = np.ones(base.shape, dtype=bool)
    mask[10:20, 10:20] = False
    np.testing.assert_array_equal(out[mask], base[mask])
    np.testing.assert_array_equal(steady_grey(None, noisy, 4), noisy)
    np.testing.assert_array_equal(steady_grey(base, noisy, 0), noisy)


def test_record_keeps_every_nth_frame_and_the_changes() -> None:
    rec = record(SimConfig(duration_s=2.0), gif_every=3, scale=1)
    assert len(rec.images) == 7  # frames 0, 3, ..., 18 of 21
    assert rec.images[0].size == (200, 150 + banner_height(1))
    assert [f.time for f in rec.changes] == [f.time for f in rec.result.changes()]


# --- bindings: the experiment ------------------------------------------------------------------


def test_a_reduced_experiment_matrix() -> None:
    result = run_experiment(
        1, ["four-leg"], terrains=["sand", "tile-obstacle"], lights=[100, "5"], duration_s=8.0
    )
    assert isinstance(result, ExperimentResult)
    assert len(result) == 4
    assert result.retried >= 0
    assert result.wall_time_s > 0
    cells = [(r["terrain"], r["lighting_percent"]) for r in result.rows]
    assert cells == [("sand", 100), ("sand", 5), ("tile-obstacle", 100), ("tile-obstacle", 5)]
    row = result[0]
    assert set(ExperimentResult.columns()) <= set(row)
    assert row["gait"] == "four-leg"
    assert row["trial"] == 1
    assert row["time_s"] <= 8.0 + 1e-6
    assert result[-1] == result.rows[-1]
    with pytest.raises(IndexError):
        result[4]
    lines = result.to_csv().strip().splitlines()
    assert lines[0].split(",") == ExperimentResult.columns()
    assert len(lines) == 5
    markdown = result.to_markdown()
    assert "### Gait: four-leg" in markdown
    assert markdown.count("| sand |") == 2
    assert "| four-leg | sand | 100 % | 1 |" in result.summary_markdown()


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"trials": 0}, "trials"),
        ({"gaits": []}, "gait"),
        ({"gaits": ["eight-leg"]}, "eight-leg"),
        ({"terrains": ["moon"]}, "moon"),
        ({"terrains": []}, "terrains"),
        ({"lights": [7]}, "5, 50 or 100"),
        ({"threads": 0}, "threads"),
        ({"trials": -1}, "trials"),
        ({"retries": -1}, "retries"),
        ({"first_seed": -2}, "first_seed"),
        ({"width": 100_000, "height": 100_000}, "larger"),
        ({"duration_s": 0.0}, "duration_s"),
        ({"fps": -1.0}, "fps"),
    ],
)
def test_bad_experiments_raise_config_error(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(wheelleg.ConfigError, match=words):
        run_experiment(**kwargs)  # type: ignore[arg-type]


# --- the command line --------------------------------------------------------------------------


def test_wheelleg_sim_writes_the_gif_the_figure_and_the_plot(tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    code, out, err = run("sim", "--duration", "20", "--out", str(out_dir))
    assert code == 0, err
    assert "course solid-then-dune" in out
    assert "gait four-leg" in out
    timeline = out.split("timeline:\n", 1)[1].split("\n\nevents:", 1)[0].splitlines()
    assert timeline[0].startswith("t=   0.00s  mode=Driving")
    assert any("mode=StoppingWheels" in line for line in timeline)
    assert "first Stuck verdict" in out
    assert "summary (time limit)" in out
    # The GIF: every 2nd of 201 frames, 200x150 scaled x2 under the banner, at twice the pace.
    with Image.open(out_dir / GIF_NAME) as gif:
        assert gif.format == "GIF"
        assert gif.size == (400, 300 + banner_height(2))
        assert gif.n_frames == 101
        assert gif.info.get("duration") == 100
    with Image.open(out_dir / DETECTION_NAME) as fig:
        assert fig.format == "PNG"
        assert fig.size == (800, 660)
    with Image.open(out_dir / PLOT_NAME) as plot:
        assert plot.format == "PNG"
        assert plot.size == (900, 500)
    with open(out_dir / TIMELINE_CSV_NAME, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["time", "mode", "verdict"]
    assert len(rows) == 1 + 201
    assert any(r[5] == "1" for r in rows[1:]), "truly stuck at the dune"
    assert str(out_dir / GIF_NAME) in out


def test_wheelleg_sim_options(tmp_path: Path) -> None:
    course = tmp_path / "strip.toml"
    course.write_text(TILE_COURSE, encoding="utf-8")
    out_dir = tmp_path / "o"
    code, out, err = run(
        "sim",
        "--course",
        str(course),
        "--gait",
        "six-leg",
        "--light",
        "50",
        "--seed",
        "3",
        "--size",
        "160x120",
        "--duration",
        "4",
        "--gif-every",
        "0",
        "--gif-speed",
        "4",
        "--out",
        str(out_dir),
    )
    assert code == 0, err
    assert "course tile-strip" in out
    assert "light 50 %" in out
    assert "160x120" in out
    assert "no Stuck verdict" in out
    assert not (out_dir / GIF_NAME).exists()
    assert not (out_dir / DETECTION_NAME).exists()
    assert (out_dir / PLOT_NAME).stat().st_size > 0


@pytest.mark.parametrize(
    ("argv", "code", "words"),
    [
        (("sim", "--course", "moon"), 2, "moon"),
        (("sim", "--light", "42"), 2, "5, 50 or 100"),
        (("sim", "--gait", "eight-leg"), 2, "eight-leg"),
        (("sim", "--course", "missing.toml"), 1, "missing.toml"),
        (("experiment", "--terrains", "moon"), 2, "moon"),
        (("experiment", "--lights", "7"), 2, "5, 50 or 100"),
        (("experiment", "--terrains", "sand,,tile"), 2, "commas"),
        (("experiment", "--trials", "0"), 2, "positive"),
    ],
)
def test_bad_sim_and_experiment_arguments(
    tmp_path: Path, argv: tuple[str, ...], code: int, words: str
) -> None:
    got, _out, err = run(*argv, "--out", str(tmp_path / "o"))
    assert got == code
    assert words in err
    assert "Traceback" not in err


def test_wheelleg_experiment_reduced_matrix(tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    code, out, err = run(
        "experiment",
        "--trials",
        "1",
        "--terrains",
        "sand,solid-then-dune",
        "--lights",
        "100",
        "--gaits",
        "four-leg",
        "--duration",
        "20",
        "--out",
        str(out_dir),
    )
    assert code == 0, err
    assert "### Gait: four-leg" in out
    assert "Summary per cell" in out
    with open(out_dir / "experiment.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [r["terrain"] for r in rows] == ["sand", "solid-then-dune"]
    assert rows[1]["wheels_stopped"] == "yes", "the dune stalls the wheels and the rover sees it"
    assert rows[1]["detection_latency_mean_s"] != ""
    markdown = (out_dir / "experiment.md").read_text(encoding="utf-8")
    for column in ("Latency (s)", "False stuck", "Missed stuck", "Unknown", "Continued progress?"):
        assert column in markdown
    with Image.open(out_dir / "experiment.png") as fig:
        assert fig.format == "PNG"
        assert fig.size == (1000, 650)
