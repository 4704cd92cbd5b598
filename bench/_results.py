"""What every benchmark records beside its figures: the machine, and its section of RESULTS.md.

RESULTS.md holds the current figures only: each benchmark owns one section (between
`<!-- bench:KEY -->` markers), which a new record replaces. Earlier figures stay in git.
"""

from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")
TITLE = ("# Benchmark results\n\nThe current figures, one section per benchmark, each with its command, machine, date "
         "and commit (a benchmark's `--record` replaces its own section; earlier figures are in git).\n")


def cpu() -> str:
    """The CPU model and its widest vector unit: numba's kernels follow the vector width."""
    model, flags = platform.processor() or platform.machine(), ""
    try:
        text = Path("/proc/cpuinfo").read_text()
        model = re.search(r"^model name\s*:\s*(.+)$", text, re.M).group(1).strip()
        flags = re.search(r"^flags\s*:\s*(.+)$", text, re.M).group(1).split()
    except (OSError, AttributeError):
        pass
    vector = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    return f"{model} ({vector})"


def commit() -> str:
    """The checkout's commit, with '+changes' when the tree differs from it."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head or "unknown") + ("+changes" if dirty else "")


def machine() -> str:
    """CPU, cores, kernel, Python, commit and load: enough to tell runs apart and to judge them."""
    load = os.getloadavg()[0]
    return (f"{cpu()}, nproc {os.cpu_count()}, `{platform.system()} {platform.release()} {platform.machine()}`, "
            f"Python {platform.python_version()}, commit {commit()}, load average {load:.2f} at the start")


def _key() -> str:
    return Path(sys.argv[0]).stem or "bench"


def append_results(text: str, path: str | Path = RESULTS, key: str | None = None) -> None:
    """Record `text` as the benchmark's section of the results file, replacing its last one.

    key: the section's name, by default the script's (a script with several kinds of run gives
    each its own key)."""
    path = Path(path)
    key = key or _key()
    start, end = f"<!-- bench:{key} -->", f"<!-- /bench:{key} -->"
    block = f"{start}\n{text.strip()}\n{end}\n"
    old = path.read_text(encoding="utf-8") if path.exists() else TITLE
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end) + r"\n?", re.S)
    new = pattern.sub(lambda _m: block, old, count=1) if pattern.search(old) else old.rstrip("\n") + "\n\n" + block
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(new, encoding="utf-8")
    os.replace(tmp, path)
    print(f"recorded in {path} (section {key})")
