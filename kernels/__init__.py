"""Warp kernels of MotionGS (installed as ``motiongs.kernels``).

Kernels only: no torch, no file I/O, no SLAM policy. The torch-facing wrappers live in ``motiongs``.
"""
