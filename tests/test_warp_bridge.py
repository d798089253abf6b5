"""warp_bridge: CPU launches run one thread at a time (Warp's CPU block kernels keep their tile storage in
a static pointer; the concurrent SLAM mode crashed in Warp's debug build without this)."""

import threading
import time

import torch

from motiongs import warp_bridge


def test_cpu_launch_scopes_of_two_threads_do_not_overlap():
    t = torch.zeros(4)
    inside, overlaps = [], []

    def worker():
        for _ in range(20):
            with warp_bridge.scoped(t):
                inside.append(1)
                if len(inside) > 1:
                    overlaps.append(len(inside))
                time.sleep(0.001)  # a launch's worth of time, with the GIL released
                inside.pop()

    threads = [threading.Thread(target=worker) for _ in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert overlaps == []


def test_cpu_launch_scopes_nest_in_one_thread():
    t = torch.zeros(4)
    with warp_bridge.scoped(t), warp_bridge.scoped(t):  # wrappers call wrappers: must not deadlock
        pass
