#!/usr/bin/env python3
"""Hostile runs of the release tools: inputs truncated or rewritten in place while
they are read, SIGINT/SIGTERM at random moments of every tool, SIGKILL then a rerun.

Usage: python3 scripts/hostile.py [--trials N] [--seed S] [--bin target/release]

Every run must end by itself with status 0 or 1 (never a death by signal, never
101, the status of a Rust panic), say nothing of a panic, and leave no file but
its finished outputs once the next run of a tool has cleaned the folder (a
killed or truncated run cannot clean up after itself: the next run removes its
litter, see README "Killed runs"). Prints one line per category: trials, how they
ended, and the failures. Exits 1 if any trial failed.
"""

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time


def run_tool(cmd, env=None, timeout=600):
    return subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, timeout=timeout)


def ended_cleanly(code, stderr):
    """Status 0 or 1 (an error), no signal death, no panic text."""
    text = stderr.decode(errors="replace")
    return code in (0, 1) and "panicked" not in text and "RUST_BACKTRACE" not in text


def litter(folder):
    return sorted(n for n in os.listdir(folder) if ".tmp-" in n or ".probe-" in n or n.startswith("hairblend-"))


def handlers_up(pid, limit=5.0):
    """Waits (at most `limit` seconds) until process `pid` catches SIGINT and SIGTERM,
    as its /proc status says (`SigCgt`), or has ended."""
    want = (1 << (signal.SIGINT - 1)) | (1 << (signal.SIGTERM - 1))
    end = time.monotonic() + limit
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/status") as f:
                caught = next(int(l.split()[1], 16) for l in f if l.startswith("SigCgt:"))
        except (OSError, StopIteration):
            return
        if caught & want == want:
            return
        time.sleep(0.0005)


class Bench:
    def __init__(self, bins, work, rng):
        self.bin = lambda name: os.path.join(bins, name)
        self.work = work
        self.rng = rng
        self.failures = {}
        self.tally = {}

    def record(self, category, ok, how, detail=""):
        t = self.tally.setdefault(category, {})
        t[how] = t.get(how, 0) + 1
        if not ok:
            self.failures.setdefault(category, []).append(detail or how)

    def timed(self, cmd):
        """Seconds one undisturbed run takes."""
        t = time.monotonic()
        p = run_tool(cmd)
        if p.returncode != 0:
            sys.exit(f"baseline run failed: {cmd}: {p.stderr.decode()}")
        return time.monotonic() - t

    def disturbed(self, category, cmd, disturb, folder, clean_cmd, seconds):
        """Runs `cmd`, calls `disturb(proc)` after a random share of `seconds`,
        then checks how it ended and that `clean_cmd` (the next run) leaves no litter."""
        if self.only not in category:
            return
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        # The moments are the tool's own: from when it has its SIGINT and SIGTERM
        # handlers (the first line of every tool's main). Before that the process is
        # still being exec'd and loaded, and a signal there kills any program.
        handlers_up(proc.pid)
        time.sleep(self.rng.uniform(0.0, seconds))
        disturb(proc)
        try:
            _, err = proc.communicate(timeout=600)
        except subprocess.TimeoutExpired:
            proc.kill()
            self.record(category, False, "hung", "did not end within 600 s")
            return
        code = proc.returncode
        how = "finished" if code == 0 else ("error" if code == 1 else f"status {code}")
        ok = ended_cleanly(code, err) or (code == -signal.SIGKILL and disturb.__name__ == "sigkill")
        detail = f"{how}: {err.decode(errors='replace')[-300:]}"
        if clean_cmd is not None:
            run_tool(clean_cmd)
        left = litter(folder)
        if left:
            ok = False
            detail += f"; left {left}"
        self.record(category, ok, how, detail)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1991)
    ap.add_argument("--bin", default="target/release")
    ap.add_argument("--only", default="", help="run only the categories whose name holds this")
    ap.add_argument("--corruptions", type=int, default=2000, help="single-byte corruptions to render")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    work = tempfile.mkdtemp(prefix="hostile-")
    env = dict(os.environ, HAIRBLEND_CACHE_DIR=os.path.join(work, "cache"))
    os.environ.update(env)
    b = Bench(args.bin, work, rng)
    b.only = args.only
    hairgen, hairconv, hairblend = b.bin("hairgen"), b.bin("hairconv"), b.bin("hairblend")

    pristine = os.path.join(work, "pristine.hsf")
    run_tool([hairgen, "--preset", "paper", "-o", pristine])
    pristine_hair = os.path.join(work, "pristine.hair")
    run_tool([hairconv, "export", pristine, "-o", pristine_hair])
    out = os.path.join(work, "out")
    os.makedirs(out)
    hsf = os.path.join(work, "hair.hsf")
    hair = os.path.join(work, "hair.hair")

    def render_cmd(name="r.exr"):
        return [hairblend, "render", hsf, "-o", os.path.join(out, name), "--width", "400", "--height", "400"]

    def convert_cmd():
        return [hairconv, "convert", hair, "-o", os.path.join(out, "c.hsf")]

    clean_render = [hairblend, "render", pristine, "-o", os.path.join(out, "clean.exr"), "--width", "8", "--height", "8"]

    shutil.copy(pristine, hsf)
    shutil.copy(pristine_hair, hair)
    t_render = b.timed(render_cmd())
    t_convert = b.timed(convert_cmd())
    t_export = b.timed([hairconv, "export", pristine, "-o", os.path.join(out, "e.hair")])
    t_gen = b.timed([hairgen, "--preset", "paper", "-o", os.path.join(out, "g.hsf")])
    for f in os.listdir(out):
        os.remove(os.path.join(out, f))
    print(f"undisturbed: render {t_render:.2f} s, convert {t_convert:.2f} s, export {t_export:.2f} s, hairgen {t_gen:.2f} s")

    def truncate(path):
        def truncate_now(proc):
            size = os.path.getsize(path)
            os.truncate(path, rng.randrange(0, size))
        return truncate_now

    def rewrite(path, source):
        def rewrite_in_place(proc):
            # Same length, other bytes: a chunk's payload region overwritten.
            size = os.path.getsize(path)
            at = rng.randrange(128, size - 4096)
            with open(path, "r+b") as f:
                f.seek(at)
                f.write(os.urandom(4096))
        return rewrite_in_place

    for i in range(args.trials):
        shutil.copy(pristine, hsf)
        b.disturbed("render, input truncated", render_cmd(), truncate(hsf), out, clean_render, t_render)
        shutil.copy(pristine_hair, hair)
        b.disturbed("convert, input truncated", convert_cmd(), truncate(hair), out, clean_render, t_convert)
        shutil.copy(pristine, hsf)
        b.disturbed("render, input rewritten", render_cmd(), rewrite(hsf, pristine), out, clean_render, t_render)
        shutil.copy(pristine_hair, hair)
        b.disturbed("convert, input rewritten", convert_cmd(), rewrite(hair, pristine_hair), out, clean_render, t_convert)

    tools = {
        "hairblend render": (render_cmd(), t_render),
        "hairconv convert": (convert_cmd(), t_convert),
        "hairconv export": ([hairconv, "export", pristine, "-o", os.path.join(out, "e.hair")], t_export),
        "hairgen": ([hairgen, "--preset", "paper", "-o", os.path.join(out, "g.hsf")], t_gen),
    }
    shutil.copy(pristine, hsf)
    shutil.copy(pristine_hair, hair)
    for name, (cmd, seconds) in tools.items():
        for sig in (signal.SIGINT, signal.SIGTERM):
            def send(proc, sig=sig):
                proc.send_signal(sig)
            send.__name__ = "signal"
            for i in range(args.trials):
                # No cleaning run: a signalled tool removes its own temporaries.
                b.disturbed(f"{name}, {signal.Signals(sig).name}", cmd, send, out, None, seconds)
                for f in os.listdir(out):
                    os.remove(os.path.join(out, f))

        def sigkill(proc):
            proc.kill()
        for i in range(args.trials):
            b.disturbed(f"{name}, SIGKILL then a rerun", cmd, sigkill, out, cmd, seconds)
            for f in os.listdir(out):
                os.remove(os.path.join(out, f))

    # Single-byte corruptions of a small segment file, rendered framed (every chunk
    # is read): each must be refused (status 1) naming the file.
    category = "render of a segment file with one byte changed"
    if args.only in category:
        small = os.path.join(work, "small.hsf")
        run_tool([hairgen, "--preset", "tiny", "-o", small])
        data = open(small, "rb").read()
        bad = os.path.join(work, "bad.hsf")
        for i in range(args.corruptions):
            at = rng.randrange(len(data))
            changed = bytearray(data)
            changed[at] ^= rng.randrange(1, 256)
            open(bad, "wb").write(changed)
            p = run_tool([hairblend, "render", bad, "-o", os.path.join(out, "b.exr"), "--width", "16", "--height", "16"])
            refused = p.returncode == 1 and "bad.hsf" in p.stderr.decode(errors="replace")
            ok = refused and ended_cleanly(p.returncode, p.stderr) and not litter(out) and not os.listdir(out)
            b.record(category, ok, "refused" if refused else f"status {p.returncode}", f"byte {at}: {p.stderr.decode(errors='replace')[-200:]}")
            for f in os.listdir(out):
                os.remove(os.path.join(out, f))

    failed = 0
    for category, t in b.tally.items():
        fails = b.failures.get(category, [])
        failed += len(fails)
        ends = ", ".join(f"{n} {how}" for how, n in sorted(t.items()))
        print(f"{category}: {sum(t.values())} trials ({ends}); {len(fails)} failed")
        for f in fails[:3]:
            print(f"    {f}")
    shutil.rmtree(work, ignore_errors=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
