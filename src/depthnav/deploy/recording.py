"""`depthnav predict RECORDING` (:func:`run_recording`, called by :mod:`depthnav.deploy.predict`):
every depth frame of a ROS bag (:mod:`depthnav.deploy.bag`), in the model's format, ranked by
the model and checked against its training images; a per-frame CSV, a contact sheet and a video.

The CSV holds one row per frame ranked: ``frame`` (its index among them: a message skipped as no
depth frame has no row), ``stamp_ns`` (header stamp), ``time_s``
(seconds from the first frame), ``angle1, confidence1, ...`` (the top k), ``to_goal_angles`` (with
``--goal``: the to-goal candidates, radians, space-separated), ``n_free`` (collision_free head:
how many angles have confidence >= 0.5, the predicted-free decision; empty for the other heads),
``ood`` (1 when the frame is unlike the model's training images, 0 when not, empty when the model
carries no training statistics) and ``ood_excess`` (the check's ``excess``,
:class:`depthnav.ood.OodCheck`: how far the frame's most unusual row band goes past its limit),
then one ``conf_<angle>`` column per departure angle, named by the angle in radians with 3
decimals and a sign (``conf_-0.400`` ... ``conf_+0.400``, more decimals only if two would read
alike), in the model's angle order.
"""

from __future__ import annotations

import csv
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthnav.config import CameraConfig
from depthnav.deploy.bag import Recording, read_recording
from depthnav.deploy.draw import contact_sheet, write_video
from depthnav.deploy.frames import InputOptions, parse_intrinsics
from depthnav.deploy.ood_check import FrameChecker
from depthnav.deploy.prediction import ALMOST_EMPTY, Prediction, in_range_share, predict_depth, prediction_model
from depthnav.errors import DepthnavError
from depthnav.goal import parse_goal
from depthnav.ood import OodCheck
from depthnav.paths import require_new_file


@dataclass
class RecordingOptions:
    """What `predict` does with a ROS bag: the topic and the outputs (per-frame CSV, contact
    sheet, video)."""

    topic: str | None = None
    csv: Path | None = None
    video: Path | None = None

    def given(self) -> bool:
        return any(v is not None for v in vars(self).values())


def _check_outputs(spec: str, model_path: Path, png: Path | None, opts: RecordingOptions,
                   inputs: InputOptions) -> None:
    if opts.csv is None and png is None and opts.video is None:
        raise DepthnavError(f"{spec} is a recording: say where its per-frame predictions go with --csv FILE.csv "
                            "(and --png for a contact sheet, --video FILE.gif for a video)")
    if inputs.depth_scale is not None:
        raise DepthnavError("--depth-scale is for a single .png or .npy frame; a recording's encoding fixes its "
                            "units (16UC1 millimetres, 32FC1 metres)")
    for path, option, suffixes in ((opts.csv, "--csv", (".csv",)), (png, "--png", (".png",)),
                                   (opts.video, "--video", (".gif", ".mp4"))):
        if path is not None:
            require_new_file(path, option, suffixes, (model_path, Path(spec)))


def run_recording(model_path: Path, spec: str, top_k: int, goal: str | None, sigma: float, threads: int,
                  png: Path | None, opts: RecordingOptions, inputs: InputOptions | None = None) -> str:
    """`depthnav predict RECORDING`: the report; warnings (messages skipped as no depth frame, field
    of view, the out-of-distribution summary) go to stderr, the CSV (``opts.csv``), contact sheet (``png``) and video
    (``opts.video``) are written whole, then renamed into place."""
    inputs = inputs or InputOptions()
    _check_outputs(spec, model_path, png, opts, inputs)
    target = parse_goal(goal) if goal is not None else None
    model = prediction_model(model_path, top_k, target, sigma, threads)
    camera = model.embodiment.camera
    given = parse_intrinsics(inputs.intrinsics) if inputs.intrinsics is not None else None
    checker = FrameChecker(model.meta, model_path)
    start = time.perf_counter()
    recording = read_recording(spec, opts.topic, camera, given)
    frames = recording.frames
    predictions = [predict_depth(model, f.depth, f"{spec}@{f.stamp_ns}", top_k, target, sigma, warn=False)
                   for f in frames]
    checks = [checker.check(f.depth) for f in frames]
    elapsed = time.perf_counter() - start
    for line in recording.skipped + recording.mapping.warnings + [
            checker.missing or checker.recording_warning(checks) or "", _empty_warning(recording, camera)]:
        if line:
            print(f"warning: {line}", file=sys.stderr)
    stamps = [(f.stamp_ns - frames[0].stamp_ns) / 1e9 for f in frames]
    left_out = recording.messages - len(frames)
    skipped = f" ({left_out} of its {recording.messages} messages skipped: see the warnings)" if left_out > 0 else ""
    lines = [f"{spec}: {len(frames)} frames of {recording.topic}{skipped}, resampled to the model's "
             f"{camera.width}x{camera.height} with intrinsics from {recording.where}", *recording.mapping.notes,
             _timing(len(frames), elapsed, predictions), _ood_line(checks)]
    if opts.csv is not None:
        write_frames_csv(opts.csv, recording, stamps, predictions, checks)
        lines.append(f"per-frame predictions written to {opts.csv}")
    images = [f.depth for f in frames]
    if png is not None:
        contact_sheet(predictions, images, stamps, camera, png)
        lines.append(f"contact sheet drawn to {png}")
    if opts.video is not None:
        write_video(predictions, images, stamps, camera, opts.video)
        lines.append(f"video written to {opts.video}")
    return "\n".join(line for line in lines if line)


def _empty_warning(recording: Recording, camera: CameraConfig) -> str:
    """The line for frames the model sees almost nothing of (a wrong encoding or units), or ""."""
    empty = [i for i, f in enumerate(recording.frames) if in_range_share(f.depth, camera) < ALMOST_EMPTY]
    if not empty:
        return ""
    return (f"{len(empty)} of {len(recording.frames)} frames have under {100 * ALMOST_EMPTY:.0f}% of their pixels in "
            f"the sensor's range ({camera.min_range}-{camera.max_range} m; first: frame {empty[0]}): the model sees "
            f"almost empty images there; check {recording.topic}'s encoding and units")


def _timing(n: int, seconds: float, predictions: list[Prediction]) -> str:
    model = float(np.mean([p.model_seconds for p in predictions]))
    return (f"{n} frames in {seconds:.2f} s, {1000 * seconds / n:.2f} ms per frame (read, decode, resample, check "
            f"and predict; model only: {1000 * model:.2f} ms)")


def _ood_line(checks: list[OodCheck | None]) -> str:
    if not checks or checks[0] is None:
        return ""
    flagged = sum(c is not None and c.flagged for c in checks)
    return f"out-of-distribution check: {flagged} of {len(checks)} frames unlike the model's training images"


def angle_columns(angles: np.ndarray) -> list[str]:
    """``conf_<angle>`` column names, the angle in radians with a sign and 3 decimals (more only
    when needed to tell two angles apart)."""
    for digits in range(3, 10):
        names = [f"conf_{a:+.{digits}f}" for a in angles]
        if len(set(names)) == len(names):
            return names
    return [f"conf_{i}" for i in range(len(angles))]


def _row(i: int, stamp_ns: int, t: float, p: Prediction, check: OodCheck | None) -> list:
    row: list = [i, stamp_ns, f"{t:.6f}"]
    for j in p.top:
        row += [f"{p.angles[j]:.6f}", f"{p.confidence[j]:.6f}" if p.confidence is not None else ""]
    if p.to_goal is not None:
        row.append(" ".join(f"{p.angles[j]:.6f}" for j in p.to_goal))
    free = p.n_free()
    row += ["" if free is None else free, "" if check is None else int(check.flagged),
            "" if check is None else f"{check.excess:.3f}"]
    if p.confidence is not None:
        row += [f"{c:.6f}" for c in p.confidence]
    return row


def write_frames_csv(path: Path, recording: Recording, stamps: list[float], predictions: list[Prediction],
                     checks: list[OodCheck | None]) -> None:
    """One row per frame (the columns of this module's docstring); written whole, then renamed."""
    first = predictions[0]
    k = len(first.top)
    header = ["frame", "stamp_ns", "time_s"] + [f"{c}{r + 1}" for r in range(k) for c in ("angle", "confidence")]
    if first.to_goal is not None:
        header += ["to_goal_angles"]
    header += ["n_free", "ood", "ood_excess"] + (angle_columns(first.angles) if first.confidence is not None else [])
    tmp = path.with_name(path.name + ".partial")
    try:
        with open(tmp, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(header)
            for i, (frame, t, p, check) in enumerate(zip(recording.frames, stamps, predictions, checks)):
                writer.writerow(_row(i, frame.stamp_ns, t, p, check))
        tmp.replace(path)
    except OSError as exc:
        raise DepthnavError(f"cannot write {path} ({exc.strerror}); choose a writable --csv path") from None
    finally:
        if tmp.is_file():  # after an error or Ctrl-C (renamed away when complete)
            tmp.unlink()
