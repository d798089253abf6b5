"""MotionGS: event-guided, motion-blur-aware monocular Gaussian-splatting SLAM."""

__version__ = "0.1.0"
