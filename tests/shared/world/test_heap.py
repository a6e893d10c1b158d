"""keep_freed_memory: freed temporaries stay mapped for the next ones."""
import platform
import subprocess
import sys

import pytest

from shared.world.heap import keep_freed_memory

# Three 4 MiB temporaries freed at once: more than glibc's default trim
# threshold at the top of the heap, so by default the next one is faulted in
# afresh (about 1000 pages); kept, it reuses the mapped memory.
SCRIPT = """
import resource, sys
import numpy as np
if sys.argv[1] == "keep":
    from shared.world.heap import keep_freed_memory
    assert keep_freed_memory()
def temporaries():
    a, b, c = (np.ones(1 << 19) for _ in range(3))
    return float(a[-1] + b[-1] + c[-1])
temporaries()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    temporaries()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, check=True)
    return int(out.stdout)


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_freed_temporaries_are_not_faulted_in_again():
    assert keep_freed_memory() and keep_freed_memory()  # once per process, then cached
    kept = faults("keep")
    assert kept < 200, f"{kept} minor faults with freed memory kept"
    default = faults("default")
    if default < 1000:
        pytest.skip(f"this glibc keeps the memory by itself ({default} faults)")
    assert kept * 10 < default
