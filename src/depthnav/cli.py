"""The `depthnav` command line: parse, load config, call one stage, say where the result went."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional

import typer

from depthnav.bench_targets import check as check_targets
from depthnav.cli_errors import run_app, user_errors
from depthnav.config.loader import collect_overrides, config_path

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Simulated depth images and departure-angle labels for learned local planning.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks that print figures beside their baseline.")
app.add_typer(bench_app, name="bench")


@app.command()
@user_errors
def generate(
    config: Optional[Path] = typer.Option(None, help="YAML config (default: configs/generate.yaml "
                                          "when present, else the built-in paper defaults)."),
    samples: Optional[int] = typer.Option(None, help="Number of samples (overrides the config)."),
    out: Path = typer.Option(..., help="Output HDF5 file, e.g. data/train.h5."),
    seed: Optional[int] = typer.Option(None, help="Run seed (overrides the config)."),
    split: Optional[str] = typer.Option(None, help="train or test: the same seed gives disjoint "
                                        "scenes for the two, so a held-out set is --split test."),
    renderer: Optional[str] = typer.Option(None, help="gl (MuJoCo offscreen OpenGL), raycast "
                                           "(mj_multiRay) or analytic (compiled, raycast's images); "
                                           "the last two need no OpenGL."),
    workers: int = typer.Option(1, help="Worker processes; the data do not depend on it."),
    noise: Optional[str] = typer.Option(None, help="Store noisy depth: none | kinect | kinect_heavy | a noise "
                                        "YAML file (labels from the clean scene)."),
    shard_size: int = typer.Option(0, help="Samples per shard file in OUT.shards/ (a multiple of block_size); "
                                   "OUT then holds virtual datasets over them. 0: one file."),
    dask: Optional[str] = typer.Option(None, help="Run the blocks on dask.distributed: local, local:N or "
                                       "tcp://HOST:PORT (OUT on storage every worker sees)."),
    resume: bool = typer.Option(False, help="Finish an interrupted run of the same command."),
    overwrite: bool = typer.Option(False, help="Replace an existing --out (and any interrupted run)."),
    set_: list[str] = typer.Option([], "--set", help="Override any config key: --set scene.n_cans=5"),
    from_run: Optional[Path] = typer.Option(None, help="Make the samples from the states a `depthnav navigate` "
                                            "run visited (its --out directory; its robot, camera and "
                                            "renderer): on-policy data, schema version 2."),
    every: Optional[int] = typer.Option(None, help="With --from-run: every N-th recorded state (default 1)."),
    jitter: Optional[str] = typer.Option(None, help="With --from-run: std of a pose jitter X,Y,HEADING "
                                         "(m, m, rad), e.g. 0.05,0.05,0.05 (default none)."),
    camera_info: Optional[str] = typer.Option(None, help="Your camera: a CameraInfo YAML (camera_calibration's, "
                                              "or one echoed message) or BAG:TOPIC; sets camera.width/height/"
                                              "fx/fy/cx/cy (mount and tilt stay --set camera.mount_z/pitch/roll)."),
    image_size: Optional[str] = typer.Option(None, help="With --camera-info: the size to train at, WxH (default: "
                                             "divided down to at most 160 wide, 640x480 -> 160x120)."),
) -> None:
    """Build scenes, render depth, label the 51 departure angles and write one HDF5 file."""
    overrides = collect_overrides(set_, samples=samples, seed=seed, split=split, renderer=renderer, noise=noise)
    if camera_info is not None or image_size is not None:
        from depthnav.camera_info import generate_overrides

        camera, line = generate_overrides(camera_info, image_size, from_run, config_path(config, "generate"), overrides)
        typer.echo(line, err=True)
        overrides = camera + overrides  # a --set camera.* given too wins
    if from_run is not None:
        from depthnav.generate.from_run import run as run_from_run

        typer.echo(run_from_run(from_run, overrides, out, workers, resume, overwrite, every, jitter,
                                {"--samples": samples, "--config": config, "--shard-size": shard_size or None,
                                 "--dask": dask}))
        return
    from depthnav.generate.stage import run

    typer.echo(run(config_path(config, "generate"), overrides, out, workers, resume, overwrite,
                   shard_size, dask, every=every, jitter=jitter))


@app.command()
@user_errors
def inspect(
    file: Path = typer.Argument(..., help="A dataset written by `depthnav generate`."),
    png: Optional[Path] = typer.Option(None, help="Draw sample --index to this PNG."),
    index: Optional[int] = typer.Option(None, help="Sample to draw with --png (default 0)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the summary as JSON."),
    noise: str = typer.Option("none", help="With --png, draw a noisy copy of the image beside it: kinect | "
                              "kinect_heavy | a noise YAML file."),
) -> None:
    """Summarise a dataset: counts, config, label statistics per checker, checker disagreement."""
    from depthnav.generate.inspect import run

    typer.echo(run(file, png, index, json_out, noise))


@app.command()
@user_errors
def train(
    data: list[Path] = typer.Option(..., help="Training file from `depthnav generate`; repeat --data to train on "
                                    "several (same image size, angles, robot, camera and labels)."),
    val: list[Path] = typer.Option(..., help="Held-out file (generate it with --split test); repeat --val to "
                                   "validate on each every epoch (the first chooses best.pt)."),
    data_weights: Optional[str] = typer.Option(None, help="One weight >= 0 per --data, comma-separated (default: "
                                               "all 1): file i gives each epoch round(w_i x n_i) of its n_i "
                                               "samples (drawn afresh each epoch), so 0.5 counts it half."),
    out: Path = typer.Option(..., help="Run directory for checkpoints and TensorBoard logs."),
    config: Optional[Path] = typer.Option(None, help="YAML config (default: configs/train.yaml when "
                                          "present, else the built-in defaults)."),
    head: Optional[str] = typer.Option(None, help="regression | best_angle | collision_free."),
    arch: Optional[str] = typer.Option(None, help="alexnet | compact | compact_small."),
    labels: Optional[str] = typer.Option(None, help="perception (the paper's) | world."),
    weights: Optional[str] = typer.Option(None, help="imagenet | none | PATH to an AlexNet state dict; a comma "
                                          "list of numbers (e.g. 1,0.5) is read as --data-weights."),
    epochs: Optional[int] = typer.Option(None, help="Epochs (overrides the config)."),
    batch_size: Optional[int] = typer.Option(None, help="Batch size (overrides the config; default 64, the "
                                             "paper's 600 suits only tens of thousands of samples)."),
    lr: Optional[float] = typer.Option(None, help="Adam learning rate (overrides the config)."),
    seed: Optional[int] = typer.Option(None, help="Seed (overrides the config)."),
    device: Optional[str] = typer.Option(None, help="auto | cpu | cuda."),
    freeze_backbone: bool = typer.Option(False, "--freeze-backbone",
                                         help="Train only the new layers on cached backbone features."),
    augment: Optional[str] = typer.Option(None, help="Sensor noise on the training images: none | kinect | "
                                          "kinect_heavy | a noise YAML file (labels stay clean)."),
    resume: bool = typer.Option(False, help="Continue the run in --out from its last checkpoint."),
    overwrite: bool = typer.Option(False, help="Replace an existing --out."),
    force: bool = typer.Option(False, help="Accept a --val generated for another robot, camera intrinsics or "
                               "labels (warns, recorded in the checkpoints' provenance)."),
    set_: list[str] = typer.Option([], "--set", help="Override any config key: --set dropout=0.3"),
) -> None:
    """Fine-tune a network on one or more datasets, evaluating on each held-out file after every epoch."""
    from depthnav.learn.mixture import weights_options
    from depthnav.learn.train import run

    weights, data_weights = weights_options(weights, data_weights)
    overrides = collect_overrides(set_, head=head, arch=arch, labels=labels, weights=weights, epochs=epochs,
                                  batch_size=batch_size, lr=lr, seed=seed, device=device,
                                  freeze_backbone=freeze_backbone, augment=augment)
    text = run(config_path(config, "train"), overrides, data, val, out, resume, overwrite, force,
               data_weights)
    if text:  # under torchrun only rank 0 has anything to say
        typer.echo(text)


@app.command()
@user_errors
def evaluate(
    checkpoint: list[Path] = typer.Option(..., help="Checkpoint(s); several are compared side by side."),
    data: Path = typer.Option(..., help="Held-out file from `depthnav generate --split test`."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the metrics as JSON."),
    force: bool = typer.Option(False, help="Evaluate on data generated for another robot, camera, "
                               "trajectory or labels than the model's (warns, recorded in the JSON)."),
    noise: str = typer.Option("none", help="Sensor noise on the test images: none | kinect | kinect_heavy | a "
                              "noise YAML file; several, comma-separated, give one column each."),
    noise_seed: Optional[int] = typer.Option(None, help="Seed of the noisy copies (image i keyed by it and i; "
                                             "default 0)."),
) -> None:
    """Metrics of checkpoints on a dataset beside the training set's per-angle prior."""
    from depthnav.learn.evaluate import run

    typer.echo(run(checkpoint, data, json_out, force, noise, noise_seed))


@app.command()
@user_errors
def export(
    checkpoint: Path = typer.Option(..., help="A checkpoint from `depthnav train` (e.g. runs/NAME/best.pt)."),
    out: Path = typer.Option(..., help="Model file to write: .pt (torchscript), .pt2 (export), .onnx."),
    format: str = typer.Option("torchscript", "--format", help="torchscript | export | onnx."),
    data: Optional[Path] = typer.Option(None, help="Held-out dataset for the parity check (default: "
                                        "the run's validation file)."),
    overwrite: bool = typer.Option(False, help="Replace an existing --out."),
    force: bool = typer.Option(False, help="Check parity on --data generated for another embodiment (robot, "
                               "camera, trajectories, labels) than the checkpoint's (warns)."),
) -> None:
    """Write a self-contained model that takes raw metric depth, and verify it in a fresh process."""
    from depthnav.deploy.export import run

    typer.echo(run(checkpoint, out, format, data, overwrite, force))


@app.command()
@user_errors
def predict(
    input: str = typer.Argument(..., help="A depth frame of any size (.npy metres, 16-bit .png millimetres, "
                                "FILE.h5:INDEX) or a recording: a ROS 1 .bag or a ROS 2 bag (.db3, .mcap)."),
    model: Path = typer.Option(..., help="A model file from `depthnav export`."),
    top_k: int = typer.Option(5, help="How many angles to list."),
    goal: Optional[str] = typer.Option(None, help="Goal X,Y in metres in the robot frame: applies the "
                                       "to-goal and Gaussian goal-bias rules."),
    sigma: float = typer.Option(0.3, help="Std of the Gaussian goal bias, radians."),
    png: Optional[Path] = typer.Option(None, help="Draw the rays coloured by confidence to this PNG."),
    threads: int = typer.Option(1, help="Intra-op threads of the inference (1: best for one image)."),
    noise: str = typer.Option("none", help="Add sensor noise to the input first: kinect | kinect_heavy | a noise "
                              "YAML file (--png then shows the clean input beside)."),
    noise_seed: Optional[int] = typer.Option(None, help="Seed of the noise (default 0)."),
    topic: Optional[str] = typer.Option(None, help="A recording's depth topic (Image or compressedDepth), e.g. "
                                        "/camera/depth/image_raw (default: its only depth topic)."),
    intrinsics: Optional[str] = typer.Option(None, help="fx,fy,cx,cy[,width,height] of the input's camera, "
                                             "pixels (default: the model's for a frame of its size, a bag's camera_info)."),
    depth_scale: Optional[str] = typer.Option(None, help="Units per metre of a .png or .npy frame: mm (1000, the "
                                              "PNG default), tum (5000), m (1) or a number."),
    csv: Optional[Path] = typer.Option(None, help="A recording's per-frame predictions to this CSV."),
    video: Optional[Path] = typer.Option(None, help="A recording's frames with their confidence fans to this "
                                         ".gif (or .mp4 with imageio-ffmpeg)."),
) -> None:
    """Rank the departure angles of one depth image (or every frame of a recording) with an exported model."""
    from depthnav.deploy.predict import InputOptions, RecordingOptions, run

    typer.echo(run(model, input, top_k, goal, sigma, png, threads, noise, noise_seed,
                   RecordingOptions(topic, csv, video), InputOptions(intrinsics, depth_scale)))


@app.command()
@user_errors
def navigate(
    model: list[Path] = typer.Option([], help="Exported model file(s), one per head: collision_free "
                                     "for the learned planners, best_angle for naive. The robot, camera "
                                     "and trajectories come from them."),
    planners: str = typer.Option("all", help="all, or a comma list of exhaustive, dwa, mppi, learned_to_goal, "
                                 "learned_gaussian, naive."),
    barrels: Optional[str] = typer.Option(None, help="Barrel counts, e.g. 3,5,7."),
    scenes: Optional[int] = typer.Option(None, help="Scenes per barrel count."),
    out: Path = typer.Option(..., help="Results directory."),
    k: Optional[str] = typer.Option(None, help="Learned planners' k sweep on the denser forest, e.g. 2,3,5,7."),
    episode: Optional[int] = typer.Option(None, help="After the run, draw this episode top-down."),
    workers: int = typer.Option(1, help="Worker processes; the results do not depend on it."),
    seed: Optional[int] = typer.Option(None, help="Seed (overrides the config)."),
    renderer: Optional[str] = typer.Option(None, help="gl (MuJoCo offscreen OpenGL), raycast "
                                           "(mj_multiRay) or analytic (compiled, raycast's images); "
                                           "the last two need no OpenGL."),
    config: Optional[Path] = typer.Option(None, help="YAML config (default: configs/navigate.yaml when present)."),
    force: bool = typer.Option(False, help="Allow --set of robot.*, camera.*, trajectory.* or labels.* "
                               "keys that the model fixes (warns, recorded in provenance.json)."),
    overwrite: bool = typer.Option(False, help="Replace an existing --out (only once the new run is complete)."),
    resume: bool = typer.Option(False, help="Finish an interrupted run in --out, reusing its finished episodes."),
    world: Optional[str] = typer.Option(None, help="forest (default), sector_sparse, sector_dense, or a "
                                        "YAML world file."),
    knowledge: Optional[str] = typer.Option(None, help="perception,costmap (default: both), or one of them."),
    threads: Optional[int] = typer.Option(None, help="Intra-op inference threads per worker process (default 1)."),
    sensor_noise: Optional[str] = typer.Option(None, help="Noise of the robot's depth sensor: none | kinect | "
                                               "kinect_heavy | a noise YAML file (PiPS checks the noisy image)."),
    save_mjcf: Optional[Path] = typer.Option(None, help="Also write the world of --episode (or episode 0) "
                                             "as MJCF, for MuJoCo's viewer."),
    dask: Optional[str] = typer.Option(None, help="Run the episodes on dask.distributed: local, local:N or "
                                       "tcp://HOST:PORT (model files on storage every worker sees)."),
    record: Optional[Path] = typer.Option(None, help="Also write every episode (with --episode N: that one) as a "
                                          "ROS 2 bag DIR/episode_N/ (MCAP), for Foxglove and ros2 bag play."),
    set_: list[str] = typer.Option([], "--set", help="Override any config key: --set planner.learned.sigma=0.2"),
) -> None:
    """Closed-loop navigation benchmark (barrel forest, Sector Worlds, world files): learned
    informed sampling against exhaustive search, DWA and MPPI."""
    from depthnav.navigate.stage import run

    overrides = collect_overrides(set_, barrels=barrels, scenes=scenes, seed=seed, renderer=renderer, world=world,
                                  knowledge=knowledge, threads=threads, sensor_noise=sensor_noise)
    typer.echo(run(config_path(config, "navigate"), overrides, model, planners, out, workers,
                   k, episode, force, overwrite, resume, save_mjcf, dask, record))


CHECK_HELP = "Exit 1, naming them on stderr, when a printed target is missed (make bench-check)."


def _finish_bench(bench: str, result: Any, report: Callable[[Any], str], check: bool) -> None:
    """Print the report; with --check, one stderr line and exit 1 when a target is missed."""
    typer.echo(report(result))
    problem = check_targets(bench, result.targets()) if check else None
    if problem:
        typer.echo(f"error: {problem}", err=True)
        raise typer.Exit(1)


@bench_app.command("generate")
@user_errors
def bench_generate(
    samples: int = typer.Option(2000, help="Samples per measurement."),
    renderer: str = typer.Option("analytic", help="analytic, raycast or gl."),
    baseline: str = typer.Option("gl", help="Renderer of the end-to-end baseline (gl: the default before "
                                 "analytic); the same as --renderer skips it."),
    config: Optional[Path] = typer.Option(None, help="YAML config (default: paper defaults)."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """End-to-end samples/s at 1 and 2 workers, each stage's share, beside a render-only loop."""
    from depthnav.generate.bench import format_report, run_benchmark

    _finish_bench("generate", run_benchmark(samples, renderer, config, baseline), format_report, check)


@bench_app.command("train")
@user_errors
def bench_train(
    data: Optional[Path] = typer.Option(None, help="Dataset to read (default: a 600-sample one made "
                                        "in a temporary directory)."),
    arch: str = typer.Option("alexnet", help="alexnet, compact or compact_small."),
    batch_size: int = typer.Option(64, help="Batch size of the measured steps."),
    steps: int = typer.Option(20, help="Measured training steps per round and path (3 alternating rounds, after a common warm-up)."),
    device: str = typer.Option("auto", help="auto | cpu | cuda."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Training samples/s with the real data path beside synthetic in-memory tensors, and the
    --freeze-backbone epoch time beside full fine-tuning."""
    from depthnav.learn.bench_train import format_report, run_on_dataset

    _finish_bench("train", run_on_dataset(data, arch, batch_size, steps, device), format_report, check)


@bench_app.command("export")
@user_errors
def bench_export(
    arch: str = typer.Option("alexnet", help="alexnet, compact or compact_small."),
    repeats: int = typer.Option(30, help="Timed batch-1 calls per variant (the median is shown)."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Batch-1 latency and batch-64 throughput: eager vs the TorchScript and torch.export files."""
    from depthnav.deploy.bench_export import format_report, run_benchmark

    _finish_bench("export", run_benchmark(arch, repeats), format_report, check)


@bench_app.command("dask")
@user_errors
def bench_dask(
    samples: int = typer.Option(2000, help="Samples per run."),
    rounds: int = typer.Option(2, help="Alternating rounds per engine (medians reported)."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """`generate` on a 2-worker local dask cluster beside the built-in 2-worker pool."""
    from depthnav.generate.bench_dask import format_report, run_benchmark

    _finish_bench("dask", run_benchmark(samples, rounds), format_report, check)


@bench_app.command("ddp")
@user_errors
def bench_ddp(
    data: Optional[Path] = typer.Option(None, help="Training file (default: 1,200 samples made for the run)."),
    arch: str = typer.Option("compact", help="alexnet | compact | compact_small."),
    batch_size: int = typer.Option(256, help="Global batch."),
    epochs: int = typer.Option(2, help="Epochs per run (the last one is reported)."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """`depthnav train` on 1 process beside torchrun with 2 (gloo): samples/s and ms per step."""
    from depthnav.learn.bench_ddp import format_report, run_benchmark

    _finish_bench("ddp", run_benchmark(data, arch, batch_size, epochs), format_report, check)


@bench_app.command("navigate")
@user_errors
def bench_navigate(
    arch: str = typer.Option("compact", help="Architecture of the learned planners' models."),
    barrels: int = typer.Option(5, help="Barrels per scene."),
    scenes: int = typer.Option(3, help="Episodes per planner and knowledge (each run quiet and loaded)."),
    runtime: str = typer.Option("onnx", help="Runtime of the learned planners' model files: onnx (ONNX "
                                "Runtime), torchscript or eager."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Checks and planning ms per replanning of every planner, p50/p99, quiet and beside a busy process."""
    from depthnav.navigate.bench import format_report, run_benchmark

    _finish_bench("navigate", run_benchmark(arch, barrels, scenes, runtime), format_report, check)


@bench_app.command("inference")
@user_errors
def bench_inference(
    archs: str = typer.Option("compact,compact_small", help="Comma-separated architectures."),
    calls: int = typer.Option(2000, help="Timed batch-1 calls per runtime and architecture."),
    threads: int = typer.Option(1, help="Intra-op threads (navigate's default: 1)."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Batch-1 latency of each runtime (eager, TorchScript file, ONNX file) x architecture, numpy in and out."""
    from depthnav.deploy.bench_export import format_latency_table, latency_table

    names = tuple(a.strip() for a in archs.split(",") if a.strip())
    _finish_bench("inference", latency_table(names, calls, threads), format_latency_table, check)


@bench_app.command("world")
@user_errors
def bench_world(
    repeats: int = typer.Option(7, help="Rounds per figure (the median is reported)."),
    check: bool = typer.Option(False, "--check", help=CHECK_HELP),
) -> None:
    """Bumper, footprint distance, global plan and render in sector_dense, each beside what it replaced."""
    from depthnav.navigate.bench_world import format_report, run_benchmark

    _finish_bench("world", run_benchmark(repeats), format_report, check)


def main() -> None:
    """The console entry point (``depthnav``): every error one line (:mod:`depthnav.cli_errors`)."""
    run_app(app)


if __name__ == "__main__":
    main()
