"""Animations of recorded trials: ``python -m analysis.animate RUN_DIR [--point N] [--trials K]
[--stride S]``.

Writes ``RUN_DIR/animations/pNN.mp4`` and ``pNN.gif``: the robots of the first K recorded
trials of grid point N over the printed field, each trial's cluster frame (x̂ longitudinal,
ŷ lateral, drawn at the cluster's position, as long as its size) and path so far, and, in a
corner, the time and each trial's controller state s. One frame per recorded servo step, or
every S-th (``--stride``); at the default 10 frames per second a video runs in real time for
a 10 Hz servo recorded every step. MP4 through ffmpeg from the ``imageio-ffmpeg`` wheel (no
system install), GIF through Pillow; both are matplotlib's animation writers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from jaxnav import cli
from jaxnav.analysis import figures, style
from jaxnav.engine.config import ConfigError

FORMATS = ("mp4", "gif")
SIZE_IN = (5.0, 5.4)  # at MP4_DPI: an even number of pixels each way, as H.264 needs
MP4_DPI = 100
GIF_DPI = 60  # smaller: a GIF stores every pixel of every frame


def frame_steps(n_steps: int, stride: int) -> np.ndarray:
    """The recorded steps that become frames: every ``stride``-th of ``n_steps``, from 0.

    Args:
        n_steps: recorded steps available (the shortest shown trial's).
        stride: one frame every ``stride`` recorded steps (>= 1).

    Returns:
        (ceil(n_steps / stride),) the steps' indices: 0, stride, 2 stride, ...
    """
    return np.arange(0, n_steps, stride)


def trials_of(run: figures.Run, g: int, k: int) -> list[pd.DataFrame]:
    """The first ``k`` recorded trials of grid point ``g``, each sorted by time.

    Args:
        run: the loaded run directory (``figures.load``).
        g: the grid point's index, 0 to ``len(run.points) - 1``.
        k: how many recorded trials at most, the lowest trial numbers first.

    Returns:
        One table per trial: its rows of ``trajectories.parquet``, sorted by ``t_s``, index
        reset.

    Raises:
        ConfigError: if the run recorded no trials (no or an empty ``trajectories.parquet``),
            if ``g`` is no grid point of the run, or if grid point ``g`` has no recorded trial.
    """
    t = run.trajectories
    if t is None or not len(t):
        raise ConfigError(
            f"{run.dir}: no recorded trials (trajectories.parquet); run the "
            f"sweep with record=K (K > 0)"
        )
    if not 0 <= g < len(run.points):
        raise ConfigError(
            f"--point {g}: no such grid point; the run has 0 to {len(run.points) - 1}"
        )
    t = t[t.grid_point == g]
    kept = sorted(t.trial.unique())[:k]
    if not kept:
        raise ConfigError(f"--point {g}: no recorded trials of this grid point")
    return [t[t.trial == i].sort_values("t_s").reset_index(drop=True) for i in kept]


def _writers(fps: float):
    import imageio_ffmpeg
    import matplotlib
    from matplotlib import animation

    matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    return {
        "mp4": (
            animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"]),
            MP4_DPI,
        ),
        "gif": (animation.PillowWriter(fps=fps), GIF_DPI),
    }


def animate(
    run: figures.Run,
    g: int = 0,
    trials: int = 1,
    stride: int = 1,
    fps: float = 10.0,
    formats: tuple[str, ...] = FORMATS,
    out_dir: Path | None = None,
) -> list[Path]:
    """Write the animation of grid point ``g``'s first ``trials`` recorded trials, one frame
    every ``stride`` recorded steps at ``fps`` frames per second, in each of ``formats``
    (mp4, gif), to ``out_dir`` (default ``RUN_DIR/animations``); returns the files.

    The trials are shown together, as long as the shortest of them is recorded.

    Args:
        run: the loaded run directory (``figures.load``); it must hold recorded trials.
        g: the grid point's index.
        trials: how many of its recorded trials to show together (the first ones).
        stride: one frame every ``stride`` recorded steps (>= 1).
        fps: frames per second of the written files.
        formats: which files to write, each ``"mp4"`` (H.264 through ffmpeg, at
            ``MP4_DPI``) or ``"gif"`` (Pillow, at ``GIF_DPI``).
        out_dir: the directory to write to (created if missing); default
            ``RUN_DIR/animations``.

    Returns:
        The files written, ``out_dir/pNN.FORMAT`` (``Run.slug``), one per entry of
        ``formats``, in its order.
    """
    import matplotlib.pyplot as plt

    trs = trials_of(run, g, trials)
    n_robots = run.formation(g).n_robots
    size_m = float(run.params(g).cluster_size)
    steps = frame_steps(min(len(tr) for tr in trs), stride)
    fig, ax = style.figure(width_in=SIZE_IN[0], height_in=SIZE_IN[1])
    figures._field_background(ax, run.params(g))
    ax.set_title(run.title(g), fontsize=7)
    artists = []
    for k, tr in enumerate(trs):
        colour = style.PALETTE[k % len(style.PALETTE)]
        (path,) = ax.plot([], [], lw=0.8, color=colour)
        (robots,) = ax.plot(
            [],
            [],
            "o",
            ms=4,
            mec="black",
            mew=0.4,
            color=colour,
            label=f"trial {int(tr.trial.iloc[0])}",
        )
        (x_axis,) = ax.plot([], [], lw=1.4, color=colour)
        (y_axis,) = ax.plot([], [], lw=1.4, ls=":", color=colour)
        artists.append((tr, path, robots, x_axis, y_axis))
    text = ax.text(
        0.02,
        0.98,
        "",
        transform=ax.transAxes,
        va="top",
        ha="left",
        fontsize=7,
        family="monospace",
        bbox={"facecolor": "white", "alpha": 0.8, "lw": 0},
    )
    ax.legend(loc="lower right", fontsize=6)

    def draw(step: int) -> None:
        lines = [f"t = {float(trs[0].t_s.iloc[step]):6.1f} s"]
        for tr, path, robots, x_axis, y_axis in artists:
            row = tr.iloc[step]
            path.set_data(tr.x_c_m.iloc[: step + 1], tr.y_c_m.iloc[: step + 1])
            robots.set_data(
                [row[f"x{i + 1}_m"] for i in range(n_robots)],
                [row[f"y{i + 1}_m"] for i in range(n_robots)],
            )
            c, th = np.array([row.x_c_m, row.y_c_m]), float(row.theta_c_rad)
            for line, angle in ((x_axis, th), (y_axis, th + np.pi / 2)):
                tip = c + size_m * np.array([np.cos(angle), np.sin(angle)])
                line.set_data([c[0], tip[0]], [c[1], tip[1]])
            state = f"s = {row.s:+.0f}" if row.active else "done"
            lines.append(f"trial {int(row.trial)}: {state}")
        text.set_text("\n".join(lines))

    out = Path(out_dir or run.dir / "animations")
    out.mkdir(parents=True, exist_ok=True)
    writers = _writers(fps)
    paths = [out / f"{run.slug(g)}.{f}" for f in formats]
    try:
        for fmt, path in zip(formats, paths, strict=True):
            writer, dpi = writers[fmt]
            with writer.saving(fig, str(path), dpi):
                for step in steps:
                    draw(int(step))
                    writer.grab_frame()
    finally:
        plt.close(fig)
    return paths


def _positive(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: not allowed; must be a whole number >= 1")
    return value


def main(argv: list[str] | None = None) -> None:
    """``python -m analysis.animate RUN_DIR [--point N] [--trials K] [--stride S] [--fps F]
    [--formats mp4,gif] [--out DIR]``: write the animations and print their paths. A bad
    argument, a directory without a finished sweep, or a run without the recorded trials
    asked for ends the command with exit status 2.

    Args:
        argv: the command line's arguments after the program's name (default
            ``sys.argv[1:]``).
    """
    parser = cli.ArgumentParser(
        prog=f"python -m {__spec__.name}", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("run_dir", type=Path, help="a sweep's output directory (record > 0)")
    parser.add_argument("--point", type=int, default=0, help="grid point (default 0)")
    parser.add_argument(
        "--trials", type=_positive, default=1, help="recorded trials to show together (default 1)"
    )
    parser.add_argument(
        "--stride", type=_positive, default=1, help="one frame every S recorded steps (default 1)"
    )
    parser.add_argument("--fps", type=_positive, default=10, help="frames per second (10)")
    parser.add_argument("--formats", default="mp4,gif", help="mp4, gif or both (mp4,gif)")
    parser.add_argument("--out", type=Path, help="directory (default RUN_DIR/animations)")
    args = parser.parse_args(argv)
    formats = tuple(f.strip() for f in args.formats.split(",") if f.strip())
    if not formats or set(formats) - set(FORMATS):
        parser.error(f"--formats {args.formats}: not allowed; --formats takes mp4, gif or mp4,gif")
    with cli.cli_errors(__spec__.name):
        run = figures.load(cli.run_dir(args.run_dir))
        written = animate(run, args.point, args.trials, args.stride, args.fps, formats, args.out)
    for p in written:
        print(p)


if __name__ == "__main__":
    main()
