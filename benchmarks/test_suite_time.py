"""Wall and CPU time of the default test suite, fresh: a clean clone of a revision, the README's
test command (``python -m pytest``, with the pyproject's options: ``-n auto`` workers, a fresh
compilation cache), run with this environment's packages.

    python benchmarks/test_suite_time.py [--rev HEAD] [--workers auto|0|N] [--label NAME]

Appends a row to ``benchmarks/results/test_suite.json``: the revision, workers, wall and CPU
time [s] (user + system of pytest and everything it started), the tests passed and the slowest
ten. ``--workers 0`` runs in one process (the figure before the suite ran on every core).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "test_suite.json"


def measure(rev: str, workers: str, durations: int = 25) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        subprocess.run(["git", "-C", str(clone), "checkout", "-q", rev], check=True)
        sha = subprocess.run(["git", "-C", str(clone), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        shared = ROOT.parent / "shared"
        if shared.exists() and not (Path(tmp) / "shared").exists():
            os.symlink(shared, Path(tmp) / "shared")  # the benchmark data, as beside the repo
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
               f"--durations={durations}"]
        if workers != "auto":
            cmd += ["-n", workers]
        env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
        env["PYTHONPATH"] = str(clone)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, cwd=clone, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = p.stdout + p.stderr
    passed = re.search(r"(\d+) passed", out)
    failed = re.search(r"(\d+) failed", out)
    slowest = [line.strip() for line in out.splitlines()
               if re.match(r"\s*\d+\.\d+s (call|setup|teardown)", line)][:durations]
    return {
        "revision": sha, "workers": workers, "returncode": p.returncode,
        "wall_s": wall, "pytest_reported": (re.findall(r"in ([\d.]+)s", out) or [None])[-1],
        "cpu_user_s": after.ru_utime - before.ru_utime,
        "cpu_system_s": after.ru_stime - before.ru_stime,
        "passed": int(passed.group(1)) if passed else 0,
        "failed": int(failed.group(1)) if failed else 0,
        "failures": [line for line in out.splitlines() if line.startswith(("FAILED", "ERROR"))],
        "slowest": slowest, "cores": os.cpu_count(),
        "load_average_1min_after": os.getloadavg()[0],
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="HEAD")
    ap.add_argument("--workers", default="auto", help="auto (the pyproject's), 0 or N")
    ap.add_argument("--label", default="")
    ap.add_argument("--durations", type=int, default=25, help="the slowest tests listed")
    args = ap.parse_args(argv)
    row = {"label": args.label, **measure(args.rev, args.workers, args.durations),
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    print(json.dumps(row, indent=1))
    rows = json.loads(OUT.read_text()) if OUT.is_file() else []
    rows.append(row)
    tmp = OUT.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(rows, indent=1) + "\n")
    os.replace(tmp, OUT)
    return 0 if row["returncode"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
