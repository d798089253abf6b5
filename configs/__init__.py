"""YAML configurations shipped with MotionGS (installed as ``motiongs.configs``)."""
