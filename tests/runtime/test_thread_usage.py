"""ThreadUsageProbe: the loop's view of what the OS did to its thread."""

from __future__ import annotations

import mmap

from host.runtime.thread_usage import ThreadUsage, ThreadUsageProbe


def test_the_probe_sees_cpu_time_and_page_faults_of_this_thread() -> None:
    probe = ThreadUsageProbe()
    try:
        before = probe.now()
        region = mmap.mmap(-1, 64 * mmap.PAGESIZE)  # fresh anonymous pages: untouched until written
        for offset in range(0, len(region), mmap.PAGESIZE):
            region[offset] = 1
        total = sum(i * i for i in range(200_000))
        after = probe.now()
        region.close()
    finally:
        probe.close()
    used = after - before
    assert total > 0
    assert used.cpu_s > 0 and used.wait_s >= 0
    assert used.minor_faults + used.major_faults >= 1
    assert used.involuntary_switches >= 0 and used.voluntary_switches >= 0


def test_a_usage_delta_reads_as_one_phrase() -> None:
    u = ThreadUsage(cpu_s=0.0099, wait_s=0.0044, minor_faults=2, major_faults=1, involuntary_switches=3)
    assert u.describe() == "CPU 9.9 ms, waited 4.4 ms for the CPU, 3 preemptions, 3 page faults"
    assert (u - u) == ThreadUsage()
    assert u.as_dict()["wait_ms"] == 4.4
