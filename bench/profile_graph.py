#!/usr/bin/env python3
"""Where each process of the node graph spends its time: a py-spy sampling profile of one run (lockstep, or
``--mode realtime`` with its ``--placement``).

Starts ``run_experiment.py`` (every node its own process), finds the node processes in its process tree (/proc:
descendants whose command line names sim_node, player_node, usv_state_estimator, observer_node and the
controller's executable), and once the run is in steady state (``--skip`` sim seconds past tick 0) attaches
``py-spy record --rate 200 --format raw --nonblocking`` for ``--profile`` seconds to each of them and to
run_experiment's own process (it runs the recorder; should py-spy not recognise that interpreter, "Failed to
find python version", it tries again with ``--native``, else reports it as not profiled). When the run has
finished it prints, per process:

- the samples (py-spy leaves out idle samples: a thread asleep in a system call is not counted), and the CPU the
  process used during the profile, its main thread's (the one py-spy sees) and its other threads' (DDS's own);
- the share of samples in rclpy's ``Publisher.publish`` (conversion of the Python message, serialisation and the
  DDS write, all in native code under that call), in rosidl message classes outside it (constructing a message
  and checking its fields), and in deserialisation;
- "waiting in the executor": samples whose innermost Python frame is the node's spin loop (run_node's, or
  run_experiment's for the recorder), i.e. in ``spin_once``'s native code: waiting, waking up, taking and
  deserialising messages, and, on a loaded machine, woken but waiting for a core (py-spy counts a runnable thread
  as busy). ``--native`` samples the native frames too (py-spy then stops the process for each sample) and splits
  this into waiting (the innermost frame a libc wait) and the rest; rclpy's own frames have no symbols;
- what spin_once calls besides the callbacks: rclpy's Python (``Context.ok``) and the received message's
  Python object (rosidl ``__init__``);
- each executor callback (the subscription callbacks, and any timer's), by function;
- the top 8 functions by self time and the top 12 by inclusive time;

then the run's ``cpu_s_per_sim_s`` per role and ``realtime_factor`` (its summary.json), the total CPU seconds per
sim second over all processes, an estimate of those CPU seconds by cost (each share times the main thread's
part of the process's CPU; the other threads' part measured from /proc), the recorded messages per sim second of
each topic, and the real-time factor the total allows on N cores (at best N / total, if the work could overlap
perfectly; the lockstep chain of sim -> controller -> sim does not overlap, so it is a bound).

    .venv/bin/python bench/profile_graph.py --duration 25 --profile 12 --py-spy /path/to/py-spy
    .venv/bin/python bench/profile_graph.py --root /path/to/other/worktree --out /tmp/prof --json

py-spy is not a dependency of the workspace (``pip install py-spy``); without it the script exits 2. Attaching
needs ptrace rights over the processes (root, or kernel.yama.ptrace_scope 0).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# role -> executable, as run_experiment.py's NODES (the controller's comes from --controller)
NODE_EXES = {"player": "player_node", "estimator": "usv_state_estimator", "observer": "observer_node",
             "sim": "sim_node"}
CONTROLLER_EXE = {"ik": "ik_node", "dls": "dls_node", "mpc": "mpc_node", "mpc_fixed_tm": "mpc_node",
                  "mpc_true_tm": "mpc_node", "oracle": "mpc_node"}
ROLES = ("sim", "player", "estimator", "observer", "controller", "recorder")
# The function whose loop calls executor.spin_once, per process: the nodes' (usv_arm_common.node_utils) and
# run_experiment's (the recorder's).
LOOP_FUNCTIONS = ("run_node", "execute_run")
PROGRESS = re.compile(r"\]\s+sim\s+([0-9.]+)\s*/\s*([0-9.]+)\s*s")
# innermost native frames that mean the thread sleeps (in --native stacks)
WAIT_FUNCTIONS = re.compile(r"pthread_cond_(timed)?wait|futex|epoll_wait|^poll$|^ppoll$|select|nanosleep"
                            r"|sem_(timed)?wait")
FRAME = re.compile(r"^(?P<func>.*?) \((?P<file>[^()]*?)(?::(?P<line>\d+))?\)$")


class BenchError(RuntimeError):
    """A measurement that could not be made: one line, exit 1."""


# --------------------------------------------------------------------------------------------------
# Processes
# --------------------------------------------------------------------------------------------------


def proc_table() -> dict[int, tuple[int, list[str]]]:
    """pid -> (ppid, argv) of every process readable in /proc."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            argv = Path(f"/proc/{d}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        out[int(d)] = (ppid, [a.decode(errors="replace") for a in argv if a])
    return out


def find_nodes(root_pid: int, exes: dict[str, str]) -> dict[str, int]:
    """role -> pid of the descendants of root_pid whose argv[0] or argv[1] (the script run by python) is exes[role]."""
    table = proc_table()
    children = defaultdict(list)
    for pid, (ppid, _argv) in table.items():
        children[ppid].append(pid)
    found, stack = {}, list(children[root_pid])
    while stack:
        pid = stack.pop()
        stack += children[pid]
        names = {os.path.basename(a) for a in table[pid][1][:2]}
        for role, exe in exes.items():
            if exe in names and role not in found:
                found[role] = pid
    return found


def cpu_times(pid: int) -> tuple[float, float] | None:
    """(whole process, main thread) user + system CPU seconds, or None once it is gone."""
    tck = os.sysconf("SC_CLK_TCK")

    def read(path):
        f = Path(path).read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / tck

    try:
        return read(f"/proc/{pid}/stat"), read(f"/proc/{pid}/task/{pid}/stat")
    except (OSError, IndexError):
        return None


class Experiment:
    """run_experiment.py as a child; its output goes to a log, and its progress lines give the sim time."""

    def __init__(self, cmd: list[str], cwd: Path, log: Path, env: dict):
        self.sim_t = 0.0
        self.last_lines: list[str] = []
        self._log = open(log, "w")
        self.proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, text=True, bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            self.last_lines = (self.last_lines + [line.rstrip()])[-5:]
            m = PROGRESS.search(line)
            if m:
                self.sim_t = float(m.group(1))

    def wait(self, timeout: float) -> int:
        code = self.proc.wait(timeout)
        self._reader.join(5)
        self._log.close()
        return code

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()  # run_experiment stops its nodes (and they have PDEATHSIG)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def spy(py_spy: str, pid: int, seconds: float, rate: int, out: Path, native: bool = False) -> subprocess.Popen:
    cmd = [py_spy, "record", "--pid", str(pid), "--duration", str(int(round(seconds))), "--rate", str(rate),
           "--format", "raw", "-o", str(out)]
    # native stacks need the process stopped while they are read: --native goes without --nonblocking
    cmd += ["--native"] if native else ["--nonblocking"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            text=True)


def reap(p: subprocess.Popen, timeout: float) -> tuple[int, str, float]:
    """Wait for a py-spy: its exit code, its output and the CPU seconds it used."""
    deadline = time.monotonic() + timeout
    while True:
        pid, status, ru = os.wait4(p.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() > deadline:
            p.kill()
            pid, status, ru = os.wait4(p.pid, 0)
            break
        time.sleep(0.1)
    p.returncode = os.waitstatus_to_exitcode(status)
    text = p.stdout.read() if p.stdout else ""
    return p.returncode, text, ru.ru_utime + ru.ru_stime


# --------------------------------------------------------------------------------------------------
# Profiles
# --------------------------------------------------------------------------------------------------


def parse_frame(f: str) -> tuple[str, str, int | None]:
    m = FRAME.match(f)
    if not m:
        return f, "", None
    line = m.group("line")
    return m.group("func"), m.group("file"), int(line) if line else None


def fname(frame: tuple[str, str, int | None]) -> str:
    func, file, _ = frame
    return f"{func} ({file})" if file else func


def read_raw(path: Path) -> list[tuple[list[tuple[str, str, int | None]], int]]:
    """py-spy's raw format: one 'frame;frame;...;frame count' line per distinct stack, outermost first."""
    stacks = []
    for line in path.read_text(errors="replace").splitlines():
        stack, _, n = line.rstrip().rpartition(" ")
        if stack and n.isdigit():
            stacks.append(([parse_frame(f) for f in stack.split(";")], int(n)))
    return stacks


def python_frames(stack):
    """The stack without native frames (0x... addresses and libraries, which --native adds)."""
    return [f for f in stack if not (f[0].startswith("0x") or f[1].endswith(".so") or ".so." in f[1]
                                     or f[1].startswith("lib"))]


def is_message_class(frame) -> bool:
    """rosidl's generated Python message modules: <pkg>/msg/_<type>.py (setters, getters, __init__)."""
    return bool(re.search(r"/(msg|srv)/_[a-z0-9_]+\.py$", frame[1]))


def analyse(stacks) -> dict:
    total = sum(n for _, n in stacks)
    self_t, incl = Counter(), Counter()
    callbacks: Counter = Counter()
    publish_by: Counter = Counter()
    cat = Counter()
    # the spin loop's frame and the line in it that calls spin_once (the line under which most samples fall)
    loop_lines = Counter()
    for st, n in stacks:
        for f in python_frames(st):
            if f[0] in LOOP_FUNCTIONS:
                loop_lines[(f[0], f[1], f[2])] += n
                break
    spin = loop_lines.most_common(1)[0][0] if loop_lines else None
    for st, n in stacks:
        py = python_frames(st)
        if not py:
            cat["native only"] += n
            continue
        self_t[fname(py[-1])] += n
        for name in {fname(f) for f in py}:
            incl[name] += n
        names = [f[0] for f in py]
        in_publish = "Publisher.publish" in names
        if in_publish:
            cat["publish"] += n
            k = names.index("Publisher.publish")
            publish_by[py[k - 1][0] if k else "?"] += n
        elif any(is_message_class(f) for f in py):
            cat["message classes"] += n
        if any(f[0] == "deserialize_message" for f in py):
            cat["deserialize"] += n
        if spin is not None and spin in py:
            i = py.index(spin)
            if i == len(py) - 1:
                cat["executor"] += n
                native = st[st.index(spin) + 1:]
                if native:  # --native: what spin_once's native code was doing
                    cat["executor: waiting" if any(WAIT_FUNCTIONS.search(f[0]) for f in native[-3:])
                        else "executor: native work"] += n
            elif py[i + 1][1].startswith("rclpy/"):
                cat["executor: rclpy Python"] += n
            elif is_message_class(py[i + 1]):
                cat["executor: received message objects"] += n
            else:
                cb = py[i + 1]
                label = fname(cb)
                if "<lambda>" in cb[0] and i + 2 < len(py):  # a lambda that forwards: name what it calls
                    label += " -> " + py[i + 2][0]
                callbacks[label] += n
                cat["callbacks"] += n
        else:
            cat["outside the spin loop"] += n
    return {"samples": total, "self": self_t, "inclusive": incl, "callbacks": callbacks, "categories": cat,
            "publish_by": publish_by,
            "spin_loop": None if spin is None else f"{spin[0]} ({spin[1]}:{spin[2]})"}


def pct(n: int, total: int) -> float:
    return 100.0 * n / total if total else 0.0


def short(name: str, width: int = 78) -> str:
    return name if len(name) <= width else name[:width - 3] + "..."


def print_profile(role: str, info: dict, a: dict) -> None:
    t = a["samples"]
    c = a["categories"]
    head = f"== {role} (pid {info['pid']}): {t} samples in {info['seconds']:.0f} s at {info['rate']} Hz"
    if info.get("native"):
        head += " (--native, blocking)"
    print(head)
    if info.get("cpu_s") is not None:
        print(f"   CPU during the profile: {info['cpu_s']:.2f} s ({info['cpu_s'] / info['seconds']:.2f} of a core), "
              f"main thread {info['cpu_main_s']:.2f} s, other threads {info['cpu_s'] - info['cpu_main_s']:.2f} s")
    if a["spin_loop"] is None:
        print("   no spin loop found in the stacks (LOOP_FUNCTIONS)")
    print(f"   Publisher.publish (convert + serialise + DDS write) {pct(c['publish'], t):5.1f} %")
    for name, n in a["publish_by"].most_common():
        if pct(n, t) >= 0.5:
            print(f"      {pct(n, t):5.1f} %  from {short(name)}")
    print(f"   rosidl message classes outside publish              {pct(c['message classes'], t):5.1f} %")
    if c["deserialize"]:
        print(f"   rclpy deserialize_message                           {pct(c['deserialize'], t):5.1f} %")
    print(f"   waiting in the executor (spin_once's native code)   {pct(c['executor'], t):5.1f} %")
    for k in ("executor: waiting", "executor: native work"):
        if c[k]:
            print(f"      {pct(c[k], t):5.1f} %  {k.split(': ')[1]}")
    print(f"   spin_once's calls to rclpy Python (Context.ok)      {pct(c['executor: rclpy Python'], t):5.1f} %")
    print(f"   spin_once building received message objects         "
          f"{pct(c['executor: received message objects'], t):5.1f} %")
    print(f"   executor callbacks, together                        {pct(c['callbacks'], t):5.1f} %")
    for name, n in a["callbacks"].most_common():
        if pct(n, t) >= 0.5:
            print(f"      {pct(n, t):5.1f} %  {short(name)}")
    if c["outside the spin loop"]:
        print(f"   outside the spin loop                               {pct(c['outside the spin loop'], t):5.1f} %")
    print("   top 8 by self time:")
    for name, n in a["self"].most_common(8):
        print(f"      {pct(n, t):5.1f} %  {short(name)}")
    print("   top 12 by inclusive time:")
    for name, n in a["inclusive"].most_common(12):
        print(f"      {pct(n, t):5.1f} %  {short(name)}")


def as_json(a: dict) -> dict:
    t = a["samples"]
    return {"samples": t, "spin_loop": a["spin_loop"],
            "shares_pct": {k: round(pct(v, t), 2) for k, v in a["categories"].items()},
            "callbacks_pct": {k: round(pct(v, t), 2) for k, v in a["callbacks"].most_common()},
            "publish_by_caller_pct": {k: round(pct(v, t), 2) for k, v in a["publish_by"].most_common()},
            "top_self_pct": {k: round(pct(v, t), 2) for k, v in a["self"].most_common(8)},
            "top_inclusive_pct": {k: round(pct(v, t), 2) for k, v in a["inclusive"].most_common(12)}}


# --------------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------------


def topic_rates(recording: str | None, duration: float) -> dict[str, float]:
    """Messages per sim second of each topic the recorder wrote (the recording's MCAP statistics)."""
    try:
        from mcap.reader import make_reader

        files = sorted(Path(recording).glob("*.mcap")) if recording and Path(recording).is_dir() else [Path(recording)]
        counts: Counter = Counter()
        for f in files:
            with open(f, "rb") as fh:
                summ = make_reader(fh).get_summary()
            for cid, n in summ.statistics.channel_message_counts.items():
                counts[summ.channels[cid].topic] += n
    except Exception:  # no mcap module here, or no recording: the rates are a side figure
        return {}
    return {t: n / duration for t, n in counts.most_common()}


def resolve_py_spy(path: str) -> str | None:
    if os.sep in path:
        return path if os.path.isfile(path) and os.access(path, os.X_OK) else None
    return shutil.which(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=ROOT,
                    help="the workspace whose run_experiment.py runs (built; default: this script's repository)")
    ap.add_argument("--python", default=None, help="its interpreter (default ROOT/.venv/bin/python, else this one)")
    ap.add_argument("--world", default="realistic", help="run_experiment's --world (default realistic)")
    ap.add_argument("--scenario", default="open_sea", help="run_experiment's --scenario (default open_sea)")
    ap.add_argument("--controller", default="mpc", choices=sorted(CONTROLLER_EXE), help="one law")
    ap.add_argument("--duration", type=float, default=25.0, help="sim seconds of the run (default 25)")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                    help="run_experiment's --mode (default lockstep)")
    ap.add_argument("--placement", choices=["split", "shared"], default=None,
                    help="run_experiment's --placement in real time (default: its own, split)")
    ap.add_argument("--out", type=Path, default=None, help="output directory (default: a new one in /tmp)")
    ap.add_argument("--domain-base", type=int, default=None, help="run_experiment's --domain-base")
    ap.add_argument("--py-spy", default="py-spy", help="the py-spy executable (default: py-spy on PATH)")
    ap.add_argument("--profile", type=float, default=12.0, help="wall seconds each py-spy samples (default 12)")
    ap.add_argument("--rate", type=int, default=200, help="samples per second (default 200)")
    ap.add_argument("--skip", type=float, default=2.0,
                    help="sim seconds past tick 0 before the profile starts (default 2: steady state)")
    ap.add_argument("--startup-timeout", type=float, default=300.0, help="wall seconds for every node to appear")
    ap.add_argument("--native", action="store_true",
                    help="sample native frames too (py-spy stops each process per sample: slows the run)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a = ap.parse_args()
    py_spy = resolve_py_spy(a.py_spy)
    if py_spy is None:
        print(f"profile_graph.py: py-spy not found ({a.py_spy}): `pip install py-spy`, or give --py-spy PATH",
              file=sys.stderr)
        return 2
    if a.profile <= 0 or a.duration <= 0 or a.rate <= 0:
        print("profile_graph.py: --profile, --duration and --rate must be > 0", file=sys.stderr)
        return 2
    root = a.root.resolve()
    script = root / "run_experiment.py"
    if not script.is_file():
        print(f"profile_graph.py: {script} not found (--root)", file=sys.stderr)
        return 2
    python = a.python or (str(root / ".venv" / "bin" / "python") if (root / ".venv" / "bin" / "python").is_file()
                          else sys.executable)
    out = a.out or Path(tempfile.mkdtemp(prefix="profile_graph_"))
    out.mkdir(parents=True, exist_ok=True)
    run_out = out / "run"
    cmd = [python, str(script), "--world", a.world, "--scenario", a.scenario, "--controller", a.controller,
           "--seeds", "1", "--duration", f"{a.duration:g}", "--warmup", "1", "--no-visualization", "--force",
           "--out", str(run_out), "--mode", a.mode]
    if a.placement:
        cmd += ["--placement", a.placement]
    if a.domain_base is not None:
        cmd += ["--domain-base", str(a.domain_base)]
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    exes = {**NODE_EXES, "controller": CONTROLLER_EXE[a.controller]}
    if not a.json:
        print("running: " + " ".join(cmd[1:]), flush=True)
    exp = Experiment(cmd, root, out / "run_experiment.log", env)
    spies: dict[str, tuple[subprocess.Popen, dict]] = {}
    try:
        # The sim starts last, once the recorder hears everyone else: then every node of the run exists.
        t0 = time.monotonic()
        nodes = {}
        while "sim" not in nodes:
            if exp.proc.poll() is not None:
                raise BenchError(f"run_experiment.py exited ({exp.proc.returncode}) before the sim started: "
                                 + (exp.last_lines[-1] if exp.last_lines else "no output"))
            if time.monotonic() - t0 > a.startup_timeout:
                raise BenchError(f"the nodes did not all start in {a.startup_timeout:.0f} s (found {sorted(nodes)})")
            time.sleep(0.2)
            nodes = find_nodes(exp.proc.pid, exes)
        t_sim = time.monotonic()
        while exp.sim_t < a.skip and exp.proc.poll() is None and time.monotonic() - t_sim < 120:
            time.sleep(0.1)
        nodes = find_nodes(exp.proc.pid, exes)
        nodes["recorder"] = exp.proc.pid
        sim_at_start = exp.sim_t
        cpu0 = {r: cpu_times(p) for r, p in nodes.items()}
        for role, pid in nodes.items():
            info = {"pid": pid, "seconds": a.profile, "rate": a.rate, "file": out / f"{role}.txt",
                    "native": a.native}
            spies[role] = (spy(py_spy, pid, a.profile, a.rate, info["file"], native=a.native), info)
        time.sleep(a.profile)
        cpu1 = {r: cpu_times(p) for r, p in nodes.items()}
        sim_at_end = exp.sim_t
        spy_cpu = 0.0
        for role in list(spies):
            p, info = spies[role]
            code, text, cpu = reap(p, 30.0)
            spy_cpu += cpu
            if code != 0 or not info["file"].is_file():
                if "Failed to find python version" in text and not a.native and exp.proc.poll() is None:
                    # run_experiment's interpreter not recognised: try native unwinding, for what is left of the run
                    info["native"] = True
                    p2 = spy(py_spy, info["pid"], a.profile, a.rate, info["file"], native=True)
                    code, text, cpu = reap(p2, a.profile + 30.0)
                    spy_cpu += cpu
                if code != 0 or not info["file"].is_file():
                    info["error"] = (text.strip().splitlines() or ["no output"])[-1]
            c0, c1 = cpu0.get(role), cpu1.get(role)
            if c0 and c1:
                info["cpu_s"], info["cpu_main_s"] = c1[0] - c0[0], c1[1] - c0[1]
        code = exp.wait(60.0 + 20.0 * a.duration)
    except BenchError as e:
        exp.stop()
        print(f"profile_graph.py: {e}", file=sys.stderr)
        return 1
    except BaseException:
        for p, _ in spies.values():
            if p.poll() is None:
                p.kill()
        exp.stop()
        raise
    if code != 0:
        print(f"profile_graph.py: run_experiment.py exited {code}: "
              + (exp.last_lines[-1] if exp.last_lines else "no output") + f" (log: {out / 'run_experiment.log'})",
              file=sys.stderr)
        return 1
    try:
        row = json.loads((run_out / "summary.json").read_text())[0]
    except (OSError, ValueError, IndexError) as e:
        print(f"profile_graph.py: no summary.json in {run_out}: {e}", file=sys.stderr)
        return 1
    cpu = row.get("cpu_s_per_sim_s") or {}
    total = sum(cpu.values())
    profiles = {}
    for role in ROLES:
        if role in spies and "error" not in spies[role][1]:
            profiles[role] = analyse(read_raw(spies[role][1]["file"]))
    # CPU seconds per sim second by cost, estimated: a category's share of the samples times the main thread's
    # part of the run's cpu_s_per_sim_s (the main thread's part as measured during the profile)
    estimate = {}
    for role, prof in profiles.items():
        info = spies[role][1]
        if role not in cpu or not info.get("cpu_s"):
            continue
        main_s = cpu[role] * info["cpu_main_s"] / info["cpu_s"]
        c, t = prof["categories"], prof["samples"]
        estimate[role] = {
            "cpu_s_per_sim_s": cpu[role], "other_threads": round(cpu[role] - main_s, 4),
            "publish": round(main_s * c["publish"] / t, 4),
            "executor": round(main_s * (c["executor"] + c["executor: rclpy Python"]
                                        + c["executor: received message objects"]) / t, 4),
            "callbacks_without_publish": round(main_s * (c["callbacks"] - c["publish"]) / t, 4)}
    rates = topic_rates(row.get("recording"), a.duration)
    res = {
        "command": cmd[1:], "out": str(out), "profile_s": a.profile, "rate_hz": a.rate,
        "sim_time_profiled_s": [sim_at_start, sim_at_end], "py_spy_cpu_s": round(spy_cpu, 2),
        "realtime_factor": row.get("realtime_factor"), "cpu_s_per_sim_s": cpu,
        "total_cpu_s_per_sim_s": round(total, 4), "cores_here": os.cpu_count(),
        "cpu_s_per_sim_s_estimated_by_cost": estimate, "recorded_messages_per_sim_s": rates,
        "processes": {r: {**{k: (str(v) if isinstance(v, Path) else v) for k, v in spies[r][1].items()},
                          **(as_json(profiles[r]) if r in profiles else {})} for r in ROLES if r in spies},
    }
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"profiled {a.profile:.0f} s of wall time from sim {sim_at_start:.1f} s to about {sim_at_end:.1f} s "
          f"(progress lines every 2 s of wall); py-spy itself used {spy_cpu:.1f} CPU s; raw profiles in {out}")
    for role in ROLES:
        if role not in spies:
            continue
        info = spies[role][1]
        if role in profiles:
            print_profile(role, info, profiles[role])
        else:
            print(f"== {role} (pid {info['pid']}): not profiled: {info.get('error')}")
    print("\nthe run (summary.json, over the run proper):")
    for role in ROLES:
        if role in cpu:
            print(f"   cpu_s_per_sim_s {role:10} {cpu[role]:6.3f}")
    print(f"   total                      {total:6.3f} CPU s per sim s")
    rtf = row.get("realtime_factor")
    print(f"   realtime_factor {rtf:.3f}" if rtf is not None else "   realtime_factor: none")
    if estimate:
        print("CPU s per sim s by cost, estimated (share of samples x the main thread's part of cpu_s_per_sim_s;\n"
              "the executor's share also holds a woken thread's wait for a core, the others are then low by as much):")
        cols = ("cpu_s_per_sim_s", "other_threads", "publish", "executor", "callbacks_without_publish")
        print(f"   {'process':11}{'total':>8}{'DDS thr.':>10}{'publish':>9}{'executor':>10}{'callbacks':>11}")
        for role, e in estimate.items():
            print(f"   {role:11}" + "".join(f"{e[k]:{w}.3f}" for k, w in zip(cols, (8, 10, 9, 10, 11))))
        print(f"   {'all':11}" + "".join(f"{sum(e[k] for e in estimate.values()):{w}.3f}"
                                         for k, w in zip(cols, (8, 10, 9, 10, 11))))
        print("   (DDS thr.: the process's threads other than its Python main thread; callbacks: without their "
              "publish)")
    if rates:
        print("recorded messages per sim second: " + ", ".join(f"{t} {r:.0f}" for t, r in rates.items()))
    if total > 0:
        print("real-time factor the total allows on N cores (at best N / total, the work overlapping perfectly):")
        for n in sorted({1, 2, 4, 8, os.cpu_count() or 1}):
            here = "  (this machine)" if n == os.cpu_count() else ""
            print(f"   N = {n}: <= {n / total:5.2f}{here}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
