"""An experiment run drawn from its recording as an animated GIF: the arm on the rolling deck holding the plate.

Reads one run's mcap (run_experiment.py writes <out>/<scenario>_<controller>/recording/*.mcap) with the
evaluation's reader (experiment.metrics.read_recording) and the joint positions
(/joint_states/control_rate, else /joint_states, subsampled to the frame times), and draws each frame in the world
frame (z up), with matplotlib (Agg): the deck, a 2.5 m x 1.5 m rectangle in the usv's x-y plane at its origin,
moving with the vessel's true pose (/usv/truth/pose); the arm as segments base_link -> joint origins ->
end_effector_link (forward kinematics of usv_arm_common.model, base_link at the sim's base_offset_xyz/rpy in usv:
the run's run_params.yaml, else config/gen3_sim.yaml); the plate, a disc of 0.15 m radius on the recorded
end-effector pose, normal to its z axis; the reference plate as a translucent ghost disc at the task's reference of
the same stamp (the evaluation's: metrics.task_reference, from the run's world); the reference circle (its
positions over the run) as a thin line; and the sim time with the live errors: position |p_ee - p_ref| [cm] and
tilt (the angle between the plate's z axis and the reference's) [deg], the summary's figures tick by tick. With two runs: side by side, the
same time window and the same axes limits (fixed over the window), each panel titled with the run's
controller, scenario and world (the summary.json beside the run dir, else its run_params.yaml and name).

Writes FILE.gif (matplotlib.animation.PillowWriter) and prints its path, frame count, size in pixels and bytes.
Bad input (no run dir, no mcap, a recording without the topics, a window outside the run): one line on stderr
and exit 2.

Usage: .venv/bin/python bench/render_run.py RUN_DIR [RUN_DIR2] --out FILE.gif [--start 10] [--seconds 6]
       [--fps 10] [--width-px 900]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import sweep  # noqa: E402,F401  (puts the packages on sys.path)

PROG = "render_run.py"
JOINT_TOPICS = ("/joint_states/control_rate", "/joint_states")  # the 100 Hz tick ones first, else the 1 kHz
DECK_HALF = (1.25, 0.75)   # m: the deck rectangle around the usv origin, in its x-y plane
PLATE_RADIUS = 0.15        # m
DISC_POINTS = 36
ELEV, AZIM = 15.0, -60.0   # deg: low enough to see the plate tilt
DPI = 100
MARGIN = 0.1               # m around everything drawn
ZOOM = 1.1                 # of the 3-D box in its panel (mplot3d leaves much room around it)


class BadInput(Exception):
    """What is wrong with the input, where, and what to do: printed as one line, exit 2."""


@dataclass
class Panel:
    title: str
    ref_line: np.ndarray   # (M, 3) the reference positions over the whole run
    deck: np.ndarray       # (F, 4, 3)
    arm: np.ndarray        # (F, 9, 3): base_link, joints 1-7, end_effector_link
    plate: np.ndarray      # (F, DISC_POINTS, 3)
    ghost: np.ndarray      # (F, DISC_POINTS, 3)
    t: np.ndarray          # (F,) the end-effector stamps drawn
    pos_cm: np.ndarray     # (F,)
    tilt_deg: np.ndarray   # (F,)


# -- input -------------------------------------------------------------------------------------------------------
def find_mcap(arg: str) -> tuple[Path, Path]:
    """(run dir, mcap) of a run dir or of the path of its .mcap."""
    path = Path(arg)
    if path.suffix == ".mcap":
        if not path.is_file():
            raise BadInput(f"no recording {path}: give a run dir written by run_experiment.py or its "
                           f"recording/*.mcap")
        run_dir = path.parent.parent if path.parent.name == "recording" else path.parent
        return run_dir, path
    if not path.is_dir():
        raise BadInput(f"no run dir {path}: give a run dir written by run_experiment.py "
                       f"(<out>/<scenario>_<controller>) or its recording/*.mcap")
    found = sorted((path / "recording").glob("*.mcap")) or sorted(path.glob("*.mcap"))
    if not found:
        raise BadInput(f"no recording in {path} (no {path / 'recording'}/*.mcap): the run did not finish or was "
                       f"not recorded; give a finished run dir, or run run_experiment.py again")
    if len(found) > 1:
        raise BadInput(f"{len(found)} recordings in {found[0].parent}: give the path of the .mcap to draw")
    return path, found[0]


def _yaml(path: Path) -> dict:
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _params(doc: dict, node: str) -> dict:
    p = (doc.get(node) or {}).get("ros__parameters") or {}
    return p if isinstance(p, dict) else {}


def summary_row(run_dir: Path) -> dict | None:
    """The run's row of the summary.json beside its dir (None: none there)."""
    try:
        rows = json.loads((run_dir.parent / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    for row in rows if isinstance(rows, list) else []:
        rec = row.get("recording") if isinstance(row, dict) else None
        if rec and Path(rec).parent.parent.name == run_dir.name:
            return row
    return None


def run_title(run_dir: Path) -> str:
    """'<controller> · <scenario> (<world>)': summary.json's row of the run, else run_params.yaml and the dir name."""
    row = summary_row(run_dir)
    if row is not None and row.get("controller"):
        world = f" ({row['world']})" if row.get("world") else ""
        return f"{row['controller']} · {row.get('scenario', '?')}{world}"
    doc = _yaml(run_dir / "run_params.yaml")
    controller = next((_params(doc, n)["controller"] for n in doc if "controller" in _params(doc, n)), None)
    name = run_dir.name
    if "_seed" in name:
        name = name[:name.rindex("_seed")]
    if controller and name.endswith("_" + controller):
        scenario = name[:-len(controller) - 1]
    else:
        bag = _params(doc, "player_node").get("bag_path")
        scenario = Path(bag).name if bag else name
    return f"{controller or '?'} · {scenario}"


def base_offset(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """base_link in usv: (xyz, R) of the sim's base_offset_xyz/rpy, the run's, else config/gen3_sim.yaml's."""
    from usv_arm_common.rotations import rpy_matrix

    run = _params(_yaml(run_dir / "run_params.yaml"), "sim_node")
    cfg = _params(_yaml(ROOT / "config" / "gen3_sim.yaml"), "sim_node")
    xyz = run.get("base_offset_xyz", cfg.get("base_offset_xyz", [0.0, 0.0, 0.3]))
    rpy = run.get("base_offset_rpy", cfg.get("base_offset_rpy", [0.0, 0.0, 0.0]))
    return np.asarray(xyz, dtype=float), rpy_matrix(rpy)


def read_joints(mcap: Path, names: tuple[str, ...], t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (s) and (N, 7) joint positions in ``names`` order over [t0, t1] (a little more), from the first of
    JOINT_TOPICS the recording holds."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    lo, hi = t0 - 0.5, t1 + 0.5
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = None if summary is None else {ch.topic for ch in summary.channels.values()}
    for topic in JOINT_TOPICS:
        if topics is not None and topic not in topics:
            continue
        # The experiment's recorder logs at sim time: a log-time window skips the rest of the file; if a recording
        # logs otherwise, the whole topic is read.
        for window in ({"starting_at": int(max(lo, 0.0) * 1e9), "ending_at": int(hi * 1e9)}, {}):
            stamps, rows = [], []
            with open(mcap, "rb") as f:
                for _s, _c, message in make_reader(f).iter_messages(topics=[topic], **window):
                    msg = deserialize_message(message.data, JointState)
                    t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                    if not lo <= t <= hi:
                        continue
                    idx = {n: i for i, n in enumerate(msg.name)}
                    if any(n not in idx or idx[n] >= len(msg.position) for n in names):
                        raise BadInput(f"{mcap}: {topic} lacks joints of the Gen3 model ({', '.join(names)}), has "
                                       f"{', '.join(msg.name)}: give a recording of this workspace's arm")
                    stamps.append(t)
                    rows.append([msg.position[idx[n]] for n in names])
            if stamps:
                order = np.argsort(stamps)
                return np.asarray(stamps)[order], np.asarray(rows, dtype=float)[order]
    raise BadInput(f"{mcap}: no joint positions ({' or '.join(JOINT_TOPICS)}) between {t0:.2f} and {t1:.2f} s: "
                   f"record the sim's joint states (run_experiment.py does)")


def nearest(t: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index into the sorted stamps t of the sample nearest each time of ``at``."""
    i = np.clip(np.searchsorted(t, at), 1, len(t) - 1)
    return np.where(np.abs(t[i - 1] - at) <= np.abs(t[i] - at), i - 1, i)


def disc(center: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(F, DISC_POINTS, 3): a disc of PLATE_RADIUS about each center, in the x-y plane of each R (F, 3, 3)."""
    a = np.linspace(0.0, 2.0 * np.pi, DISC_POINTS, endpoint=False)
    return (center[:, None, :] + PLATE_RADIUS * (np.cos(a)[None, :, None] * R[:, None, :, 0]
                                                 + np.sin(a)[None, :, None] * R[:, None, :, 1]))


def run_world(run_dir: Path, given: str | None) -> str:
    """The world the run ran in: --world, else its summary.json row, else realistic (run_experiment's default)."""
    if given:
        return given
    row = summary_row(run_dir)
    return str(row["world"]) if row is not None and row.get("world") else "realistic"


def task_of(run_dir: Path, world: str | None):
    """The task the run is scored against (the evaluation's: metrics.task_reference), from its world."""
    import run_experiment
    from experiment.world import WorldError, load_world

    try:
        return run_experiment.visualization_args(load_world(run_world(run_dir, world)))["task"]
    except WorldError as e:
        raise BadInput(str(e)) from None


def load_panel(arg: str, times: np.ndarray, seconds: float, world: str | None = None) -> Panel:
    """The geometry of one run at each frame time."""
    import pinocchio as pin

    from experiment.metrics import TRUTH_POSE_TOPIC, read_recording
    from usv_arm_common.model import load_gen3_model
    from usv_arm_common.rotations import tilt_angle

    run_dir, mcap = find_mcap(arg)
    try:
        rec = read_recording(mcap)
    except ValueError as e:  # the reader's own message: which topic is missing
        raise BadInput(f"{e}; give a complete run's recording") from None
    except Exception as e:  # noqa: BLE001  (an unfinished or damaged file: mcap's errors have no common base)
        raise BadInput(f"{mcap}: cannot read the recording ({type(e).__name__}: {str(e)[:120]}): it is unfinished "
                       f"or damaged; give a finished run") from None
    truth = rec.base_truth
    if truth is None or truth.t.size < 2:
        raise BadInput(f"{mcap}: the recording has no {TRUTH_POSE_TOPIC} (the vessel's true pose): give a run "
                       f"recorded by run_experiment.py, which records it")
    t_lo = max(rec.ee.t[0], rec.ref.t[0], truth.t[0])
    t_hi = min(rec.ee.t[-1], rec.ref.t[-1], truth.t[-1])
    start, end = float(times[0]), float(times[0]) + seconds
    if start < t_lo - 1e-6 or end > t_hi + 0.011:
        raise BadInput(f"window {start:g}-{end:g} s lies outside the run {run_dir} (recorded {t_lo:.2f}-{t_hi:.2f} s "
                       f"of sim time): give --start and --seconds within it")
    gen3 = load_gen3_model()
    tq, Q = read_joints(mcap, gen3.joint_names, start, end)
    if tq[0] > start + 0.011 or tq[-1] < times[-1] - 0.011:
        raise BadInput(f"{mcap}: joint positions cover only {tq[0]:.2f}-{tq[-1]:.2f} s, not the window "
                       f"{start:g}-{end:g} s: give a window the joint states cover")

    ie = nearest(rec.ee.t, times)
    # the task's reference at the same ticks (what the evaluation scores), not the controller's own view
    from experiment.metrics import task_reference

    task = task_of(run_dir, world)
    ref_p, ref_R = task_reference(rec.ee.t[ie], task, truth)
    ref_line = task_reference(rec.ee.t[rec.ee.t >= rec.ref.t[0]], task, truth)[0]
    it = nearest(truth.t, times)
    iq = nearest(tq, times)
    p_u, R_u = truth.p[it], truth.R[it]
    off_p, off_R = base_offset(run_dir)
    p_b = p_u + R_u @ off_p
    R_b = R_u @ off_R

    arm = []
    for k, q in enumerate(Q[iq]):
        pin.framesForwardKinematics(gen3.model, gen3.data, gen3.pin_q(q))
        pts = [gen3.data.oMi[j].translation for j in range(gen3.model.njoints)]  # universe = base_link
        pts.append(gen3.data.oMf[gen3.ee_frame_id].translation)
        arm.append(p_b[k] + np.asarray(pts) @ R_b[k].T)
    corners = np.array([[s * DECK_HALF[0], r * DECK_HALF[1], 0.0] for s, r in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    deck = p_u[:, None, :] + np.einsum("fij,cj->fci", R_u, corners)

    R_ee, R_ref = rec.ee.R[ie], ref_R
    return Panel(title=run_title(run_dir), ref_line=ref_line, deck=deck, arm=np.asarray(arm),
                 plate=disc(rec.ee.p[ie], R_ee), ghost=disc(ref_p, R_ref), t=rec.ee.t[ie],
                 pos_cm=100.0 * np.linalg.norm(rec.ee.p[ie] - ref_p, axis=1),
                 tilt_deg=np.degrees(tilt_angle(R_ee, R_ref)))


# -- drawing -----------------------------------------------------------------------------------------------------
def limits(panels: list[Panel]) -> tuple[np.ndarray, np.ndarray]:
    """One box (lo, hi) holding everything drawn in every panel over the window: the same scale side by side."""
    pts = np.concatenate([np.concatenate([p.deck.reshape(-1, 3), p.arm.reshape(-1, 3), p.plate.reshape(-1, 3),
                                          p.ghost.reshape(-1, 3), p.ref_line]) for p in panels])
    return pts.min(axis=0) - MARGIN, pts.max(axis=0) + MARGIN


def render(panels: list[Panel], out: Path, fps: float, width_px: int) -> tuple[int, int, int]:
    """Write the GIF; (frames, width, height) in pixels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = len(panels)
    height_px = max(200, int(round(0.85 * width_px / n / 2.0)) * 2)
    fig = plt.figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI, facecolor="white")
    lo, hi = limits(panels)
    artists = []
    for k, p in enumerate(panels):
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo, zoom=ZOOM)  # metres alike on every axis
        ax.locator_params(nbins=5)
        ax.view_init(elev=ELEV, azim=AZIM)
        ax.set_title(p.title, fontsize=9)
        ax.set_xlabel("x [m]", fontsize=7, labelpad=-6)
        ax.set_ylabel("y [m]", fontsize=7, labelpad=-6)
        ax.set_zlabel("z [m]", fontsize=7, labelpad=-6)
        ax.tick_params(labelsize=6, pad=-2)
        ax.plot(*p.ref_line.T, color="tab:green", lw=0.6, alpha=0.8)
        deck = Poly3DCollection([p.deck[0]], facecolor="0.75", edgecolor="0.45", alpha=0.6, lw=0.8)
        ghost = Poly3DCollection([p.ghost[0]], facecolor="tab:green", edgecolor="tab:green", alpha=0.25, lw=0.6)
        plate = Poly3DCollection([p.plate[0]], facecolor="tab:orange", edgecolor="saddlebrown", alpha=0.9, lw=0.6)
        for c in (deck, ghost, plate):
            ax.add_collection3d(c)
        (arm,) = ax.plot(*p.arm[0].T, "-o", color="tab:blue", lw=2.5, ms=2.5, mfc="navy", mec="navy")
        text = ax.text2D(0.5, 0.9, "", transform=ax.transAxes, fontsize=7.5, family="monospace", ha="center")
        artists.append((deck, ghost, plate, arm, text))
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.94, wspace=0.0)

    frames = len(panels[0].t)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(out), dpi=DPI):
        for f in range(frames):
            for p, (deck, ghost, plate, arm, text) in zip(panels, artists):
                deck.set_verts([p.deck[f]])
                ghost.set_verts([p.ghost[f]])
                plate.set_verts([p.plate[f]])
                arm.set_data_3d(*p.arm[f].T)
                text.set_text(f"t = {p.t[f]:6.2f} s   position {p.pos_cm[f]:5.2f} cm   tilt {p.tilt_deg[f]:5.2f}°")
            writer.grab_frame()
    plt.close(fig)
    return frames, width_px, height_px


# -- command line ------------------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        sys.stderr.write(f"{PROG}: {message} (see --help)\n")
        sys.exit(2)


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return v


def main(argv=None) -> int:
    ap = _Parser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="RUN_DIR", help="a run dir (or its .mcap); two: side by side")
    ap.add_argument("--out", required=True, type=Path, help="the GIF to write (FILE.gif)")
    ap.add_argument("--start", type=float, default=10.0, help="first frame [s of sim time] (10)")
    ap.add_argument("--seconds", type=_positive, default=6.0, help="length of the window [s] (6)")
    ap.add_argument("--fps", type=_positive, default=10.0, help="frames per second of sim time and of the GIF (10)")
    ap.add_argument("--world", default=None,
                    help="the world the runs ran in (default: their summary.json, else realistic): the task's reference")
    ap.add_argument("--width-px", type=int, default=None,
                    help="width of the GIF [px] (450 per panel: 900 for two)")
    a = ap.parse_args(argv)
    try:
        if len(a.runs) > 2:
            raise BadInput(f"{len(a.runs)} run dirs given: draw one, or two side by side")
        if a.start < 0:
            raise BadInput(f"--start {a.start:g}: sim time starts at 0; give --start >= 0")
        width = a.width_px if a.width_px is not None else 450 * len(a.runs)
        if not 200 <= width <= 4000:
            raise BadInput(f"--width-px {width}: give 200 to 4000 pixels")
        if a.out.suffix.lower() != ".gif":
            raise BadInput(f"--out {a.out}: the output is a GIF; give a path ending in .gif")
        frames = int(round(a.seconds * a.fps))
        if frames < 1:
            raise BadInput(f"--seconds {a.seconds:g} at --fps {a.fps:g} is no frame: give a longer window")
        try:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            if not os.access(a.out.parent, os.W_OK) or (a.out.exists() and not os.access(a.out, os.W_OK)):
                raise PermissionError(13, "permission denied")
        except OSError as e:
            raise BadInput(f"--out {a.out}: cannot write it ({e.strerror or e}); give a writable path") from None
        times = a.start + np.arange(frames) / a.fps
        panels = [load_panel(r, times, a.seconds, a.world) for r in a.runs]
        n, w, h = render(panels, a.out, a.fps, width)
    except BadInput as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001  (one line, never a traceback)
        print(f"{PROG}: failed: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    size = a.out.stat().st_size
    print(f"wrote {a.out}: {n} frames, {w}x{h} px, {size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
