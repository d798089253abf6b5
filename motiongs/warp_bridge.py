"""The one place where torch tensors meet Warp: initialisation, device mapping, stream binding.

Every wrapper that launches a kernel goes through here, so devices always follow the input tensors
(Warp ``cpu`` or ``cuda:N``) and Warp always runs on torch's current CUDA stream.
"""

from __future__ import annotations

import contextlib
import os
import threading

import torch
import warp as wp

_initialised = False
# Warp's CPU kernels are not safe to run from two threads at once: the tile storage of block kernels is
# a static pointer ("ideally thread_local", warp/native/tile.h; NVIDIA/warp#224), and a concurrent
# front-end and back-end (the SLAM's default mode) crashed in Warp's debug build. CPU launches are
# serialised by this lock (re-entrant: wrappers nest); CUDA launches are not.
_CPU_LAUNCH_LOCK = threading.RLock()


DEBUG_ENV = "MOTIONGS_WARP_DEBUG"  # =1: kernels compiled in Warp's debug mode (array bounds asserted)


def init() -> None:
    """Initialise Warp once, quietly; in debug mode when MOTIONGS_WARP_DEBUG=1 (every array access
    checked against its shape, on the CPU and on CUDA: for out-of-bounds crashes; slow)."""
    global _initialised
    if not _initialised:
        if os.environ.get(DEBUG_ENV, "") == "1":
            wp.config.mode = "debug"
        wp.config.log_level = wp.LOG_WARNING  # no banner or module-load chatter on stdout
        wp.init()
        _initialised = True


def device_of(t: torch.Tensor) -> str:
    """The Warp device name for a torch tensor's device."""
    init()
    return wp.device_from_torch(t.device).alias


@contextlib.contextmanager
def scoped(t: torch.Tensor):
    """Run Warp launches on the device of ``t``: on CUDA on torch's current stream, on the CPU one
    thread at a time (``_CPU_LAUNCH_LOCK``)."""
    init()
    dev = wp.device_from_torch(t.device)
    if dev.is_cuda:
        with wp.ScopedDevice(dev), wp.ScopedStream(wp.stream_from_torch(torch.cuda.current_stream(t.device))):
            yield dev
    else:
        with _CPU_LAUNCH_LOCK, wp.ScopedDevice(dev):
            yield dev


def to_warp(t: torch.Tensor, dtype=None) -> wp.array:
    """Zero-copy view of a (detached, contiguous) tensor. No ``.grad`` is allocated as a side effect."""
    return wp.from_torch(t.detach().contiguous(), dtype=dtype, requires_grad=False)


def resolve_device(name: str) -> torch.device:
    """``auto`` -> cuda when torch and Warp both see a GPU, else cpu; ``cpu``/``cuda``/``cuda:N`` as is."""
    if name == "auto":
        init()
        return torch.device("cuda") if torch.cuda.is_available() and wp.is_cuda_available() else torch.device("cpu")
    return torch.device(name)
