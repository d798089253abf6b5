"""Synthetic blur + event sequences (``motiongs simulate``), rendered by textured-mesh ray casting.

scenes/mesh/textures: rooms of textured triangles; trajectory: handheld camera paths; render: the
Warp ray caster's wrapper; camera: intrinsics, exposure schedule, sensor noise; esim: events;
generate: one sequence; demo: the cached tiny sequence; command: the CLI; params: every knob.
"""
