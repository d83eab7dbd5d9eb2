#!/usr/bin/python3
"""Step rate of the distributed trainer on loopback, printed as a Markdown table.

1. The same edit in one process (`paintbrush edit`) and through the services (two scorer
   replicas per stage, one renderer, a coordinator; `paintbrush submit --wait`): steps/s and
   their ratio.
2. Aggregate steps/s for 1, 2, 4, 8 edits submitted at once, sharing the scorer pools.

Steps/s come from each edit's own step timings where possible (edit.json), and from the wall
clock for the aggregate. Usage: bench/distributed_bench.py [--binary build/paintbrush]
[--steps 60] [--preset fast] [--renderers 1] [--concurrency 1,2,4,8]
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time


def start(cmd, log):
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=open(log, "w"), text=True)
    line = p.stdout.readline()
    m = re.search(r"listening on (\S+)", line)
    if not m:
        sys.exit(f"{cmd[1]} did not start: {open(log).read()}")
    return p, m.group(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default="build/paintbrush")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--renderers", type=int, default=1)
    ap.add_argument("--concurrency", default="1,2,4,8")
    args = ap.parse_args()
    b = os.path.abspath(args.binary)
    work = tempfile.mkdtemp(prefix="pb_bench_")
    procs = []
    try:
        config = json.loads(subprocess.check_output(
            [b, "edit", "--preset", args.preset, "--steps", str(args.steps), "--print-config"], text=True))
        res = config["guidance"]["stage_resolutions"]
        common = ["--preset", args.preset, "--steps", str(args.steps), "--checkpoint-every", "0"]

        t0 = time.time()
        subprocess.check_call([b, "edit", *common, "--quiet", "--out", f"{work}/local"],
                              stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        local_wall = time.time() - t0

        s1, s2 = [], []
        for r in range(2):
            p, a = start([b, "scorer", "--host", "127.0.0.1", "--stage", "1", "--resolution", str(res[0])],
                         f"{work}/s1-{r}.log")
            procs.append(p); s1.append(a)
            p, a = start([b, "scorer", "--host", "127.0.0.1", "--stage", "2", "--resolution", str(res[1]),
                          "--lower-resolution", str(res[0])], f"{work}/s2-{r}.log")
            procs.append(p); s2.append(a)
        rs = []
        for r in range(args.renderers):
            p, a = start([b, "renderer", "--host", "127.0.0.1"], f"{work}/r-{r}.log")
            procs.append(p); rs.append(a)
        p, coord = start([b, "coordinator", "--host", "127.0.0.1", "--data", f"{work}/data", "--renderers",
                          ",".join(rs), "--stage1", ",".join(s1), "--stage2", ",".join(s2), "--max-running", "8"],
                         f"{work}/c.log")
        procs.append(p)

        def run_many(n, tag):
            t0 = time.time()
            subs = [subprocess.Popen([b, "submit", "--coordinator", coord, *common, "--seed", str(i), "--wait",
                                      "--quiet", "--out", f"{work}/{tag}-{i}"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for i in range(n)]
            if any(s.wait() != 0 for s in subs):
                sys.exit(f"a submitted edit failed; see {work}/c.log")
            return time.time() - t0

        remote_wall = run_many(1, "one")
        print(f"edit: preset {args.preset}, {args.steps} steps, builtin:creature, stages {res[0]}/{res[1]} px, "
              f"{config['views']} views; {os.cpu_count()} CPUs\n")
        print("| run | wall s | steps/s |")
        print("|---|---|---|")
        print(f"| in-process `paintbrush edit` | {local_wall:.2f} | {args.steps / local_wall:.2f} |")
        print(f"| distributed, loopback | {remote_wall:.2f} | {args.steps / remote_wall:.2f} |")
        print(f"\nratio distributed / in-process wall time: {remote_wall / local_wall:.2f}\n")
        print("| concurrent edits | wall s | aggregate steps/s |")
        print("|---|---|---|")
        for n in [int(x) for x in args.concurrency.split(",")]:
            wall = run_many(n, f"many{n}")
            print(f"| {n} | {wall:.2f} | {n * args.steps / wall:.2f} |")
    finally:
        for p in procs:
            p.kill()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
