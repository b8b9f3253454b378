"""manipctl animate: a saved run as a GIF (and an MP4 with ffmpeg)."""

from __future__ import annotations

from .common import EXIT_OK, command, console, option, positive_int


def add(sub) -> None:
    a = command(
        sub,
        "animate",
        run,
        help="draw a saved run (DIR/NAME) as a GIF of the arm moving",
        description="Read DIR/NAME (written by `manipctl run` or `reproduce`) and write "
        "DIR/NAME/animation.gif (and animation.mp4 when ffmpeg is on PATH): a planar arm in "
        "2-D with its desired tip path, a URDF arm as a 3-D skeleton, the visual scenarios with "
        "the image plane beside the arm.",
    )
    a.add_argument("run_dir", metavar="DIR/NAME", help="a saved run's folder")
    option(a, "--fps", positive_int, metavar="N", default=20, help="frames per second (default 20)")
    option(
        a,
        "--max-frames",
        positive_int,
        metavar="N",
        default=200,
        help="at most this many frames, evenly over the run (default 200)",
    )


def run(args) -> int:
    from ..scenarios import robot_of
    from ..simulate.results import SimResult

    res = SimResult.load(args.run_dir)
    out = res.animate(args.run_dir, robot=robot_of(res), fps=args.fps, max_frames=max(2, args.max_frames))
    console.print(f"{res.name}: wrote {', '.join(str(p) for p in out.values())}")
    return EXIT_OK
