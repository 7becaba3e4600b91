#!/usr/bin/env python3
"""Adversarial reliability harness for the `traverse` binary.

Feeds the built binary bad inputs and faults and checks the README's promise
for each one: bad input (a user's mistake or a malformed / odd file) gets
exactly one line on stderr, `traverse <cmd>: error: <file or option>: <field>:
<expectation>`, and exit status 2; never `internal error` / exit 1, never a
crash or signal, never a hang, never a silently wrong answer; inputs are never
modified; a product folder is either the complete product of one run or
recognisably incomplete.

Classes (--only N[,N...]):
   1 JSON (and other text) numbers the reader cannot represent
   2 pathological nesting
   3 images whose size disagrees with the calibration
   4 non-regular files where a file is expected (FIFO, /dev/zero, /dev/null, directory)
   5 outputs that cannot be written
   6 an output that is also an input
   7 interrupted / failed re-runs into an existing product folder
   8 impossible option values
   9 header fields that ask for absurd allocations
  10 the one-line promise: no stray libpng / OpenCV lines on a failing or degraded run
  11 paths in a manifest that leave the dataset folder

Usage:
  scripts/reliability.py [--binary build/release/traverse] [--only 3,4] [--keep] [--verbose]

Every case runs the binary with the flags a careful user would use to get
only errors on stderr (`--quiet` for odometry, `--log-level error` for every
command), under an address-space limit (so an absurd allocation fails inside
the binary instead of exhausting the machine), in its own process group, with
a timeout (a FIFO case gets --fifo-timeout seconds: refusing one is instant).
Standard library only. Scratch data go to a temporary folder, removed at the
end unless --keep. Exit status: 0 if every case passes, 1 otherwise.
"""

import argparse
import errno
import hashlib
import json
import os
import random
import re
import resource
import shlex
import shutil
import signal
import stat
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import zlib

CLASS_NAMES = {
    1: "unrepresentable numbers",
    2: "pathological nesting",
    3: "image size vs calibration",
    4: "non-regular files",
    5: "unwritable outputs",
    6: "output is an input",
    7: "interrupted / failed re-runs",
    8: "impossible option values",
    9: "absurd allocations",
    10: "one-line promise (library output)",
    11: "paths leaving the dataset",
}

BIG_FILE = 64 << 20  # files above this size are hashed by size + mtime (sparse fixtures)
SPDLOG_LINE = re.compile(r"^\[\d\d:\d\d:\d\d\.\d{3}\] \[")


class FixtureError(Exception):
    pass


# ---------------------------------------------------------------------------------------------
# small file helpers

def png_bytes(width, height, seed=1, data=None):
    """An 8-bit greyscale PNG (random texture unless `data` is given)."""
    if data is None:
        rnd = random.Random(seed)
        rows = []
        for _ in range(height):
            rows.append(b"\x00" + bytes(rnd.getrandbits(8) for _ in range(width)))
        raw = b"".join(rows)
    else:
        raw = data

    def chunk(kind, payload):
        return (struct.pack(">I", len(payload)) + kind + payload +
                struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def png_huge_header(width, height):
    """A PNG whose IHDR claims width x height but whose data hold a few rows."""
    raw = b"".join(b"\x00" + bytes(64) for _ in range(4))
    return png_bytes(width, height, data=raw)


def write_bytes(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(data)


def write_text(path, text):
    write_bytes(path, text.encode())


def read_text(path):
    with open(path, "rb") as f:
        return f.read().decode("utf-8", errors="replace")


def write_with_field(src, dest, line, col, raw):
    """Writes the whitespace-separated text file `src` to `dest` (which may be
    `src`) with field `col` of line `line` (both from 0) replaced by `raw`."""
    lines = read_text(src).splitlines()
    fields = lines[line].split()
    fields[col] = raw
    lines[line] = " ".join(fields)
    write_text(dest, "\n".join(lines) + "\n")


def replace_with(path, kind, target=None):
    """Replace `path` by a FIFO, a directory or a symlink to `target`."""
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
    elif os.path.lexists(path):
        os.remove(path)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dir":
        os.makedirs(path)
    elif kind == "symlink":
        os.symlink(target, path)
    else:
        raise ValueError(kind)


def tree_digest(path):
    """{relative path: digest} of a file or folder, not following symlinks."""
    out = {}

    def visit(p, rel):
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            out[rel] = "missing"
            return
        if stat.S_ISLNK(st.st_mode):
            out[rel] = "link:" + os.readlink(p)
        elif stat.S_ISDIR(st.st_mode):
            out[rel] = "dir"
            for name in sorted(os.listdir(p)):
                visit(os.path.join(p, name), rel + "/" + name)
        elif stat.S_ISREG(st.st_mode):
            if st.st_size > BIG_FILE:
                out[rel] = f"big:{st.st_size}:{st.st_mtime_ns}"
            else:
                h = hashlib.sha256()
                with open(p, "rb") as f:
                    for block in iter(lambda: f.read(1 << 20), b""):
                        h.update(block)
                out[rel] = h.hexdigest()
        else:
            out[rel] = f"special:{stat.S_IFMT(st.st_mode):o}"

    visit(path, ".")
    return out


def diff_digest(before, after):
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    return changed


def quick_state(path, exclude=("./run.log",)):
    """{rel: (size, mtime, inode)} of a folder tree (cheap, for polling)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(path):
        for name in dirnames + filenames:
            full = os.path.join(dirpath, name)
            rel = "./" + os.path.relpath(full, path)
            if rel in exclude:
                continue
            try:
                st = os.lstat(full)
            except FileNotFoundError:
                continue
            out[rel] = (st.st_size, st.st_mtime_ns, st.st_ino)
    return out


def read_csv_rows(path):
    lines = [l for l in read_text(path).splitlines() if l.strip() and not l.lstrip().startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    return header, [dict(zip(header, [x.strip() for x in l.split(",")])) for l in lines[1:]]


def write_csv_rows(path, header, rows):
    write_text(path, ",".join(header) + "\n" + "".join(",".join(r[h] for h in header) + "\n" for r in rows))


RAW = "@@RAW-JSON-TOKEN@@"


def json_with_raw(obj, keypath, raw):
    """Dump `obj` as JSON text with the value at keypath replaced by the raw token `raw`."""
    target = obj
    for k in keypath[:-1]:
        if isinstance(k, str) and k not in target:
            target[k] = {}
        target = target[k]
    target[keypath[-1]] = RAW
    return json.dumps(obj, indent=2).replace('"' + RAW + '"', raw)


def deep(n, kind="array"):
    if kind == "array":
        return "[" * n + "]" * n
    return '{"a":' * n + "0" + "}" * n


# ---------------------------------------------------------------------------------------------

class Run:
    def __init__(self, rc, out, err, elapsed, timed_out):
        self.rc, self.out, self.err, self.elapsed, self.timed_out = rc, out, err, elapsed, timed_out

    @property
    def err_text(self):
        return self.err.decode("utf-8", errors="replace")

    @property
    def lines(self):
        return [l for l in self.err_text.splitlines() if l.strip()]

    def describe(self):
        if self.timed_out:
            return f"timed out after {self.elapsed:.0f} s (hang)"
        if self.rc is not None and self.rc < 0:
            try:
                name = signal.Signals(-self.rc).name
            except ValueError:
                name = str(-self.rc)
            return f"killed by signal {name}"
        return f"exit {self.rc}"


class Result:
    def __init__(self, cls, group, name, cmdline, expected, run, passed, why, inputs_modified):
        self.cls, self.group, self.name, self.cmdline, self.expected = cls, group, name, cmdline, expected
        self.rc = None if run is None else (("timeout" if run.timed_out else run.rc))
        self.lines = [] if run is None else run.lines
        self.internal = run is not None and "internal error" in run.err_text
        self.elapsed = 0.0 if run is None else run.elapsed
        self.passed, self.why, self.inputs_modified = passed, why, inputs_modified


class Harness:
    def __init__(self, args):
        self.binary = os.path.abspath(args.binary)
        self.data = os.path.abspath(args.data)
        self.only = args.only
        self.keep = args.keep
        self.verbose = args.verbose
        self.timeout = args.timeout
        self.fifo_timeout = args.fifo_timeout
        self.mem_gb = args.mem_limit_gb
        self.root = tempfile.mkdtemp(prefix="traverse-reliability-")
        self.fix = os.path.join(self.root, "fixtures")
        self.work = os.path.join(self.root, "cases")
        os.makedirs(self.fix)
        os.makedirs(self.work)
        self.results = []
        self.fixtures = {}
        self.fixture_errors = {}
        self.counter = 0
        self.quiet_cache = {}
        self.t_start = time.monotonic()

    # -- running the binary -------------------------------------------------------------------

    def wait_binary(self):
        waited = False
        deadline = time.monotonic() + 45 * 60
        while True:
            try:
                st = os.stat(self.binary)
                if stat.S_ISREG(st.st_mode) and os.access(self.binary, os.X_OK) and time.time() - st.st_mtime > 3:
                    if waited:
                        self.log(f"binary {self.binary} is back")
                    return
            except FileNotFoundError:
                pass
            if time.monotonic() > deadline:
                sys.exit(f"reliability: {self.binary} did not appear within 45 minutes")
            if not waited:
                self.log(f"waiting for {self.binary} ...")
                waited = True
            time.sleep(5)

    def limits(self, mem_gb):
        def apply():
            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
            if mem_gb:
                limit = int(mem_gb * (1 << 30))
                resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        return apply

    def spawn(self, argv, mem_gb=None, cwd=None, stdout=subprocess.PIPE, stderr=subprocess.PIPE):
        mem = self.mem_gb if mem_gb is None else (min(mem_gb, self.mem_gb) if self.mem_gb else 0)
        for attempt in range(60):
            self.wait_binary()
            try:
                return subprocess.Popen([self.binary] + argv, stdin=subprocess.DEVNULL, stdout=stdout,
                                        stderr=stderr, cwd=cwd, start_new_session=True,
                                        preexec_fn=self.limits(mem))
            except OSError as e:
                if e.errno in (errno.ENOENT, errno.ETXTBSY, errno.ENOEXEC, errno.EACCES):
                    time.sleep(5)  # being rebuilt
                    continue
                raise
        raise RuntimeError("could not start the binary")

    def run(self, argv, timeout=None, mem_gb=None, cwd=None):
        timeout = timeout or self.timeout
        t0 = time.monotonic()
        p = self.spawn(argv, mem_gb, cwd)
        try:
            out, err = p.communicate(timeout=timeout)
            timed_out = False
        except subprocess.TimeoutExpired:
            self.killpg(p)
            out, err = p.communicate()
            timed_out = True
        return Run(p.returncode, out, err, time.monotonic() - t0, timed_out)

    def spawn_and_kill(self, argv, parent, product, strategy, settle, exclude=None):
        """Runs argv and SIGKILLs it at `strategy`: "publish" (the moment `product`
        itself changes), "staging"/"first-change" (`settle` s after anything appears
        in `parent` or changes in `product`), or a number of seconds. Returns
        (finished before the kill, seconds run)."""
        state = (lambda: quick_state(product)) if exclude is None else (lambda: quick_state(product, exclude=exclude))
        base = (sorted(os.listdir(parent)), state())
        p = self.spawn(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t0 = time.monotonic()
        changed = None
        while p.poll() is None:
            el = time.monotonic() - t0
            if strategy == "publish" and state() != base[1]:
                break
            if strategy in ("staging", "first-change") and changed is None and \
                    (sorted(os.listdir(parent)), state()) != base:
                changed = el
            if changed is not None and el >= changed + settle:
                break
            if isinstance(strategy, float) and el >= strategy:
                break
            if el > 120:
                break
            time.sleep(0.01)
        finished = p.poll() is not None
        if not finished:
            self.killpg(p)
            p.wait()
        return finished, time.monotonic() - t0, p.returncode

    @staticmethod
    def killpg(p):
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def log(self, msg):
        print(f"[{time.monotonic() - self.t_start:6.1f}s] {msg}", file=sys.stderr, flush=True)

    # -- scratch ------------------------------------------------------------------------------

    def scratch(self, name):
        # A neutral folder name: a label in the path would satisfy the checks that the error line
        # names the field or file at fault. The label goes into CASE.txt beside the data.
        self.counter += 1
        d = os.path.join(self.work, f"c{self.counter:03d}")
        os.makedirs(d)
        write_text(os.path.join(d, "CASE.txt"), name + "\n")
        return d

    def done_with(self, d):
        if not self.keep and d and os.path.isdir(d):
            shutil.rmtree(d, ignore_errors=True)

    def copy(self, fixture, dest):
        src = self.fixture(fixture)
        shutil.copytree(src, dest, symlinks=True)
        return dest

    # -- fixtures -----------------------------------------------------------------------------

    def fixture(self, name):
        if name in self.fixtures:
            return self.fixtures[name]
        if name in self.fixture_errors:
            raise FixtureError(self.fixture_errors[name])
        try:
            path = getattr(self, "make_" + name)()
        except FixtureError as e:
            self.fixture_errors[name] = str(e)
            raise
        self.fixtures[name] = path
        return path

    def simulate_fixture(self, name, argv):
        out = os.path.join(self.fix, name)
        self.log(f"fixture {name}: traverse simulate {' '.join(argv)}")
        r = self.run(["simulate"] + argv + ["--out", out, "--threads", "2", "--log-level", "error"], timeout=300)
        if r.rc != 0 or not os.path.isfile(os.path.join(out, "dataset.json")):
            raise FixtureError(f"traverse simulate {' '.join(argv)}: {r.describe()}: "
                               f"{' | '.join(r.lines[:2])}")
        return out

    def make_sim(self):
        return self.simulate_fixture("sim", ["--scenario", "tiny", "--frames", "4"])

    def make_sim_seed2(self):
        """The complete product of the re-run that class 7 interrupts (simulate is deterministic)."""
        return self.simulate_fixture("sim_seed2", ["--scenario", "tiny", "--seed", "2"])

    def make_mono(self):
        return self.simulate_fixture("mono", ["--scenario", "flat-straight", "--frames", "4"])

    def make_devon(self):
        src = os.path.join(self.data, "devon_island")
        if not os.path.isdir(src):
            raise FixtureError(f"{src}: missing")
        out = os.path.join(self.fix, "devon")
        os.makedirs(os.path.join(out, "images"))
        os.makedirs(os.path.join(out, "matches"))
        shutil.copy(os.path.join(src, "calibration.json"), out)
        for i in range(1, 7):
            shutil.copy(os.path.join(src, "images", f"grey-rectified-left-{i:06d}.pgm"), os.path.join(out, "images"))
        for i in range(1, 6):
            shutil.copy(os.path.join(src, "matches", f"{i:06d}_{i + 1:06d}.csv"), os.path.join(out, "matches"))
        return out

    def make_kitti(self):
        src = os.path.join(self.data, "kitti_seq2_stereo")
        if not os.path.isdir(src):
            raise FixtureError(f"{src}: missing")
        out = os.path.join(self.fix, "kitti")
        for side in ("image_l", "image_r"):
            os.makedirs(os.path.join(out, side))
            for i in range(6):
                shutil.copy(os.path.join(src, side, f"{i:06d}.png"), os.path.join(out, side))
        shutil.copy(os.path.join(src, "calib.txt"), out)
        poses = read_text(os.path.join(src, "poses.txt")).splitlines()[:6]
        write_text(os.path.join(out, "poses.txt"), "\n".join(poses) + "\n")
        write_text(os.path.join(out, "times.txt"), "".join(f"{0.1 * i:.6f}\n" for i in range(6)))
        return out

    def make_traj(self):
        out = os.path.join(self.fix, "traj")
        os.makedirs(out)
        import math
        gt, est, kitti = [], [], []
        rnd = random.Random(7)
        for i in range(60):
            t = 0.1 * i
            yaw = 0.01 * i
            x, y = 0.25 * i, 0.5 * math.sin(0.05 * i)
            qz, qw = math.sin(yaw / 2), math.cos(yaw / 2)
            gt.append(f"{t:.9f} {x:.9f} {y:.9f} 0.000000000 0.000000000000 0.000000000000 {qz:.12f} {qw:.12f}")
            est.append(f"{t:.9f} {x + rnd.gauss(0, 0.01):.9f} {y + rnd.gauss(0, 0.01):.9f} 0.000000000 "
                       f"0.000000000000 0.000000000000 {qz:.12f} {qw:.12f}")
            c, s = math.cos(yaw), math.sin(yaw)
            kitti.append(" ".join(f"{v:.9e}" for v in (c, -s, 0, x, s, c, 0, y, 0, 0, 1, 0)))
        write_text(os.path.join(out, "gt.tum"), "# t tx ty tz qx qy qz qw\n" + "\n".join(gt) + "\n")
        write_text(os.path.join(out, "est.tum"), "# t tx ty tz qx qy qz qw\n" + "\n".join(est) + "\n")
        write_text(os.path.join(out, "poses.txt"), "\n".join(kitti) + "\n")
        write_text(os.path.join(out, "times.txt"), "".join(f"{0.1 * i:.6f}\n" for i in range(60)))
        return out

    def make_msl(self):
        src = os.path.join(self.data, "msl_navcam")
        if not os.path.isdir(src):
            raise FixtureError(f"{src}: missing")
        out = os.path.join(self.fix, "msl")
        shutil.copytree(src, out)
        for name in os.listdir(out):
            os.chmod(os.path.join(out, name), 0o644)
        return out

    # dataset helpers --------------------------------------------------------------------------

    @staticmethod
    def frames_of(ds):
        return read_csv_rows(os.path.join(ds, "frames.csv"))

    @staticmethod
    def manifest(ds):
        with open(os.path.join(ds, "dataset.json")) as f:
            return json.load(f)

    @staticmethod
    def image_size(path):
        with open(path, "rb") as f:
            head = f.read(24)
        return struct.unpack(">II", head[16:24])

    # -- the check ----------------------------------------------------------------------------

    def quiet_flags(self, cmd):
        """`--quiet` where the command has it, else `--log-level error`."""
        if cmd not in self.quiet_cache:
            r = self.run([cmd, "--help"], timeout=30)
            self.quiet_cache[cmd] = ["--quiet"] if b"--quiet" in r.out else ["--log-level", "error"]
        return list(self.quiet_cache[cmd])

    def wanted(self, cls):
        return not self.only or cls in self.only

    def case(self, cls, group, name, argv, expect="refuse", inputs=(), mention=(), timeout=None, mem_gb=None,
             flagged=None, must_not_exist=(), max_seconds=None, post=None, cwd=None, flags=True):
        """Run one case and record its result.

        expect: 'refuse' (exit 2, one `traverse <cmd>: error: X: Y` line), 'ok' (exit 0, silent stderr),
        'refuse|ok', 'flagged' (exit 0 and the frames `flagged` = (ws, [index...]) are fallbacks in
        odometry.json), 'refuse|flagged'."""
        argv = [str(a) for a in argv]
        cmd = argv[0]
        if flags:
            argv += [a for a in self.quiet_flags(cmd) if a not in argv]
        cmdline = "traverse " + " ".join(shlex.quote(a) for a in argv)
        before = {p: tree_digest(p) for p in inputs}
        run = self.run(argv, timeout=timeout, mem_gb=mem_gb, cwd=cwd)
        why = []
        modified = False
        for p in inputs:
            changed = diff_digest(before[p], tree_digest(p))
            if changed:
                modified = True
                why.append(f"input modified: {os.path.basename(p.rstrip('/'))}: {', '.join(changed[:3])}")
        refusal_problems = self.refusal_problems(run, cmd, mention)
        silent_ok = run.rc == 0 and not run.timed_out and not run.lines
        ok_problems = [] if silent_ok else (
            [f"{run.describe()}, expected exit 0"] if run.rc != 0 or run.timed_out else
            [f"exit 0 but {len(run.lines)} stderr line(s), expected none"])
        flag_problems = []
        if flagged is not None and run.rc == 0 and not run.timed_out:
            flag_problems = self.flag_problems(*flagged)
        if expect == "refuse":
            why += refusal_problems
        elif expect == "ok":
            why += ok_problems
        elif expect == "refuse|ok":
            if refusal_problems and ok_problems:
                why += refusal_problems if run.rc != 0 else ok_problems
        elif expect == "flagged":
            why += ok_problems + (flag_problems if not ok_problems else [])
        elif expect == "refuse|flagged":
            if run.rc == 0 and not run.timed_out:
                why += ok_problems + flag_problems
            else:
                why += refusal_problems
        else:
            raise ValueError(expect)
        if "internal error" in run.err_text and not any("internal error" in w for w in why):
            why.append("stderr says 'internal error'")
        for p in must_not_exist:
            if os.path.lexists(p):
                why.append(f"left {os.path.basename(p)} behind")
        if max_seconds is not None and run.elapsed > max_seconds and not run.timed_out:
            why.append(f"took {run.elapsed:.1f} s (expected under {max_seconds} s)")
        if post is not None:
            why += post(run)
        self.record(Result(cls, group, name, cmdline, expect, run, not why, why, modified))
        return run

    def refusal_problems(self, run, cmd, mention=()):
        why = []
        if run.timed_out or run.rc is None or run.rc < 0:
            return [run.describe()]
        if run.rc == 0:
            why.append("accepted (exit 0), expected a refusal (exit 2)")
        elif run.rc != 2:
            why.append(f"exit {run.rc}, expected 2")
        lines = run.lines
        if run.rc != 0 and len(lines) != 1:
            why.append(f"{len(lines)} stderr lines, expected exactly 1")
        prefix = f"traverse {cmd}: error: "
        line = next((l for l in lines if l.startswith(prefix)), None)
        if run.rc != 0:
            if line is None:
                why.append(f"no '{prefix}...' line")
            else:
                rest = line[len(prefix):]
                line = line.replace(self.root, "<scratch>")  # only what the binary wrote counts below
                if ": " not in rest:
                    why.append("error line lacks '<what>: <expectation>'")
                for m in mention:
                    if isinstance(m, tuple):  # (regex, description)
                        if not re.search(m[0], line):
                            why.append(f"error line names no {m[1]}")
                    elif not any(alt.lower() in line.lower() for alt in m.split("|")):
                        why.append(f"error line does not name '{m}'")
        return why

    @staticmethod
    def flag_problems(ws, indices):
        path = os.path.join(ws, "odometry.json")
        try:
            with open(path) as f:
                report = json.load(f)
        except (OSError, ValueError) as e:
            return [f"odometry.json unreadable: {e}"]
        frames = {f.get("index"): f for f in report.get("frames", [])}
        why = []
        for i in indices:
            f = frames.get(i)
            if f is None:
                why.append(f"frame {i} missing from odometry.json")
            elif "fallback" not in f:
                why.append(f"frame {i} not flagged as a fallback in odometry.json")
        return why

    def record(self, result):
        self.results.append(result)
        if self.verbose or not result.passed:
            mark = "PASS" if result.passed else "FAIL"
            self.log(f"{mark} [{result.cls}] {result.group}: {result.name}" +
                     ("" if result.passed else f" -- {'; '.join(result.why)}"))

    def fail(self, cls, group, name, cmdline, why):
        self.record(Result(cls, group, name, cmdline, "-", None, False, [why], False))

    def guarded(self, cls, group, name, fn):
        """Run a case builder; fixture or harness problems become a failed case, not a crash."""
        if not self.wanted(cls):
            return
        d = None
        try:
            d = self.scratch(name)
            fn(d)
        except FixtureError as e:
            self.fail(cls, group, name, "(fixture)", f"fixture unavailable: {e}")
        except Exception as e:  # a harness bug must not stop the run
            self.fail(cls, group, name, "(harness)", f"harness error: {e!r} at "
                      f"{traceback.extract_tb(e.__traceback__)[-1].lineno}")
        finally:
            self.done_with(d)

    # =========================================================================================
    # class 1: numbers the reader cannot represent

    def class1(self):
        def field_or_line(fname, keypath):
            key = [k for k in keypath if isinstance(k, str)][-1]
            return (re.escape(fname) + r":\d+|" + re.escape(key), f"field ({key}) or line of {fname}")

        g_ds_info, g_ds_odo, g_cal = "info: dataset.json", "odometry: dataset.json", "odometry: Devon calibration.json"
        fields = [
            (["version"], "1e400"), (["version"], "18446744073709551616"),
            (["cameras", 0, "fx"], "1e400"), (["cameras", 0, "fy"], "-1e400"), (["cameras", 0, "cx"], "1e400"),
            (["cameras", 0, "width"], "18446744073709551616"), (["cameras", 0, "height"], "1e400"),
            (["cameras", 0, "width"], "9223372036854775808"),
            (["cameras", 1, "height"], "-99999999999999999999999999"),
            (["cameras", 0, "rover_from_camera", "translation", 0], "1e400"),
            (["cameras", 0, "rover_from_camera", "rotation_xyzw", 3], "-1e400"),
            (["cameras", 0, "distortion", 0], "-1e400"),
            (["imu", "rate_hz"], "1e400"), (["imu", "gyro_noise_density"], "1e400"),
            (["wheels", "track_width_m"], "-1e400"),
            (["gpr", "samples_per_trace"], "18446744073709551616"), (["gpr", "samples_per_trace"], "1e400"),
            (["metadata", "seed"], "1e400"), (["metadata", "scenario"], "-1e400"),
        ]
        for keypath, raw in fields:
            label = ".".join(str(k) for k in keypath) + " = " + raw

            def build(d, keypath=keypath, raw=raw):
                ds = self.copy("sim", os.path.join(d, "ds"))
                text = json_with_raw(self.manifest(ds), keypath, raw)
                write_text(os.path.join(ds, "dataset.json"), text)
                self.case(1, g_ds_info, label, ["info", ds], inputs=[ds],
                          mention=["dataset.json", field_or_line("dataset.json", keypath)])
            self.guarded(1, g_ds_info, label, build)

        def ignored_member(d):
            ds = self.copy("sim", os.path.join(d, "ds"))
            write_text(os.path.join(ds, "dataset.json"), json_with_raw(self.manifest(ds), ["comment"], "1e400"))
            self.case(1, g_ds_info, "unknown member comment = 1e400", ["info", ds], inputs=[ds],
                      mention=["dataset.json", field_or_line("dataset.json", ["comment"])])
        self.guarded(1, g_ds_info, "unknown member = 1e400", ignored_member)

        for keypath, raw in [(["cameras", 0, "cx"], "1e-400"), (["metadata", "tiny"], "-1e-400")]:
            label = ".".join(str(k) for k in keypath) + " = " + raw + " (representable: accepted)"

            def build(d, keypath=keypath, raw=raw):
                ds = self.copy("sim", os.path.join(d, "ds"))
                write_text(os.path.join(ds, "dataset.json"), json_with_raw(self.manifest(ds), keypath, raw))
                self.case(1, g_ds_info, label, ["info", ds], expect="ok", inputs=[ds])
            self.guarded(1, g_ds_info, label, build)

        for keypath, raw in [(["cameras", 0, "fx"], "1e400"), (["cameras", 1, "width"], "18446744073709551616"),
                             (["cameras", 0, "rover_from_camera", "translation", 2], "-1e400")]:
            label = ".".join(str(k) for k in keypath) + " = " + raw

            def build(d, keypath=keypath, raw=raw):
                ds = self.copy("sim", os.path.join(d, "ds"))
                write_text(os.path.join(ds, "dataset.json"), json_with_raw(self.manifest(ds), keypath, raw))
                ws = os.path.join(d, "ws")
                self.case(1, g_ds_odo, label, ["odometry", ds, "--out", ws], inputs=[ds],
                          mention=["dataset.json", field_or_line("dataset.json", keypath)],
                          must_not_exist=[os.path.join(ws, "trajectory.tum")])
            self.guarded(1, g_ds_odo, label, build)

        cal_fields = [("baseline_m", "1e400"), ("focal_px", "-1e400"), ("cu_px", "1e400"), ("cv_px", "-1e400"),
                      ("width", "18446744073709551616"), ("height", "1e400"),
                      ("width", "99999999999999999999999999"), ("height", "9223372036854775808")]
        for key, raw in cal_fields:
            label = f"{key} = {raw}"

            def build(d, key=key, raw=raw):
                dv = self.copy("devon", os.path.join(d, "devon"))
                cal = os.path.join(dv, "calibration.json")
                write_text(cal, json_with_raw(json.loads(read_text(cal)), [key], raw))
                ws = os.path.join(d, "ws")
                self.case(1, g_cal, label, ["odometry", dv, "--out", ws], inputs=[dv],
                          mention=["calibration.json", field_or_line("calibration.json", [key])],
                          must_not_exist=[os.path.join(ws, "trajectory.tum")])
            self.guarded(1, g_cal, label, build)

        def cal_ignored(d):
            dv = self.copy("devon", os.path.join(d, "devon"))
            cal = os.path.join(dv, "calibration.json")
            write_text(cal, json_with_raw(json.loads(read_text(cal)), ["description"], "1e400"))
            self.case(1, g_cal, "description = 1e400 (ignored member)",
                      ["odometry", dv, "--out", os.path.join(d, "ws")], inputs=[dv],
                      mention=["calibration.json", field_or_line("calibration.json", ["description"])])
        self.guarded(1, g_cal, "description = 1e400", cal_ignored)

        def cal_tiny(d):
            dv = self.copy("devon", os.path.join(d, "devon"))
            cal = os.path.join(dv, "calibration.json")
            write_text(cal, json_with_raw(json.loads(read_text(cal)), ["extra_small"], "1e-400"))
            self.case(1, g_cal, "extra_small = 1e-400 (representable: accepted)",
                      ["odometry", dv, "--out", os.path.join(d, "ws")], expect="ok", inputs=[dv])
        self.guarded(1, g_cal, "extra_small = 1e-400", cal_tiny)

        # The text readers: CSV, TUM, KITTI, PDS3.
        def csv_field(fname, column, raw, group, cmd):
            def build(d):
                ds = self.copy("sim", os.path.join(d, "ds"))
                path = os.path.join(ds, fname)
                header, rows = read_csv_rows(path)
                rows[1][column] = raw
                write_csv_rows(path, header, rows)
                argv = ["info", ds] if cmd == "info" else ["odometry", ds, "--out", os.path.join(d, "ws")]
                self.case(1, group, f"{fname} {column} = {raw}", argv, inputs=[ds], mention=[fname])
            self.guarded(1, group, f"{fname} {column} = {raw}", build)

        csv_field("frames.csv", "index", "18446744073709551616", "info: frames.csv", "info")
        csv_field("frames.csv", "t", "1e400", "info: frames.csv", "info")
        csv_field("imu.csv", "ax", "-1e400", "info: imu.csv", "info")
        csv_field("wheels.csv", "left_rad", "1e400", "odometry: wheels.csv", "odometry")

        def tum_field(col, raw, cmd):
            def build(d):
                t = self.fixture("traj")
                gt = os.path.join(d, "gt.tum")
                write_with_field(os.path.join(t, "gt.tum"), gt, 5, col, raw)
                if cmd == "info":
                    self.case(1, "info: TUM trajectory", f"field {col} = {raw}", ["info", gt], inputs=[gt],
                              mention=["gt.tum"])
                else:
                    self.case(1, "eval: TUM trajectory", f"field {col} = {raw}",
                              ["eval", "--gt", gt, "--est", os.path.join(t, "est.tum")], inputs=[gt], mention=["gt.tum"])
            self.guarded(1, f"{cmd}: TUM trajectory", f"field {col} = {raw}", build)

        tum_field(0, "1e400", "info")
        tum_field(1, "-1e400", "eval")
        tum_field(0, "18446744073709551616e300", "eval")

        def kitti_times(d):
            t = self.fixture("traj")
            times = os.path.join(d, "times.txt")
            lines = read_text(os.path.join(t, "times.txt")).splitlines()
            lines[3] = "1e400"
            write_text(times, "\n".join(lines) + "\n")
            poses = os.path.join(t, "poses.txt")
            self.case(1, "eval: KITTI times.txt", "times.txt line 4 = 1e400",
                      ["eval", "--gt", poses, "--gt-times", times, "--est", poses], inputs=[times],
                      mention=["times.txt"])
        self.guarded(1, "eval: KITTI times.txt", "times = 1e400", kitti_times)

        def kitti_calib(d):
            k = self.copy("kitti", os.path.join(d, "kitti"))
            write_with_field(os.path.join(k, "calib.txt"), os.path.join(k, "calib.txt"), 0, 1, "1e400")
            self.case(1, "info: KITTI calib.txt", "P0 fx = 1e400", ["info", k], inputs=[k], mention=["calib.txt"])
        self.guarded(1, "info: KITTI calib.txt", "P0 fx = 1e400", kitti_calib)

        def kitti_poses(d):
            k = self.copy("kitti", os.path.join(d, "kitti"))
            write_with_field(os.path.join(k, "poses.txt"), os.path.join(k, "poses.txt"), 2, 3, "-1e400")
            self.case(1, "info: KITTI poses.txt", "pose 3 tx = -1e400", ["info", k], inputs=[k], mention=["poses.txt"])
        self.guarded(1, "info: KITTI poses.txt", "pose tx = -1e400", kitti_poses)

        def devon_match(d):
            dv = self.copy("devon", os.path.join(d, "devon"))
            path = os.path.join(dv, "matches", "000003_000004.csv")
            header, rows = read_csv_rows(path)
            rows[2]["uL1"] = "1e400"
            write_csv_rows(path, header, rows)
            self.case(1, "odometry: Devon matches", "uL1 = 1e400", ["odometry", dv, "--out", os.path.join(d, "ws")],
                      inputs=[dv], mention=["000003_000004.csv"])
        self.guarded(1, "odometry: Devon matches", "uL1 = 1e400", devon_match)

        def pds3_number(old, new, label):
            def build(d):
                m = self.copy("msl", os.path.join(d, "msl"))
                lbl = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".LBL")][0]
                text = read_text(lbl)
                text2 = re.sub(old, new, text, count=1)
                assert text2 != text, label
                write_text(lbl, text2)
                self.case(1, "info: PDS3 label", label, ["info", lbl], inputs=[m], mention=[".LBL"])
            self.guarded(1, "info: PDS3 label", label, build)

        pds3_number(r"(OBJECT\s*=\s*IMAGE\s*\r?\n(?:.*\r?\n)*?\s*LINES\s*=\s*)1024", r"\g<1>99999999999999999999",
                    "IMAGE/LINES = 99999999999999999999")
        pds3_number(r"(MODEL_COMPONENT_1\s*=\s*\()[^,]*", r"\g<1>1e400", "MODEL_COMPONENT_1 = (1e400, ...)")
        pds3_number(r"(MODEL_COMPONENT_2\s*=\s*\()[^,]*", r"\g<1>-1.0e99999", "MODEL_COMPONENT_2 = (-1.0e99999, ...)")

    # =========================================================================================
    # class 2: pathological nesting

    def class2(self):
        g = "info: dataset.json"
        root_cases = [("root: 100000 x '['", "[" * 100000), ("root: 100000 x '{\"a\":'", '{"a":' * 100000),
                      ("root: 1000000 x '['", "[" * 1000000),
                      ("root: 100000 nested arrays, closed", deep(100000))]
        for label, text in root_cases:
            def build(d, text=text):
                ds = self.copy("sim", os.path.join(d, "ds"))
                write_text(os.path.join(ds, "dataset.json"), text)
                self.case(2, g, label, ["info", ds], inputs=[ds],
                          mention=["dataset.json", (r"dataset\.json:\d+", "line of the nesting")])
            self.guarded(2, g, label, build)

        member_cases = [
            ("metadata: 100000 nested arrays (kept member)", ["metadata"], deep(100000), "refuse"),
            ("metadata: 100000 nested objects (kept member)", ["metadata"], deep(100000, "object"), "refuse"),
            ("metadata: 1000000 nested arrays (kept member)", ["metadata"], deep(1000000), "refuse"),
            ("metadata: 101 nested arrays (just over the documented 100)", ["metadata"], deep(101), "refuse"),
            ("metadata: 50 nested arrays (within the limit)", ["metadata"], deep(50), "ok"),
            ("metadata: 100000 x '[' unclosed", ["metadata"], "[" * 100000, "refuse"),
            ("cameras[0].name: 100000 nested arrays", ["cameras", 0, "name"], deep(100000), "refuse"),
            ("cameras: 100000 nested arrays", ["cameras"], deep(100000), "refuse"),
            ("unknown member: 100000 nested objects", ["x_extra"], deep(100000, "object"), "refuse"),
            ("stereo: 100000 nested objects", ["stereo"], deep(100000, "object"), "refuse"),
        ]
        for label, keypath, raw, expect in member_cases:
            def build(d, keypath=keypath, raw=raw, expect=expect):
                ds = self.copy("sim", os.path.join(d, "ds"))
                write_text(os.path.join(ds, "dataset.json"), json_with_raw(self.manifest(ds), keypath, raw))
                key = [k for k in keypath if isinstance(k, str)][-1]
                where = (r"dataset\.json:\d+|" + re.escape(key), f"line or member ({key}) of the nesting")
                self.case(2, g, label, ["info", ds], expect=expect, inputs=[ds], mention=["dataset.json", where])
            self.guarded(2, g, label, build)

        for label, raw, expect in [("metadata: 100000 nested arrays (kept member)", deep(100000), "refuse"),
                                   ("metadata: 100000 x '{\"a\":' unclosed", '{"a":' * 100000, "refuse")]:
            def build(d, raw=raw, expect=expect):
                ds = self.copy("sim", os.path.join(d, "ds"))
                write_text(os.path.join(ds, "dataset.json"), json_with_raw(self.manifest(ds), ["metadata"], raw))
                ws = os.path.join(d, "ws")
                post = None
                if expect == "refuse|ok":
                    def post(run, ws=ws):
                        if run.rc != 0:
                            return []
                        try:
                            with open(os.path.join(ws, "odometry.json")) as f:
                                json.load(f)
                            return []
                        except (OSError, ValueError, RecursionError) as e:
                            return [f"exit 0 but odometry.json unreadable: {str(e)[:60]}"]
                self.case(2, "odometry: dataset.json", label, ["odometry", ds, "--out", ws, "--max-frames", "2"],
                          expect=expect, inputs=[ds], mention=["dataset.json"], post=post)
            self.guarded(2, "odometry: dataset.json", label, build)

        gc = "odometry: Devon calibration.json"
        for label, text_fn, expect in [
                ("root: 100000 x '['", lambda c: "[" * 100000, "refuse"),
                ("root: 100000 x '{\"a\":'", lambda c: '{"a":' * 100000, "refuse"),
                ("description: 100000 nested arrays", lambda c: json_with_raw(c, ["description"], deep(100000)),
                 "refuse"),
                ("width: 100000 nested objects", lambda c: json_with_raw(c, ["width"], deep(100000, "object")),
                 "refuse")]:
            def build(d, text_fn=text_fn, expect=expect):
                dv = self.copy("devon", os.path.join(d, "devon"))
                cal = os.path.join(dv, "calibration.json")
                write_text(cal, text_fn(json.loads(read_text(cal))))
                self.case(2, gc, label, ["odometry", dv, "--out", os.path.join(d, "ws")], expect=expect, inputs=[dv],
                          mention=["calibration.json"])
            self.guarded(2, gc, label, build)

        gp = "info: PDS3 label"
        for label, body in [
                ("value: 100000 nested '('", "X = " + "(" * 100000 + "1" + ")" * 100000 + "\r\n"),
                ("value: 100000 x '(' unclosed", "X = " + "(" * 100000 + "\r\n"),
                ("20000 nested GROUP blocks", "".join(f"GROUP = G{i}\r\n" for i in range(20000)) +
                 "".join(f"END_GROUP = G{i}\r\n" for i in reversed(range(20000))))]:
            def build(d, body=body):
                lbl = os.path.join(d, "NEST.LBL")
                write_text(lbl, "PDS_VERSION_ID = PDS3\r\nRECORD_BYTES = 2048\r\n" + body + "END\r\n")
                self.case(2, gp, label, ["info", lbl], inputs=[lbl], mention=["NEST.LBL"])
            self.guarded(2, gp, label, build)

    # =========================================================================================
    # class 3: image sizes that disagree with the calibration

    def class3(self):
        def resize(ds, rel, w, h, seed=3):
            write_bytes(os.path.join(ds, rel), png_bytes(w, h, seed))

        def one_frame(fixture, side, group, label, w_scale, method=()):
            def build(d):
                ds = self.copy(fixture, os.path.join(d, "ds"))
                _, rows = self.frames_of(ds)
                row = rows[2]
                w, h = self.image_size(os.path.join(ds, row[side]))
                resize(ds, row[side], int(w * w_scale), int(h * w_scale))
                ws = os.path.join(d, "ws")
                self.case(3, group, label, ["odometry", ds, "--out", ws, *method], expect="flagged", inputs=[ds],
                          flagged=(ws, [int(row["index"])]))
            self.guarded(3, group, label, build)

        def all_frames(fixture, sides, group, label, method=()):
            def build(d):
                ds = self.copy(fixture, os.path.join(d, "ds"))
                _, rows = self.frames_of(ds)
                for row in rows:
                    for side in sides:
                        w, h = self.image_size(os.path.join(ds, row[side]))
                        resize(ds, row[side], w // 2, h // 2)
                ws = os.path.join(d, "ws")
                self.case(3, group, label, ["odometry", ds, "--out", ws, *method], inputs=[ds], max_seconds=20,
                          must_not_exist=[os.path.join(ws, "trajectory.tum"), os.path.join(ws, "odometry.json")])
            self.guarded(3, group, label, build)

        gs, gm, gk = "odometry: stereo images", "odometry: mono images", "odometry: KITTI images"
        one_frame("sim", "left", gs, "frame 3 left image half size -> flagged fallback", 0.5)
        one_frame("sim", "right", gs, "frame 3 right image half size -> flagged fallback", 0.5)
        one_frame("sim", "left", gs, "frame 3 left image double size -> flagged fallback", 2.0)
        all_frames("sim", ["left", "right"], gs, "every frame half size -> refused before work")
        all_frames("sim", ["left"], gs, "every left image half size -> refused before work")
        all_frames("sim", ["right"], gs, "every right image half size -> refused before work")
        one_frame("mono", "left", gm, "frame 3 half size -> flagged fallback", 0.5, ["--method", "mono"])
        one_frame("mono", "left", gm, "frame 3 double size -> flagged fallback", 2.0, ["--method", "mono"])
        all_frames("mono", ["left"], gm, "every frame half size -> refused before work", ["--method", "mono"])

        kitti_mono = ["--method", "mono", "--patch-width", "4", "--patch-depth", "2", "--patch-distance", "9",
                      "--min-gradient", "6", "--mono-plane-tilt", "1"]
        for label, side, method in [("stereo: left 000003.png of another size -> flagged", "image_l", ()),
                                    ("stereo: right 000003.png of another size -> flagged", "image_r", ()),
                                    ("mono: left 000003.png of another size -> flagged", "image_l", kitti_mono)]:
            def build(d, side=side, method=method):
                k = self.copy("kitti", os.path.join(d, "kitti"))
                write_bytes(os.path.join(k, side, "000003.png"), png_bytes(620, 188, 5))
                ws = os.path.join(d, "ws")
                self.case(3, gk, label, ["odometry", k, "--out", ws, *method], expect="flagged", inputs=[k],
                          flagged=(ws, [3]))
            self.guarded(3, gk, label, build)

        def kitti_all_right(d):
            k = self.copy("kitti", os.path.join(d, "kitti"))
            for i in range(6):
                write_bytes(os.path.join(k, "image_r", f"{i:06d}.png"), png_bytes(620, 188, i))
            ws = os.path.join(d, "ws")
            self.case(3, gk, "stereo: every right image of another size -> refused before work",
                      ["odometry", k, "--out", ws], inputs=[k], max_seconds=20,
                      must_not_exist=[os.path.join(ws, "trajectory.tum")])
        self.guarded(3, gk, "every right image other size", kitti_all_right)

        def kitti_first_other(d):
            k = self.copy("kitti", os.path.join(d, "kitti"))
            write_bytes(os.path.join(k, "image_l", "000000.png"), png_bytes(620, 188, 9))
            write_bytes(os.path.join(k, "image_r", "000000.png"), png_bytes(620, 188, 10))
            ws = os.path.join(d, "ws")
            # The size comes from the first image: the five others disagree with it. Flagging them
            # all, or refusing, is acceptable; a silent success is not.
            self.case(3, gk, "stereo: first pair of another size than the other five -> refuse or flag",
                      ["odometry", k, "--out", ws], expect="refuse|flagged", inputs=[k],
                      flagged=(ws, [1, 2, 3, 4, 5]))
        self.guarded(3, gk, "first pair other size", kitti_first_other)

        gd = "odometry: Devon images"

        def devon_one(d):
            dv = self.copy("devon", os.path.join(d, "devon"))
            write_bytes(os.path.join(dv, "images", "grey-rectified-left-000003.pgm"),
                        b"P5\n640 480\n255\n" + bytes(640 * 480))
            self.case(3, gd, "one PGM 640x480 (documented: refused)", ["odometry", dv, "--out", os.path.join(d, "ws")],
                      inputs=[dv], mention=["grey-rectified-left-000003.pgm"])
        self.guarded(3, gd, "one PGM other size", devon_one)

        def devon_cal(d):
            dv = self.copy("devon", os.path.join(d, "devon"))
            cal = os.path.join(dv, "calibration.json")
            c = json.loads(read_text(cal))
            c["width"] = 640
            write_text(cal, json.dumps(c))
            self.case(3, gd, "calibration width 640, every image 512 wide", ["odometry", dv, "--out",
                      os.path.join(d, "ws")], inputs=[dv], max_seconds=20)
        self.guarded(3, gd, "calibration width disagrees", devon_cal)

    # =========================================================================================
    # class 4: non-regular files where a file is expected

    def class4(self):
        ft = self.fifo_timeout
        sim_targets = [("dataset.json", "info"), ("frames.csv", "info"), ("groundtruth.tum", "info"),
                       ("imu.csv", "info"), ("wheels.csv", "odometry")]
        for kind, target in [("fifo", None), ("symlink", "/dev/zero"), ("symlink", "/dev/null"), ("dir", None)]:
            what = {"fifo": "a FIFO", "dir": "a directory"}.get(kind, f"a symlink to {target}")
            for fname, cmd in sim_targets:
                if kind != "fifo" and fname in ("imu.csv",):
                    continue
                if kind == "symlink" and target == "/dev/null" and fname in ("frames.csv", "wheels.csv"):
                    continue
                label = f"{fname} is {what}"
                group = f"{cmd}: {fname}"

                def build(d, fname=fname, cmd=cmd, kind=kind, target=target, label=label, group=group):
                    ds = self.copy("sim", os.path.join(d, "ds"))
                    replace_with(os.path.join(ds, fname), kind, target)
                    ws = os.path.join(d, "ws")
                    argv = ["info", ds] if cmd == "info" else ["odometry", ds, "--out", ws]
                    self.case(4, group, label, argv, inputs=[ds], mention=[fname],
                              timeout=ft if kind == "fifo" else None, mem_gb=4)
                self.guarded(4, group, label, build)

        # An image path: refusing, or flagging the frame as undecodable, are both acceptable.
        for kind, target in [("fifo", None), ("symlink", "/dev/zero"), ("symlink", "/dev/null"), ("dir", None)]:
            what = {"fifo": "a FIFO", "dir": "a directory"}.get(kind, f"a symlink to {target}")
            label = f"frame 3 left image is {what}"

            def build(d, kind=kind, target=target, label=label):
                ds = self.copy("sim", os.path.join(d, "ds"))
                _, rows = self.frames_of(ds)
                replace_with(os.path.join(ds, rows[2]["left"]), kind, target)
                ws = os.path.join(d, "ws")
                self.case(4, "odometry: images", label, ["odometry", ds, "--out", ws], inputs=[ds],
                          mention=[os.path.basename(rows[2]["left"])], timeout=ft if kind == "fifo" else None,
                          mem_gb=4, must_not_exist=[os.path.join(ws, "trajectory.tum")])
            self.guarded(4, "odometry: images", label, build)

        # Devon.
        for rel, kind, target in [("calibration.json", "fifo", None), ("calibration.json", "dir", None),
                                  ("calibration.json", "symlink", "/dev/zero"),
                                  ("matches/000003_000004.csv", "fifo", None),
                                  ("matches/000003_000004.csv", "dir", None),
                                  ("matches/000003_000004.csv", "symlink", "/dev/zero"),
                                  ("images/grey-rectified-left-000003.pgm", "fifo", None),
                                  ("images/grey-rectified-left-000003.pgm", "symlink", "/dev/zero")]:
            what = {"fifo": "a FIFO", "dir": "a directory"}.get(kind, f"a symlink to {target}")
            label = f"{rel} is {what}"

            def build(d, rel=rel, kind=kind, target=target):
                dv = self.copy("devon", os.path.join(d, "devon"))
                replace_with(os.path.join(dv, rel), kind, target)
                self.case(4, "odometry: Devon folder", label, ["odometry", dv, "--out", os.path.join(d, "ws")],
                          inputs=[dv], timeout=ft if kind == "fifo" else None, mem_gb=4,
                          mention=[os.path.basename(rel)])
            self.guarded(4, "odometry: Devon folder", label, build)

        # KITTI.
        for rel, kind, target in [("times.txt", "fifo", None), ("poses.txt", "fifo", None), ("calib.txt", "fifo", None),
                                  ("poses.txt", "symlink", "/dev/zero"), ("times.txt", "dir", None),
                                  ("poses.txt", "dir", None), ("image_l/000000.png", "fifo", None)]:
            what = {"fifo": "a FIFO", "dir": "a directory"}.get(kind, f"a symlink to {target}")
            label = f"{rel} is {what}"

            def build(d, rel=rel, kind=kind, target=target):
                k = self.copy("kitti", os.path.join(d, "kitti"))
                replace_with(os.path.join(k, rel), kind, target)
                self.case(4, "info: KITTI folder", label, ["info", k], inputs=[k],
                          timeout=ft if kind == "fifo" else None, mem_gb=4, mention=[os.path.basename(rel)])
            self.guarded(4, "info: KITTI folder", label, build)

        # Trajectories and PDS3 through info / eval.
        for kind, target in [("fifo", None), ("symlink", "/dev/zero"), ("symlink", "/dev/null")]:
            what = {"fifo": "a FIFO"}.get(kind, f"a symlink to {target}")
            for flag in ("--gt", "--est"):
                label = f"{flag} is {what}"

                def build(d, kind=kind, target=target, flag=flag):
                    t = self.fixture("traj")
                    bad = os.path.join(d, "bad.tum")
                    replace_with(bad, kind, target)
                    gt = bad if flag == "--gt" else os.path.join(t, "gt.tum")
                    est = bad if flag == "--est" else os.path.join(t, "est.tum")
                    self.case(4, "eval: trajectories", label, ["eval", "--gt", gt, "--est", est],
                              mention=["bad.tum"], timeout=ft if kind == "fifo" else None, mem_gb=4)
                self.guarded(4, "eval: trajectories", label, build)
            label = f"trajectory file is {what}"

            def build_info(d, kind=kind, target=target):
                bad = os.path.join(d, "bad.tum")
                replace_with(bad, kind, target)
                self.case(4, "info: trajectory", label, ["info", bad], mention=["bad.tum"],
                          timeout=ft if kind == "fifo" else None, mem_gb=4)
            self.guarded(4, "info: trajectory", label, build_info)
            label = f"PDS3 label file is {what}"

            def build_lbl(d, kind=kind, target=target):
                bad = os.path.join(d, "BAD.LBL")
                replace_with(bad, kind, target)
                self.case(4, "info: PDS3 label", label, ["info", bad], mention=["BAD.LBL"],
                          timeout=ft if kind == "fifo" else None, mem_gb=4)
            self.guarded(4, "info: PDS3 label", label, build_lbl)

        def gt_times_fifo(d):
            t = self.fixture("traj")
            fifo = os.path.join(d, "times.txt")
            os.mkfifo(fifo)
            poses = os.path.join(t, "poses.txt")
            self.case(4, "eval: trajectories", "--gt-times is a FIFO",
                      ["eval", "--gt", poses, "--gt-times", fifo, "--est", poses], mention=["times.txt"], timeout=ft)
        self.guarded(4, "eval: trajectories", "--gt-times is a FIFO", gt_times_fifo)

        for flag in ("--gt", "--est"):
            def build(d, flag=flag):
                t = self.fixture("traj")
                bad = os.path.join(d, "dir.tum")
                os.makedirs(bad)
                gt = bad if flag == "--gt" else os.path.join(t, "gt.tum")
                est = bad if flag == "--est" else os.path.join(t, "est.tum")
                self.case(4, "eval: trajectories", f"{flag} is a directory", ["eval", "--gt", gt, "--est", est],
                          mention=["dir.tum"])
            self.guarded(4, "eval: trajectories", f"{flag} is a directory", build)

        for kind, target in [("fifo", None), ("dir", None), ("symlink", "/dev/zero")]:
            what = {"fifo": "a FIFO", "dir": "a directory"}.get(kind, f"a symlink to {target}")
            label = f"data file named by ^IMAGE is {what}"

            def build(d, kind=kind, target=target):
                m = self.copy("msl", os.path.join(d, "msl"))
                lbl = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".LBL")][0]
                img = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".IMG")][0]
                replace_with(img, kind, target)
                self.case(4, "info: PDS3 label", label, ["info", lbl], inputs=[m], mention=[".IMG"],
                          timeout=ft if kind == "fifo" else None, mem_gb=4)
            self.guarded(4, "info: PDS3 label", label, build)

    # =========================================================================================
    # class 5: outputs that cannot be written

    def class5(self):
        tag = str(os.getpid())
        for label, out in [("--out under /proc/self", f"/proc/self/traverse-{tag}"),
                           ("--out under /sys", f"/sys/kernel/traverse-{tag}"),
                           ("--out under /proc/self, nested", f"/proc/self/traverse-{tag}/a/b")]:
            self.guarded(5, "simulate: --out", label, lambda d, out=out, label=label: self.case(
                5, "simulate: --out", label, ["simulate", "--scenario", "tiny", "--frames", "2", "--out", out,
                                               "--threads", "2"], mention=["--out"], max_seconds=15))
            self.guarded(5, "odometry: --out", label, lambda d, out=out, label=label: self.case(
                5, "odometry: --out", label, ["odometry", self.fixture("sim"), "--out", out],
                inputs=[self.fixture("sim")], mention=["--out"], max_seconds=15))
            self.guarded(5, "odometry: --out", label + " (Devon)", lambda d, out=out, label=label: self.case(
                5, "odometry: --out", label + " (Devon)", ["odometry", self.fixture("devon"), "--out", out],
                inputs=[self.fixture("devon")], mention=["--out"], max_seconds=15))
        self.guarded(5, "demo: --out", "--out under /proc/self", lambda d: self.case(
            5, "demo: --out", "--out under /proc/self",
            ["demo", "--out", f"/proc/self/traverse-{tag}", "--frames", "2", "--resolution", "320x240",
             "--threads", "2"], mention=["--out"], max_seconds=15))

        def existing_file(d):
            f = os.path.join(d, "afile")
            write_text(f, "keep me\n")
            self.case(5, "simulate: --out", "--out is an existing file",
                      ["simulate", "--scenario", "tiny", "--frames", "2", "--out", f, "--threads", "2"],
                      inputs=[f], mention=["afile"], max_seconds=15)
            self.case(5, "odometry: --out", "--out is an existing file", ["odometry", self.fixture("sim"), "--out", f],
                      inputs=[f, self.fixture("sim")], mention=["afile"], max_seconds=15)
            self.case(5, "demo: --out", "--out is an existing file",
                      ["demo", "--out", f, "--frames", "2", "--resolution", "320x240", "--threads", "2"], inputs=[f],
                      mention=["afile"], max_seconds=15)
        self.guarded(5, "any: --out", "--out is an existing file", existing_file)

        def below_file(d):
            f = os.path.join(d, "afile")
            write_text(f, "keep me\n")
            t = self.fixture("traj")
            self.case(5, "simulate: --out", "--out below an existing file",
                      ["simulate", "--scenario", "tiny", "--frames", "2", "--out", os.path.join(f, "sub"),
                       "--threads", "2"], inputs=[f], mention=["afile"], max_seconds=15)
            self.case(5, "odometry: --out", "--out below an existing file",
                      ["odometry", self.fixture("devon"), "--out", os.path.join(f, "sub")], inputs=[f],
                      mention=["afile"], max_seconds=15)
            self.case(5, "eval: --out", "--out below an existing file",
                      ["eval", "--gt", os.path.join(t, "gt.tum"), "--est", os.path.join(t, "est.tum"), "--out",
                       os.path.join(f, "r.json")], inputs=[f, t], mention=["afile"])
        self.guarded(5, "any: --out", "--out below an existing file", below_file)

        def odo_product_is_dir(d):
            # Refusing the folder, or replacing it whole by a complete product, are both acceptable.
            for product in ("odometry.json", "trajectory.tum"):
                ws = os.path.join(d, "ws-" + product)
                os.makedirs(os.path.join(ws, product))

                def complete(run, ws=ws):
                    if run.rc != 0:
                        return []
                    why = []
                    for name in ("trajectory.tum", "odometry.json"):
                        if not os.path.isfile(os.path.join(ws, name)):
                            why.append(f"exit 0 but WS/{name} is not a file")
                    return why
                self.case(5, "odometry: --out", f"WS/{product} is a directory (refuse, or replace WS whole)",
                          ["odometry", self.fixture("sim"), "--out", ws], expect="refuse|ok",
                          inputs=[self.fixture("sim")], post=complete)
        self.guarded(5, "odometry: --out", "product path is a directory", odo_product_is_dir)

        for label, out_fn, mention in [
                ("--out into a missing folder", lambda d: os.path.join(d, "missing", "sub", "r.json"), "r.json"),
                ("--out onto an existing directory", lambda d: os.makedirs(os.path.join(d, "adir")) or
                 os.path.join(d, "adir"), "adir"),
                ("--out under /proc/self", lambda d: f"/proc/self/traverse-{tag}.json", "traverse-"),
                ("--out under /sys", lambda d: f"/sys/traverse-{tag}.json", "traverse-")]:
            def build(d, out_fn=out_fn, label=label, mention=mention):
                t = self.fixture("traj")
                out = out_fn(d)
                before = tree_digest(d)
                self.case(5, "eval: --out", label, ["eval", "--gt", os.path.join(t, "gt.tum"), "--est",
                          os.path.join(t, "est.tum"), "--out", out], inputs=[t], mention=[mention],
                          post=lambda run: [] if not diff_digest(before, tree_digest(d)) else
                          ["created files: " + ", ".join(diff_digest(before, tree_digest(d))[:3])])
            self.guarded(5, "eval: --out", label, build)

    # =========================================================================================
    # class 6: an output that is also an input

    def class6(self):
        g = "eval: --out"

        def build_eval(d, which, spelling):
            t = self.copy("traj", os.path.join(d, "traj"))
            gt, est = os.path.join(t, "gt.tum"), os.path.join(t, "est.tum")
            target = gt if which == "gt" else est
            if spelling == "plain":
                out = target
            elif spelling == "dotdot":
                os.makedirs(os.path.join(t, "sub"))
                out = os.path.join(t, "sub", "..", os.path.basename(target))
            elif spelling == "symlink":
                out = os.path.join(d, "link.json")
                os.symlink(target, out)
            elif spelling == "hardlink":
                out = os.path.join(d, "hard.json")
                os.link(target, out)
            elif spelling == "relative":
                out = os.path.basename(target)
            argv = ["eval", "--gt", gt if spelling != "relative" else "gt.tum",
                    "--est", est if spelling != "relative" else "est.tum", "--out", out]
            expect = "refuse"  # docs/formats/products.md: also when reached through a link
            self.case(6, g, f"--out names --{which} ({spelling})", argv, expect=expect, inputs=[t], cwd=t,
                      mention=["--out|" + os.path.basename(target)])

        for which in ("gt", "est"):
            for spelling in ("plain", "dotdot", "symlink", "hardlink", "relative"):
                if which == "est" and spelling in ("dotdot", "relative"):
                    continue
                self.guarded(6, g, f"--out names --{which} ({spelling})",
                             lambda d, which=which, spelling=spelling: build_eval(d, which, spelling))

        def out_is_times(d):
            t = self.copy("traj", os.path.join(d, "traj"))
            poses, times = os.path.join(t, "poses.txt"), os.path.join(t, "times.txt")
            self.case(6, g, "--out names --gt-times", ["eval", "--gt", poses, "--gt-times", times, "--est", poses,
                      "--est-times", times, "--out", times], inputs=[t], mention=["--out"])
        self.guarded(6, g, "--out names --gt-times", out_is_times)

        def out_is_est_times(d):
            t = self.copy("traj", os.path.join(d, "traj"))
            poses = os.path.join(t, "poses.txt")
            shutil.copy(os.path.join(t, "times.txt"), os.path.join(t, "est_times.txt"))
            est_times = os.path.join(t, "est_times.txt")
            self.case(6, g, "--out names --est-times", ["eval", "--gt", poses, "--gt-times", os.path.join(t, "times.txt"),
                      "--est", poses, "--est-times", est_times, "--out", est_times], inputs=[t], mention=["--out"])
            self.case(6, g, "--out names --gt spelled with a doubled slash",
                      ["eval", "--gt", os.path.join(t, "gt.tum"), "--est", os.path.join(t, "est.tum"), "--out",
                       t + "//gt.tum"], inputs=[t], mention=["--out"])
        self.guarded(6, g, "--out names --est-times", out_is_est_times)

        go = "odometry: --out"
        for label, fixture, out_fn in [
                ("--out is the dataset folder", "sim", lambda ds: ds),
                ("--out is the dataset folder spelled DS/.", "sim", lambda ds: os.path.join(ds, ".")),
                ("--out is a symlink to the dataset folder", "sim",
                 lambda ds: (os.symlink(ds, ds + "-link"), ds + "-link")[1]),
                ("--out is the dataset's image folder", "sim", lambda ds: os.path.join(ds, "left")),
                ("--out is the Devon folder", "devon", lambda ds: ds),
                ("--out is the KITTI folder", "kitti", lambda ds: ds),
                ("--out is the KITTI image_l folder", "kitti", lambda ds: os.path.join(ds, "image_l"))]:
            def build(d, fixture=fixture, out_fn=out_fn, label=label):
                ds = self.copy(fixture, os.path.join(d, "ds"))
                if label.endswith("image folder") and not os.path.isdir(os.path.join(ds, "left")):
                    _, rows = self.frames_of(ds)
                    out = os.path.join(ds, os.path.dirname(rows[0]["left"]))
                else:
                    out = out_fn(ds)
                self.case(6, go, label, ["odometry", ds, "--out", out], inputs=[ds], mention=["--out"])
            self.guarded(6, go, label, build)

        def sim_onto_recorded(d):
            for fixture in ("kitti", "devon"):
                ds = self.copy(fixture, os.path.join(d, fixture))
                self.case(6, "simulate: --out", f"--out is a recorded {fixture} dataset (never replaced)",
                          ["simulate", "--scenario", "tiny", "--frames", "2", "--out", ds, "--threads", "2"],
                          inputs=[ds], mention=["--out|" + fixture], max_seconds=15)
            other = os.path.join(d, "notes")
            write_text(os.path.join(other, "thesis.txt"), "precious\n")
            self.case(6, "simulate: --out", "--out is a folder holding other files",
                      ["simulate", "--scenario", "tiny", "--frames", "2", "--out", other, "--threads", "2"],
                      inputs=[other], mention=["--out|notes"], max_seconds=15)
            self.case(6, "demo: --out", "--out is a folder holding other files",
                      ["demo", "--out", other, "--frames", "2", "--resolution", "320x240", "--threads", "2"],
                      inputs=[other], mention=["--out|notes"], max_seconds=15)
            self.case(6, "odometry: --out", "--out is a folder holding other files",
                      ["odometry", self.fixture("devon"), "--out", other], inputs=[other, self.fixture("devon")],
                      mention=["--out|notes"], max_seconds=15)
        self.guarded(6, "simulate: --out", "--out is a recorded dataset", sim_onto_recorded)

        def odo_out_holds_dataset(d):
            ds = self.copy("sim", os.path.join(d, "parent", "ds"))
            parent = os.path.dirname(ds)
            self.case(6, "odometry: --out", "--out is the folder holding the dataset", ["odometry", ds, "--out", parent],
                      inputs=[parent], mention=["--out|parent"])
            self.case(6, "odometry: --out", "--out . run inside the dataset folder", ["odometry", ".", "--out", "."],
                      inputs=[parent], cwd=ds, mention=["--out"])
            self.case(6, "odometry: --out", "--out .. run inside the dataset folder", ["odometry", ".", "--out", ".."],
                      inputs=[parent], cwd=ds, mention=["--out"])
        self.guarded(6, "odometry: --out", "--out holds the dataset", odo_out_holds_dataset)

        def sim_onto_input(d):
            # simulate --out naming a folder that holds the data of another run's workspace is allowed,
            # but naming a file that is an existing dataset's manifest is not.
            ds = self.copy("sim", os.path.join(d, "ds"))
            self.case(6, "simulate: --out", "--out is an existing dataset's dataset.json",
                      ["simulate", "--scenario", "tiny", "--frames", "2", "--out", os.path.join(ds, "dataset.json"),
                       "--threads", "2"], inputs=[ds], max_seconds=15)
        self.guarded(6, "simulate: --out", "--out is dataset.json", sim_onto_input)

    # =========================================================================================
    # class 7: interrupted and failed re-runs

    def class7(self):
        g = "simulate: re-run killed"

        # Files that legitimately differ between two runs with the same seed.
        volatile = ("./run.log", "./truth/simulation.json")

        def same_product(now, ref):
            keys = (set(now) | set(ref)) - set(volatile)
            # hidden leftovers (a killed writer's temporary files) do not make a product
            keys = {k for k in keys if not re.match(r"^\./(.*/)?\.", k) or k in ref}
            return all(now.get(k) == ref.get(k) for k in keys)

        def judge_dataset(d, D, old, cls_group, label, argv, note):
            """After an interrupted (re-)simulation into D: info and odometry must see a complete product of
            one run (the old one, or the re-run's, byte for byte as a completed re-run writes it), or refuse D
            as incomplete. Never a mix."""
            ref = tree_digest(self.fixture("sim_seed2"))
            info = self.run(["info", D, "--json", *self.quiet_flags("info")])
            ws = os.path.join(d, "ws-after")
            odo = self.run(["odometry", D, "--out", ws, *self.quiet_flags("odometry")], timeout=120)
            now = tree_digest(D)
            is_old = old is not None and same_product(now, old)
            is_new = same_product(now, ref)
            why = []
            for name, r in (("info", info), ("odometry", odo)):
                if r.timed_out or r.rc not in (0, 2):
                    why.append(f"{name}: {r.describe()}")
                elif r.rc == 2:
                    why += [f"{name}: {p}" for p in self.refusal_problems(r, name)]
                elif not (is_old or is_new):
                    changed = [k for k in diff_digest(old or {}, now) if k not in volatile]
                    why.append(f"{name} accepts a folder that is neither the old nor the new product "
                               f"(differs in {', '.join(changed[:4])})")
            if (is_old or is_new) and (info.rc != 0 or odo.rc != 0) and not why:
                pass  # refusing a complete product is allowed ("or refuse DIR as incomplete")
            if info.rc != odo.rc and not info.timed_out and not odo.timed_out:
                why.append(f"info and odometry disagree (exit {info.rc} vs {odo.rc})")
            state = "old product" if is_old else "new product" if is_new else \
                "absent" if not os.path.exists(D) else "empty" if not os.listdir(D) else "neither old nor new"
            res = Result(7, cls_group, f"{label}{note}; left: {state}",
                         "traverse " + " ".join(shlex.quote(a) for a in argv) +
                         "  (SIGKILL), then traverse info / odometry on it", "old or new product, or refusal",
                         info, not why, why, False)
            res.lines = [f"info: {l}" for l in info.lines[:1]] + [f"odometry: {l}" for l in odo.lines[:1]]
            self.record(res)

        def killed_sim(d, strategy, seed_old=True):
            D = os.path.join(d, "D")
            if seed_old:
                self.copy("sim", D)
                old = tree_digest(D)
            else:
                os.makedirs(D)
                old = None
            self.fixture("sim_seed2")
            argv = ["simulate", "--scenario", "tiny", "--seed", "2", "--out", D, "--threads", "2",
                    *self.quiet_flags("simulate")]
            # "publish": the moment D itself changes (the final renames);
            # "staging": 0.3 s after anything appears beside D or in it
            finished, secs, rc = self.spawn_and_kill(argv, d, D, strategy, 0.3)
            note = (f" (finished in {secs:.2f} s, exit {rc}, before the kill)" if finished else
                    f" (killed at {secs:.2f} s)")
            what = ("re-simulate --seed 2 into a complete product" if seed_old else
                    "first simulate into an empty folder")
            judge_dataset(d, D, old, g, f"{what}, kill at {strategy}", argv, note)

        if self.wanted(7):
            for strategy in ("staging", "publish", 1.0, 3.0):
                self.guarded(7, g, f"kill at {strategy}", lambda d, s=strategy: killed_sim(d, s))
            for strategy in ("staging", "publish"):
                self.guarded(7, g, f"first run killed at {strategy}",
                             lambda d, s=strategy: killed_sim(d, s, seed_old=False))

        go = "odometry: re-run into a workspace"
        kitti_full = os.path.join(self.data, "kitti_seq2_stereo")

        def old_workspace(d, dataset, extra=()):
            ws = os.path.join(d, "ws")
            r = self.run(["odometry", dataset, "--out", ws, "--quiet", "--log-level", "error", *extra], timeout=300)
            if r.rc != 0:
                raise FixtureError(f"odometry {dataset}: {r.describe()}: {' | '.join(r.lines[:2])}")
            return ws

        def judge_ws(ws, old, argv, label, note, run=None, new_frames=None, then=None):
            now = tree_digest(ws)
            why = []
            if then is not None:  # a later run into the same WS must work (leftovers do not block it)
                again = then()
                if again.rc != 0:
                    why.append(f"a later run into WS fails: {again.describe()}: {' | '.join(again.lines[:1])}")
            if new_frames is not None and now != old:
                # not the old workspace: then it must be the new run's complete product
                try:
                    with open(os.path.join(ws, "odometry.json")) as f:
                        frames = json.load(f)["settings"]["frames"]
                except (OSError, ValueError, KeyError, TypeError):
                    frames = None
                if frames != new_frames or not os.path.isfile(os.path.join(ws, "trajectory.tum")):
                    why.append("WS is neither the old workspace nor the new run's complete product (changed: " +
                               ", ".join(diff_digest(old, now)[:4]) + ")")
            runlog_changed = old.get("./run.log") != now.get("./run.log")
            stale = [k for k in ("./trajectory.tum", "./odometry.json", "./trajectory.kitti")
                     if k in old and now.get(k) == old[k]]
            marker = [k for k in now if re.search(r"incomplete|partial", k, re.I)]
            if runlog_changed and stale and not marker:
                why.append("previous " + ", ".join(s[2:] for s in stale) + " left beside the new run's run.log")
            if run is not None:
                why += self.refusal_problems(run, "odometry")
            res = Result(7, go, label + note, "traverse " + " ".join(shlex.quote(a) for a in argv),
                         "no stale product", run, not why, why, False)
            self.record(res)

        def killed_odometry(d, strategy):
            if not os.path.isdir(kitti_full):
                raise FixtureError(f"{kitti_full}: missing")
            ws = old_workspace(d, kitti_full, ["--max-frames", "8"])
            old = tree_digest(ws)
            argv = ["odometry", kitti_full, "--out", ws, "--quiet", "--log-level", "error"]
            # "first-change": 0.2 s after anything appears beside WS or changes inside it
            finished, secs, _ = self.spawn_and_kill(argv, d, ws, strategy, 0.2, exclude=())
            note = (f" (finished in {secs:.2f} s before the kill: not exercised)" if finished else
                    f" (killed at {secs:.2f} s)")
            judge_ws(ws, old, argv + ["(SIGKILL)"], f"KITTI re-run killed at {strategy}", note, new_frames=51,
                     then=lambda: self.run(["odometry", kitti_full, "--out", ws, "--max-frames", "4",
                                            *self.quiet_flags("odometry")]))

        if self.wanted(7):
            for strategy in ("first-change", 0.5, 1.5):
                self.guarded(7, go, f"killed at {strategy}", lambda d, s=strategy: killed_odometry(d, s))

        def failed_rerun(d):
            ds = self.copy("sim", os.path.join(d, "ds"))
            ws = old_workspace(d, ds)
            old = tree_digest(ws)
            bad = self.copy("sim", os.path.join(d, "bad"))
            _, rows = self.frames_of(bad)
            for row in rows:
                for side in ("left", "right"):
                    w, h = self.image_size(os.path.join(bad, row[side]))
                    write_bytes(os.path.join(bad, row[side]), png_bytes(w // 2, h // 2))
            argv = ["odometry", bad, "--out", ws, "--quiet", "--log-level", "error"]
            r = self.run(argv)
            judge_ws(ws, old, argv, "re-run refused (every image of another size)", "", run=r)
        self.guarded(7, go, "re-run refused", failed_rerun)

        def stale_kitti_poses(d):
            ds = self.fixture("sim")
            ws = old_workspace(d, ds, ["--kitti-poses"])
            argv = ["odometry", ds, "--out", ws, "--quiet", "--log-level", "error", "--features", "orb"]
            r = self.run(argv)
            why = [] if r.rc == 0 else [f"{r.describe()}: {' | '.join(r.lines[:1])}"]
            if os.path.exists(os.path.join(ws, "trajectory.kitti")):
                why.append("trajectory.kitti of the previous run left beside the new products")
            self.record(Result(7, go, "successful re-run without --kitti-poses after one with it",
                               "traverse " + " ".join(shlex.quote(a) for a in argv), "one run's products", r,
                               not why, why, False))
        self.guarded(7, go, "stale trajectory.kitti", stale_kitti_poses)

        gdm = "demo: re-run killed"

        def killed_demo(d, strategy):
            ws = os.path.join(d, "ws")
            demo_argv = ["demo", "--out", ws, "--frames", "3", "--resolution", "320x240", "--threads", "2",
                         *self.quiet_flags("demo")]
            r = self.run(demo_argv, timeout=180)
            if r.rc != 0:
                raise FixtureError(f"traverse demo: {r.describe()}: {' | '.join(r.lines[:2])}")
            old = tree_digest(ws)
            argv = demo_argv[:]
            argv[argv.index("3")] = "6"
            finished, secs, rc = self.spawn_and_kill(argv, d, ws, strategy, 0.3, exclude=())
            note = f" (finished, exit {rc})" if finished else f" (killed at {secs:.2f} s)"
            now = tree_digest(ws)
            why = []
            if now != old:
                try:
                    with open(os.path.join(ws, "demo.json")) as f:
                        frames = json.load(f)["simulation"]["frames"]
                except (OSError, ValueError, KeyError, TypeError):
                    frames = None
                if frames != 6 or not os.path.isfile(os.path.join(ws, "trajectory.tum")):
                    why.append("WS is neither the old demo workspace nor the new run's complete one (changed: " +
                               ", ".join(diff_digest(old, now)[:4]) + ")")
            self.record(Result(7, gdm, f"re-run demo --frames 6 into a demo workspace, kill at {strategy}{note}",
                               "traverse " + " ".join(shlex.quote(a) for a in argv) + "  (SIGKILL)",
                               "old or new complete workspace", None, not why, why, False))

        if self.wanted(7):
            for strategy in ("staging", 1.5):
                self.guarded(7, gdm, f"demo killed at {strategy}", lambda d, s=strategy: killed_demo(d, s))

        def sim_refused_rerun(d):
            D = self.copy("sim", os.path.join(d, "D"))
            self.case(7, "simulate: re-run refused", "re-simulate with --speed 0 into a complete product",
                      ["simulate", "--scenario", "flat-straight", "--speed", "0", "--out", D], inputs=[D],
                      mention=["--speed"])
            self.case(7, "simulate: re-run refused", "re-simulate with --resolution 0x0 into a complete product",
                      ["simulate", "--scenario", "tiny", "--frames", "2", "--seed", "2", "--out", D, "--resolution",
                       "0x0"], inputs=[D], mention=["--resolution"])
        self.guarded(7, "simulate: re-run refused", "refused re-run", sim_refused_rerun)

    # =========================================================================================
    # class 8: impossible option values

    def class8(self):
        gs = "simulate: options"
        sim_cases = [
            (["--scenario", "flat-straight", "--speed", "0"], "--speed"),
            (["--scenario", "flat-straight", "--speed", "-0.03"], "--speed"),
            (["--scenario", "flat-straight", "--speed", "nan"], "--speed"),
            (["--scenario", "flat-straight", "--speed", "inf"], "--speed"),
            (["--scenario", "flat-straight", "--fps", "0"], "--fps"),
            (["--scenario", "flat-straight", "--fps", "-15"], "--fps"),
            (["--scenario", "tiny", "--frames", "-1"], "--frames"),
            (["--scenario", "tiny", "--frames", "-2147483649"], "--frames"),
            (["--scenario", "tiny", "--threads", "-1"], "--threads"),
            (["--scenario", "tiny", "--resolution", "0x0"], "--resolution"),
            (["--scenario", "tiny", "--resolution", "320x-240"], "--resolution"),
            (["--scenario", "tiny", "--resolution", "99999999x99999999"], "--resolution"),
            (["--scenario", "tiny", "--illumination-change", "-0.2"], "--illumination-change"),
            (["--scenario", "flat-arc", "--arc-deg", "1000"], "--arc-deg"),
            (["--scenario", "flat-arc", "--arc-radius", "0"], "--arc-radius"),
            (["--scenario", "flat-arc", "--arc-radius", "-2.5"], "--arc-radius"),
            (["--scenario", "tiny", "--bake-cache-mb", "-1"], "--bake-cache-mb"),
            (["--scenario", "tiny", "--seed", "-1"], "--seed"),
            (["--scenario", "tiny", "--renderer", "fast"], "--renderer"),
            (["--scenario", "tiny", "--relief", "steep"], "--relief"),
        ]
        for opts, flag in sim_cases:
            label = " ".join(opts[2:]) + f" ({opts[1]})"

            def build(d, opts=opts, flag=flag):
                out = os.path.join(d, "out")
                # --frames 3 bounds the run should the value be accepted
                bound = [] if "--frames" in opts else ["--frames", "3"]
                bound += [] if "--threads" in opts else ["--threads", "2"]
                self.case(8, gs, label, ["simulate", *opts, *bound, "--out", out], mention=[flag],
                          max_seconds=15, must_not_exist=[os.path.join(out, "dataset.json"),
                                                          os.path.join(out, "left")])
            self.guarded(8, gs, label, build)

        go = "odometry: options"
        odo_cases = [
            ["--max-frames", "-1"], ["--pixel-sigma", "0"], ["--pixel-sigma", "-1"], ["--pixel-sigma", "nan"],
            ["--prior-radius", "-5"], ["--refine-window", "-1"], ["--bucket-size", "0"], ["--bucket-features", "0"],
            ["--stereo-window-radius", "-1"], ["--stereo-min-disparity", "50", "--stereo-max-disparity", "10"],
            ["--ransac-max-iterations", "0"], ["--ransac-confidence", "1.5"], ["--ransac-inlier-probability", "0"],
            ["--min-image-stddev", "-1"], ["--surf-octaves", "0"], ["--surf-initial-step", "0"],
            ["--features", "orb", "--orb-scale-factor", "1.0"], ["--features", "orb", "--orb-levels", "0"],
            ["--features", "sift", "--sift-octave-layers", "0"], ["--track-max-fb-error", "-1"],
            ["--match-ratio", "-0.5"], ["--stereo-ratio", "-1"], ["--min-disparity", "-1"],
            ["--max-row-difference", "-1"], ["--ml-max-iterations", "-1"], ["--ransac-min-iterations", "-5"],
        ]
        for opts in odo_cases:
            label = " ".join(opts)
            flag = "|".join(o for o in opts if o.startswith("--") and o != "--features")

            def build(d, opts=opts, flag=flag, label=label):
                ws = os.path.join(d, "ws")
                bound = [] if "--max-frames" in opts else ["--max-frames", "3"]
                self.case(8, go, label, ["odometry", self.fixture("sim"), "--out", ws, *bound, *opts],
                          mention=[flag.replace("--", "")], timeout=60, max_seconds=15,
                          must_not_exist=[os.path.join(ws, "trajectory.tum")])
            self.guarded(8, go, label, build)

        gm = "odometry: mono options"
        mono_cases = [["--patch-width", "0"], ["--patch-depth", "-1"], ["--patch-distance", "-3"],
                      ["--min-gradient", "-1"], ["--mono-levels", "0"], ["--mono-huber", "-1"],
                      ["--mono-search", "-1"], ["--mono-max-residual", "0"], ["--mono-plane-tilt", "-1"],
                      ["--min-points", "-1"], ["--max-points", "-1"], ["--ground-height", "nan"],
                      ["--mono-blur", "-1"], ["--mono-convergence", "-1"], ["--mono-iterations", "0"],
                      ["--mono-search-yaw", "-4"]]
        for opts in mono_cases:
            label = " ".join(opts)

            def build(d, opts=opts, label=label):
                ws = os.path.join(d, "ws")
                self.case(8, gm, label, ["odometry", self.fixture("mono"), "--method", "mono", "--out", ws, *opts],
                          mention=[opts[0].lstrip("-")], timeout=60, max_seconds=15,
                          must_not_exist=[os.path.join(ws, "trajectory.tum")])
            self.guarded(8, gm, label, build)

        ge = "eval: options"
        eval_cases = [["--segments", "0"], ["--segments", "-5"], ["--segments", "5,-1"], ["--segments", "5,5"],
                      ["--segments", "nan"], ["--segments", "inf"], ["--segments", ""], ["--segment-step", "0"],
                      ["--segment-step", "-1"], ["--rpe-delta", "0"], ["--rpe-delta", "-2"],
                      ["--max-time-diff", "-1"], ["--max-time-diff", "nan"], ["--max-time-diff", "inf"],
                      ["--align", "sim4"]]
        for opts in eval_cases:
            label = " ".join(shlex.quote(o) for o in opts)

            def build(d, opts=opts, label=label):
                t = self.fixture("traj")
                self.case(8, ge, label, ["eval", "--gt", os.path.join(t, "gt.tum"), "--est",
                          os.path.join(t, "est.tum"), *opts], mention=[opts[0]], inputs=[t])
            self.guarded(8, ge, label, build)

        gd = "demo: options"
        for opts, flag in [(["--frames", "-1"], "--frames"), (["--threads", "-1"], "--threads"),
                           (["--resolution", "0x0"], "--resolution"), (["--resolution", "320x0"], "--resolution"),
                           (["--scenario", "moon"], "--scenario")]:
            label = " ".join(opts)

            def build(d, opts=opts, flag=flag, label=label):
                ws = os.path.join(d, "ws")
                bound = [] if "--frames" in opts else ["--frames", "2"]
                bound += [] if "--resolution" in opts else ["--resolution", "320x240"]
                self.case(8, gd, label, ["demo", "--out", ws, *opts, *bound], mention=[flag], max_seconds=15,
                          must_not_exist=[os.path.join(ws, "dataset")])
            self.guarded(8, gd, label, build)

    # =========================================================================================
    # class 9: header fields that ask for absurd allocations

    def class9(self):
        g = "info: PDS3 image"
        if self.wanted(9) and not self.mem_gb:
            self.fail(9, g, "all", "-", "skipped: needs an address-space limit (--mem-limit-gb > 0)")
            return

        def label_text(name, lines, samples, bits, stype, pointer):
            return ("PDS_VERSION_ID = PDS3\r\nRECORD_TYPE = FIXED_LENGTH\r\nRECORD_BYTES = 2048\r\n"
                    "LABEL_RECORDS = 1\r\n" + f"^IMAGE = {pointer}\r\n" +
                    "OBJECT = IMAGE\r\n" + f"  LINES = {lines}\r\n  LINE_SAMPLES = {samples}\r\n"
                    f"  SAMPLE_TYPE = {stype}\r\n  SAMPLE_BITS = {bits}\r\n  BANDS = 1\r\n"
                    "END_OBJECT = IMAGE\r\nEND\r\n")

        specs = [("20 GB: 100000 x 100000 x 16 bit", 100000, 100000, 16, "MSB_INTEGER"),
                 ("40 GB: 200000 x 100000 x 16 bit", 200000, 100000, 16, "MSB_INTEGER"),
                 ("137 GB: 2147483647 x 8 x 64-bit reals", 2147483647, 8, 64, "PC_REAL"),
                 ("17 GB: 65536 x 65536 x 32-bit integers", 65536, 65536, 32, "LSB_INTEGER")]
        for label, lines, samples, bits, stype in specs:
            def detached(d, lines=lines, samples=samples, bits=bits, stype=stype):
                lbl = os.path.join(d, "BIG.LBL")
                img = os.path.join(d, "BIG.IMG")
                write_text(lbl, label_text("BIG", lines, samples, bits, stype, '("BIG.IMG", 1)'))
                with open(img, "wb") as f:
                    f.truncate(lines * samples * bits // 8)
                try:
                    self.case(9, g, "detached label, " + label, ["info", lbl], inputs=[lbl], mem_gb=4,
                              max_seconds=10, timeout=60)
                finally:
                    os.remove(img)
            self.guarded(9, g, "detached " + label, detached)

            def attached(d, lines=lines, samples=samples, bits=bits, stype=stype):
                img = os.path.join(d, "BIGA.IMG")
                text = label_text("BIGA", lines, samples, bits, stype, "2").encode()
                with open(img, "wb") as f:
                    f.write(text + b" " * (2048 - len(text)))
                    f.truncate(2048 + lines * samples * bits // 8)
                try:
                    self.case(9, g, "attached label, " + label, ["info", img], mem_gb=4, max_seconds=10, timeout=60)
                finally:
                    os.remove(img)
            self.guarded(9, g, "attached " + label, attached)

        def msl_label(d):
            m = self.copy("msl", os.path.join(d, "msl"))
            lbl = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".LBL")][0]
            img = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".IMG")][0]
            text = read_text(lbl)
            text = re.sub(r"(OBJECT\s*=\s*IMAGE\s*\r?\n(?:.*\r?\n)*?\s*LINES\s*=\s*)1024", r"\g<1>100000", text, count=1)
            text = re.sub(r"(OBJECT\s*=\s*IMAGE\s*\r?\n(?:.*\r?\n)*?\s*LINE_SAMPLES\s*=\s*)1024", r"\g<1>100000",
                          text, count=1)
            write_text(lbl, text)
            with open(img, "r+b") as f:
                f.truncate(22 * 2048 + 100000 * 100000 * 2)
            try:
                self.case(9, g, "real MSL label with LINES = LINE_SAMPLES = 100000 (20 GB)", ["info", lbl],
                          inputs=[lbl], mem_gb=4, max_seconds=10, timeout=60)
            finally:
                os.remove(img)
        self.guarded(9, g, "real MSL label 20 GB", msl_label)

        def pointer_overflow(d):
            lbl = os.path.join(d, "PTR.LBL")
            write_text(lbl, label_text("PTR", 10, 10, 8, "UNSIGNED_INTEGER", '("PTR.IMG", 9223372036854775807)'))
            write_bytes(os.path.join(d, "PTR.IMG"), bytes(100))
            self.case(9, g, "^IMAGE record number whose byte offset overflows 64 bits", ["info", lbl], inputs=[lbl],
                      mem_gb=4, max_seconds=10)
        self.guarded(9, g, "pointer overflow", pointer_overflow)

        gi = "odometry: dataset.json camera size"

        def huge_camera(d):
            ds = self.copy("sim", os.path.join(d, "ds"))
            man = self.manifest(ds)
            for cam in man["cameras"]:
                cam["width"], cam["height"] = 100000, 100000
                cam["distortion"] = [0.01, 0, 0, 0, 0]
                cam["rectified"] = False
            write_text(os.path.join(ds, "dataset.json"), json.dumps(man, indent=2))
            ws = os.path.join(d, "ws")
            self.case(9, gi, "cameras 100000 x 100000, distorted (images 320x240)", ["odometry", ds, "--out", ws],
                      inputs=[ds], mem_gb=4, max_seconds=15, must_not_exist=[os.path.join(ws, "trajectory.tum")])
        self.guarded(9, gi, "huge camera", huge_camera)

        def huge_camera_mono(d):
            ds = self.copy("mono", os.path.join(d, "ds"))
            man = self.manifest(ds)
            for cam in man["cameras"]:
                cam["width"], cam["height"] = 100000, 100000
                cam["distortion"] = [0.01, 0, 0, 0, 0]
            write_text(os.path.join(ds, "dataset.json"), json.dumps(man, indent=2))
            ws = os.path.join(d, "ws")
            self.case(9, gi, "mono camera 100000 x 100000, distorted (images 640x480)",
                      ["odometry", ds, "--method", "mono", "--out", ws], inputs=[ds], mem_gb=4, max_seconds=15,
                      must_not_exist=[os.path.join(ws, "trajectory.tum")])
        self.guarded(9, gi, "huge camera mono", huge_camera_mono)

        gp = "images: PNG header"
        for w, h in [(50000, 50000), (30000, 30000)]:
            label = f"KITTI first image header claims {w} x {h}"

            def kitti(d, w=w, h=h, label=label):
                k = self.copy("kitti", os.path.join(d, "kitti"))
                write_bytes(os.path.join(k, "image_l", "000000.png"), png_huge_header(w, h))
                # info decodes no pixels (accepting is fine if quick); odometry must refuse or flag
                self.case(9, "info: KITTI folder", label, ["info", k], expect="refuse|ok", inputs=[k], mem_gb=4,
                          max_seconds=10)
                ws = os.path.join(d, "ws")
                self.case(9, "odometry: KITTI folder", label, ["odometry", k, "--out", ws], expect="refuse|flagged",
                          inputs=[k], flagged=(ws, [0]), mem_gb=4, max_seconds=20)
            self.guarded(9, "info: KITTI folder", label, kitti)

            label2 = f"frame 3 left PNG header claims {w} x {h} (refuse or flag)"

            def native(d, w=w, h=h, label2=label2):
                ds = self.copy("sim", os.path.join(d, "ds"))
                _, rows = self.frames_of(ds)
                write_bytes(os.path.join(ds, rows[2]["left"]), png_huge_header(w, h))
                ws = os.path.join(d, "ws")
                self.case(9, "odometry: images", label2, ["odometry", ds, "--out", ws], expect="refuse|flagged",
                          inputs=[ds], flagged=(ws, [int(rows[2]["index"])]), mem_gb=4, max_seconds=20)
            self.guarded(9, "odometry: images", label2, native)

        def devon_pgm(d):
            dv = self.copy("devon", os.path.join(d, "devon"))
            write_bytes(os.path.join(dv, "images", "grey-rectified-left-000002.pgm"), b"P5\n999999999 999999999\n255\n")
            self.case(9, "odometry: Devon images", "PGM header claims 999999999 x 999999999",
                      ["odometry", dv, "--out", os.path.join(d, "ws")], inputs=[dv], mem_gb=4, max_seconds=10)
        self.guarded(9, "odometry: Devon images", "huge PGM header", devon_pgm)

    # =========================================================================================
    # class 10: the one-line promise on runs that fail or degrade mid-way

    def class10(self):
        def corrupt(data, how):
            if how == "truncated":
                return data[:len(data) // 2]
            if how == "corrupt IDAT":
                b = bytearray(data)
                for i in range(len(b) // 2, min(len(b) // 2 + 64, len(b) - 16)):
                    b[i] ^= 0x5A
                return bytes(b)
            if how == "empty":
                return b""
            if how == "garbage":
                return bytes(random.Random(4).getrandbits(8) for _ in range(2000))
            if how == "header only":
                return data[:33]
            if how == "IHDR CRC":
                b = bytearray(data)
                b[29] ^= 0xFF
                return bytes(b)
            raise ValueError(how)

        g = "odometry: corrupt images"
        for how in ("truncated", "corrupt IDAT", "empty", "garbage", "header only", "IHDR CRC"):
            label = f"stereo: frame 3 left PNG {how}"

            def build(d, how=how, label=label):
                ds = self.copy("sim", os.path.join(d, "ds"))
                _, rows = self.frames_of(ds)
                p = os.path.join(ds, rows[2]["left"])
                write_bytes(p, corrupt(open(p, "rb").read(), how))
                ws = os.path.join(d, "ws")
                self.case(10, g, label, ["odometry", ds, "--out", ws], expect="refuse|flagged", inputs=[ds],
                          flagged=(ws, [int(rows[2]["index"])]))
            self.guarded(10, g, label, build)

        for how in ("truncated", "corrupt IDAT"):
            label = f"mono: frame 3 PNG {how}"

            def build(d, how=how, label=label):
                ds = self.copy("mono", os.path.join(d, "ds"))
                _, rows = self.frames_of(ds)
                p = os.path.join(ds, rows[2]["left"])
                write_bytes(p, corrupt(open(p, "rb").read(), how))
                ws = os.path.join(d, "ws")
                self.case(10, g, label, ["odometry", ds, "--method", "mono", "--out", ws], expect="refuse|flagged",
                          inputs=[ds], flagged=(ws, [int(rows[2]["index"])]))
            self.guarded(10, g, label, build)

        def first_frame(d):
            ds = self.copy("sim", os.path.join(d, "ds"))
            _, rows = self.frames_of(ds)
            p = os.path.join(ds, rows[0]["left"])
            write_bytes(p, corrupt(open(p, "rb").read(), "truncated"))
            ws = os.path.join(d, "ws")
            self.case(10, g, "stereo: first frame's left PNG truncated (must be refused or flagged itself)",
                      ["odometry", ds, "--out", ws], expect="refuse|flagged", inputs=[ds],
                      flagged=(ws, [int(rows[0]["index"])]))
        self.guarded(10, g, "first frame truncated", first_frame)

        def kitti_mid(d):
            k = self.copy("kitti", os.path.join(d, "kitti"))
            p = os.path.join(k, "image_r", "000003.png")
            write_bytes(p, corrupt(open(p, "rb").read(), "truncated"))
            ws = os.path.join(d, "ws")
            self.case(10, g, "KITTI stereo: right 000003.png truncated", ["odometry", k, "--out", ws],
                      expect="refuse|flagged", inputs=[k], flagged=(ws, [3]))
        self.guarded(10, g, "KITTI mid truncated", kitti_mid)

        for cmd in ("info", "odometry"):
            for how in ("truncated", "IHDR CRC"):
                label = f"KITTI first image 000000.png {how}"

                def build(d, cmd=cmd, how=how, label=label):
                    k = self.copy("kitti", os.path.join(d, "kitti"))
                    p = os.path.join(k, "image_l", "000000.png")
                    write_bytes(p, corrupt(open(p, "rb").read(), how))
                    argv = ["info", k] if cmd == "info" else ["odometry", k, "--out", os.path.join(d, "ws")]
                    if cmd == "info":
                        # info reads the first image's header for the camera size and decodes no pixels:
                        # accepting is fine, as long as no libpng line escapes
                        self.case(10, "info: KITTI folder", label, argv, expect="refuse|ok", inputs=[k],
                                  mention=["000000.png"])
                    else:
                        # the undecodable first frame must be refused or flagged, not silently skipped
                        ws = os.path.join(d, "ws")
                        self.case(10, "odometry: KITTI folder", label, ["odometry", k, "--out", ws],
                                  expect="refuse|flagged", inputs=[k], flagged=(ws, [0]))
                self.guarded(10, f"{cmd}: KITTI folder", label, build)

        def ground_target(d):
            ds = self.fixture("mono")
            _, rows = self.frames_of(ds)
            tgt = os.path.join(d, "target.png")
            write_bytes(tgt, corrupt(open(os.path.join(ds, rows[0]["left"]), "rb").read(), "truncated"))
            self.case(10, "odometry: mono options", "--ground-target is a truncated PNG",
                      ["odometry", ds, "--method", "mono", "--ground-target", tgt, "--out", os.path.join(d, "ws")],
                      inputs=[ds], mention=["target.png"])
        self.guarded(10, "odometry: mono options", "--ground-target truncated", ground_target)

        def pds3_truncated(d):
            m = self.copy("msl", os.path.join(d, "msl"))
            img = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".IMG")][0]
            with open(img, "r+b") as f:
                f.truncate(os.path.getsize(img) - 1000)
            self.case(10, "info: PDS3 image", "attached-label IMG truncated by 1000 bytes", ["info", img],
                      inputs=[m], mention=[".IMG"])
        self.guarded(10, "info: PDS3 image", "IMG truncated", pds3_truncated)

        def missing_image(d):
            ds = self.copy("sim", os.path.join(d, "ds"))
            _, rows = self.frames_of(ds)
            os.remove(os.path.join(ds, rows[3]["right"]))
            ws = os.path.join(d, "ws")
            self.case(10, g, "stereo: frame 4 right image missing (documented: refused)", ["odometry", ds, "--out", ws],
                      inputs=[ds], mention=[os.path.basename(rows[3]["right"])],
                      must_not_exist=[os.path.join(ws, "trajectory.tum")])
        self.guarded(10, g, "missing image", missing_image)

        # --quiet on runs that succeed: nothing at all on stderr (no progress, no log lines).
        gq = "any: --quiet on success"

        def quiet_success(d):
            t = self.fixture("traj")
            self.case(10, gq, "simulate tiny --frames 2", ["simulate", "--scenario", "tiny", "--frames", "2", "--out",
                      os.path.join(d, "sim"), "--threads", "2"], expect="ok")
            self.case(10, gq, "odometry on the simulated dataset", ["odometry", self.fixture("sim"), "--out",
                      os.path.join(d, "ws1")], expect="ok", inputs=[self.fixture("sim")])
            self.case(10, gq, "odometry on Devon matches", ["odometry", self.fixture("devon"), "--out",
                      os.path.join(d, "ws2")], expect="ok", inputs=[self.fixture("devon")])
            k = self.copy("kitti", os.path.join(d, "kitti"))
            os.remove(os.path.join(k, "times.txt"))
            self.case(10, gq, "odometry on KITTI without times.txt (a warning case)",
                      ["odometry", k, "--out", os.path.join(d, "ws3"), "--max-frames", "3"], expect="ok", inputs=[k])
            self.case(10, gq, "eval", ["eval", "--gt", os.path.join(t, "gt.tum"), "--est", os.path.join(t, "est.tum"),
                      "--segments", "1,2"], expect="ok", inputs=[t])
            m = self.fixture("msl")
            lbl = [os.path.join(m, n) for n in sorted(os.listdir(m)) if n.endswith(".LBL")][0]
            self.case(10, gq, "info on the MSL PDS3 label", ["info", lbl], expect="ok", inputs=[m])
            self.case(10, gq, "demo --frames 2 --resolution 320x240",
                      ["demo", "--out", os.path.join(d, "demo"), "--frames", "2", "--resolution", "320x240",
                       "--threads", "2"], expect="ok", timeout=120)
        self.guarded(10, gq, "quiet success", quiet_success)

        def default_level(d):
            # The same truncated PNG with only --quiet (the default log level).
            ds = self.copy("sim", os.path.join(d, "ds"))
            _, rows = self.frames_of(ds)
            p = os.path.join(ds, rows[2]["left"])
            write_bytes(p, corrupt(open(p, "rb").read(), "truncated"))
            ws = os.path.join(d, "ws")
            r = self.run(["odometry", ds, "--out", ws, "--quiet"])
            stray = [l for l in r.lines if not SPDLOG_LINE.match(l) and not l.startswith("traverse odometry: error: ")]
            why = [] if r.rc in (0, 2) and not r.timed_out else [r.describe()]
            if stray:
                why.append(f"{len(stray)} stderr line(s) not from traverse's logger")
            res = Result(10, g, "stereo: frame 3 truncated, --quiet only: no foreign stderr lines",
                         f"traverse odometry {ds} --out {ws} --quiet", "no foreign lines", r, not why, why, False)
            res.lines = stray or r.lines
            self.record(res)
        self.guarded(10, g, "default level", default_level)

    # =========================================================================================
    # class 11: manifest paths leaving the dataset folder

    def class11(self):
        def setup(d):
            ds = self.copy("sim", os.path.join(d, "ds"))
            outside = os.path.join(d, "outside")
            os.makedirs(outside)
            for name in ("frames.csv", "groundtruth.tum", "imu.csv", "wheels.csv"):
                shutil.copy(os.path.join(ds, name), outside)
            if os.path.exists(os.path.join(ds, "gpr", "traces.csv")):
                shutil.copy(os.path.join(ds, "gpr", "traces.csv"), outside)
            return ds, outside

        def manifest_case(label, mutate, cmds=("info",)):
            for cmd in cmds:
                group = f"{cmd}: dataset.json paths"

                def build(d, cmd=cmd, group=group):
                    ds, outside = setup(d)
                    man = self.manifest(ds)
                    mutate(man, ds, outside)
                    write_text(os.path.join(ds, "dataset.json"), json.dumps(man, indent=2))
                    ws = os.path.join(d, "ws")
                    argv = ["info", ds] if cmd == "info" else ["odometry", ds, "--out", ws]
                    self.case(11, group, label, argv, inputs=[ds, outside], mention=["dataset.json"],
                              must_not_exist=[os.path.join(ws, "trajectory.tum")])
                self.guarded(11, group, label, build)

        def setp(keys, value_fn):
            def mutate(man, ds, outside):
                target = man
                for k in keys[:-1]:
                    target = target[k]
                target[keys[-1]] = value_fn(ds, outside)
            return mutate

        manifest_case("frames = absolute path", setp(["frames"], lambda ds, o: os.path.join(o, "frames.csv")),
                      ("info", "odometry"))
        manifest_case("frames = ../outside/frames.csv", setp(["frames"], lambda ds, o: "../outside/frames.csv"),
                      ("info", "odometry"))
        manifest_case("frames = left/../../outside/frames.csv",
                      setp(["frames"], lambda ds, o: "left/../../outside/frames.csv"))
        manifest_case("frames = /dev/stdin", setp(["frames"], lambda ds, o: "/dev/stdin"))
        manifest_case("groundtruth = absolute path",
                      setp(["groundtruth"], lambda ds, o: os.path.join(o, "groundtruth.tum")), ("info", "odometry"))
        manifest_case("groundtruth = ../outside/groundtruth.tum",
                      setp(["groundtruth"], lambda ds, o: "../outside/groundtruth.tum"))
        manifest_case("imu.file = absolute path", setp(["imu", "file"], lambda ds, o: os.path.join(o, "imu.csv")))
        manifest_case("imu.file = ../outside/imu.csv", setp(["imu", "file"], lambda ds, o: "../outside/imu.csv"))
        manifest_case("wheels.file = ../outside/wheels.csv",
                      setp(["wheels", "file"], lambda ds, o: "../outside/wheels.csv"), ("info", "odometry"))
        manifest_case("gpr.traces = absolute path",
                      setp(["gpr", "traces"], lambda ds, o: os.path.join(o, "traces.csv")))
        manifest_case("orbital[0] = ../outside/ori.tif", setp(["orbital"], lambda ds, o: ["../outside/ori.tif"]))
        manifest_case("orbital[0] = /etc/passwd", setp(["orbital"], lambda ds, o: ["/etc/passwd"]))

        def frames_case(label, side, value_fn):
            def build(d):
                ds, outside = setup(d)
                path = os.path.join(ds, "frames.csv")
                header, rows = read_csv_rows(path)
                src = os.path.join(ds, rows[1][side])
                shutil.copy(src, os.path.join(outside, "img.png"))
                rows[1][side] = value_fn(ds, outside)
                write_csv_rows(path, header, rows)
                ws = os.path.join(d, "ws")
                for cmd in ("info", "odometry"):
                    argv = ["info", ds] if cmd == "info" else ["odometry", ds, "--out", ws]
                    self.case(11, f"{cmd}: frames.csv paths", label, argv, inputs=[ds, outside],
                              mention=["frames.csv"], must_not_exist=[os.path.join(ws, "trajectory.tum")])
            self.guarded(11, "frames.csv paths", label, build)

        frames_case("frame 2 left = absolute path", "left", lambda ds, o: os.path.join(o, "img.png"))
        frames_case("frame 2 right = ../outside/img.png", "right", lambda ds, o: "../outside/img.png")
        frames_case("frame 2 left = left/../../outside/img.png", "left", lambda ds, o: "left/../../outside/img.png")

        def pds3_abs(d):
            m = self.copy("msl", os.path.join(d, "msl"))
            lbl = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".LBL")][0]
            img = [os.path.join(m, n) for n in os.listdir(m) if n.endswith(".IMG")][0]
            text = read_text(lbl)
            text = re.sub(r'(\^IMAGE\s*=\s*\(\s*")[^"]*"', lambda mm: mm.group(1) + img + '"', text, count=1)
            write_text(lbl, text)
            self.case(11, "info: PDS3 label", "^IMAGE names an absolute path (documented: refused)", ["info", lbl],
                      inputs=[m], mention=["IMAGE"])
        self.guarded(11, "info: PDS3 label", "^IMAGE absolute", pds3_abs)

    # =========================================================================================

    def run_all(self):
        for cls in sorted(CLASS_NAMES):
            if self.wanted(cls):
                self.log(f"class {cls}: {CLASS_NAMES[cls]}")
                getattr(self, f"class{cls}")()

    def report(self):
        rows = {}
        for r in self.results:
            key = (r.group, r.cls)
            total, passed = rows.get(key, (0, 0))
            rows[key] = (total + 1, passed + (1 if r.passed else 0))
        out = ["", "| command/reader | class | cases | passed |", "|---|---|---|---|"]
        for (group, cls), (total, passed) in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][0])):
            out.append(f"| {group} | {cls} {CLASS_NAMES[cls]} | {total} | {passed} |")
        total = len(self.results)
        passed = sum(r.passed for r in self.results)
        out.append(f"| **all** | | **{total}** | **{passed}** |")
        per_class = {}
        for r in self.results:
            t, p = per_class.get(r.cls, (0, 0))
            per_class[r.cls] = (t + 1, p + r.passed)
        out.append("")
        out.append("Per class: " + ", ".join(f"{c}: {p}/{t}" for c, (t, p) in sorted(per_class.items())))
        failing = [r for r in self.results if not r.passed]
        if failing:
            out.append("")
            out.append(f"## Failing cases ({len(failing)})")
            for r in sorted(failing, key=lambda r: r.cls):
                out.append("")
                out.append(f"- [{r.cls}] **{r.group}** — {r.name}")
                out.append(f"  - `{r.cmdline}`")
                out.append(f"  - expected {r.expected}; got exit {r.rc}, {len(r.lines)} stderr line(s)"
                           f"{', internal error' if r.internal else ''}"
                           f"{', INPUT MODIFIED' if r.inputs_modified else ''}, {r.elapsed:.1f} s: {'; '.join(r.why)}")
                for line in r.lines[:2]:
                    out.append(f"  - stderr: `{line[:300]}`")
        out.append("")
        out.append(f"{passed} of {total} cases pass ({time.monotonic() - self.t_start:.0f} s); scratch: "
                   f"{self.root if self.keep else '(removed)'}")
        print("\n".join(out))
        return 0 if passed == total else 1

    def cleanup(self):
        if not self.keep:
            shutil.rmtree(self.root, ignore_errors=True)


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.dirname(here)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--binary", default=os.path.join(repo, "build", "release", "traverse"))
    ap.add_argument("--data", default=os.environ.get("TRAVERSE_DATA_DIR") or os.path.join(repo, "..", "shared", "data"),
                    help="real-data folder (default $TRAVERSE_DATA_DIR or ../shared/data beside the repository)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch folder")
    ap.add_argument("--only", default="", help="comma-separated class numbers (1-11)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per case before it counts as a hang")
    ap.add_argument("--fifo-timeout", type=float, default=5.0, help="seconds for a FIFO case (refusal is instant)")
    ap.add_argument("--mem-limit-gb", type=float, default=8.0,
                    help="address-space limit of every run (0: none; class 9 then is skipped). ASan builds need 0")
    ap.add_argument("--verbose", action="store_true", help="log every case, not only failures")
    ap.add_argument("--json", metavar="FILE", help="also write every case's result to FILE as JSON")
    args = ap.parse_args()
    try:
        args.only = {int(x) for x in args.only.split(",") if x.strip()}
    except ValueError:
        ap.error("--only: expected class numbers such as 3 or 3,7")
    if args.only - set(CLASS_NAMES):
        ap.error(f"--only: classes are 1-{max(CLASS_NAMES)}")
    h = Harness(args)
    try:
        h.run_all()
        status = h.report()
        if args.json:
            with open(args.json, "w") as f:
                json.dump([{"class": r.cls, "group": r.group, "name": r.name, "command": r.cmdline,
                            "expected": r.expected, "exit": r.rc, "stderr_lines": len(r.lines),
                            "stderr": r.lines[:3], "internal_error": r.internal,
                            "inputs_modified": r.inputs_modified, "seconds": round(r.elapsed, 2),
                            "passed": r.passed, "why": r.why} for r in h.results], f, indent=1)
    except KeyboardInterrupt:
        h.report()
        status = 1
    finally:
        h.cleanup()
    return status


if __name__ == "__main__":
    sys.exit(main())
