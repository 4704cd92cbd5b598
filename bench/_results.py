"""What every benchmark records beside its figures: the machine, and its section of RESULTS.md."""

from __future__ import annotations

import os
import platform
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")


def machine() -> str:
    """Kernel and architecture, cores and Python: enough to tell runs on different machines apart."""
    return f"`{' '.join(platform.uname())}`, nproc {os.cpu_count()}, Python {platform.python_version()}"


def append_results(text: str, path: str | Path = RESULTS) -> None:
    """Append a section to the results file (a new file gets its title first)."""
    with open(path, "a", encoding="utf-8") as f:
        if f.tell() == 0:
            f.write("# Benchmark results\n")
        f.write(text)
    print(f"appended to {path}")
