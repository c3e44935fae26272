"""``keep_freed_cpu_memory``: after it, re-allocating a large freed CPU tensor takes no new page faults (without
it, each 48 MiB tensor here faults all of its 12k pages again).

Measured in a fresh interpreter, the way the function is meant to be used (called at process start): in a long
test process the heap may no longer grow in place (other mappings above it), and glibc then serves even
below-threshold blocks with mmap, whatever the thresholds. Which imports precede the call matters too: measured
here, with only torch (or the models layer, then the runtime layer) loaded the block was mmapped again in about
half of the runs; with the runtime, then the models layer loaded (the probe's order) it was reused in 6 of 6.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

_PROBE = """
import json, resource, torch
from etp_rl.runtime import keep_freed_cpu_memory
import etp_rl.models  # a stage has the models layer loaded when it calls it
ok = keep_freed_cpu_memory()
n = 48 * 2**20 // 4  # 48 MiB: above glibc's largest adaptive mmap threshold (32 MiB)
faults = []
for _ in range(6):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    torch.ones(n)  # allocated, filled, freed
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(json.dumps({"ok": ok, "faults": faults}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_large_blocks_are_reused_without_page_faults():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True, timeout=120)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["ok"]
    faults = res["faults"]
    # the first one or two calls touch new heap pages; after that the freed block is reused as it is
    assert max(faults[3:]) < 500, f"minor page faults per 48 MiB allocation (12k pages): {faults}"


if __name__ == "__main__":
    pytest.main([__file__])
