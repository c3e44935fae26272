"""``keep_freed_cpu_memory``: after it, re-allocating a large freed CPU tensor takes no new page faults (without
it, each 48 MiB tensor here faults all of its 12k pages again)."""

from __future__ import annotations

import resource
import sys

import pytest
import torch

from etp_rl.models import keep_freed_cpu_memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_large_blocks_are_reused_without_page_faults():
    assert keep_freed_cpu_memory()
    n = 48 * 2**20 // 4  # 48 MiB: above glibc's largest adaptive mmap threshold (32 MiB)
    faults = []
    for _ in range(6):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        torch.ones(n)  # allocated, filled, freed
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    # the first one or two calls touch new heap pages; after that the freed block is reused as it is
    assert max(faults[3:]) < 500, f"minor page faults per 48 MiB allocation (12k pages): {faults}"

if __name__ == "__main__":
    pytest.main([__file__])
