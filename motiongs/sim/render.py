"""Torch-facing wrapper of the ray caster (kernels/raycast.py): a scene uploaded once to a device,
then batches of camera poses rendered to linear radiance and z-depth."""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

from motiongs import warp_bridge
from motiongs.data.types import Calibration
from motiongs.kernels import raycast
from motiongs.sim.scenes import Scene
from motiongs.sim.textures import mip_pyramid


class MeshRenderer:
    def __init__(self, scene: Scene, calib: Calibration, device: torch.device | str, *, supersample: int = 1,
                 shadows: bool = True):
        self.device = torch.device(device)
        self.calib = calib
        self.supersample = supersample
        self.shadows = shadows
        self.scale = 1.0  # exposure scale applied to every render (set once per sequence)
        mesh = scene.mesh
        texels, offsets = mip_pyramid(mesh.textures)
        dev = warp_bridge.device_of(torch.empty(0, device=self.device))
        self._wp_device = dev
        self._points = wp.array(mesh.vertices, dtype=wp.vec3, device=dev)
        self._indices = wp.array(mesh.faces.reshape(-1), dtype=wp.int32, device=dev)
        self.mesh = wp.Mesh(points=self._points, indices=self._indices)
        self.face_tex = wp.array(mesh.face_tex, dtype=wp.int32, device=dev)
        self.face_uv = wp.array(mesh.face_uv.reshape(-1, 2), dtype=wp.vec2, device=dev)
        self.face_density = wp.array(mesh.face_density, dtype=wp.float32, device=dev)
        self.texels = wp.array(texels, dtype=wp.vec3, device=dev)
        self.level_offset = wp.array(offsets, dtype=wp.int32, device=dev)
        self.tex_size = int(mesh.textures[0].shape[0])
        self.light_pos = wp.array(scene.light_pos.astype(np.float32), dtype=wp.vec3, device=dev)
        self.light_power = wp.array(scene.light_power.astype(np.float32), dtype=wp.float32, device=dev)
        self.ambient = float(scene.ambient)
        self.max_dist = float(np.linalg.norm(scene.room_hi - scene.room_lo)) * 2.0
        # the BVH is built on Warp's stream; renders run on torch's: finish the build first
        wp.synchronize_device(dev)

    def render(self, c2w, *, with_uv: bool = False):
        """c2w [C, 4, 4] (numpy or torch, float64 ok) -> rgb [C, H, W, 3] float32 (times ``scale``),
        depth [C, H, W] float32 (z, metres; 0 where no surface), and with ``with_uv`` also
        uvf [C, H, W, 3] (texture u, v and face index of the pixel-centre ray; face -1 on a miss)."""
        c2w = torch.as_tensor(np.asarray(c2w) if not torch.is_tensor(c2w) else c2w)
        c2w = c2w.to(device=self.device, dtype=torch.float32).reshape(-1, 4, 4).contiguous()
        C, H, W = c2w.shape[0], self.calib.height, self.calib.width
        rgb = torch.empty((C, H, W, 3), dtype=torch.float32, device=self.device)
        depth = torch.empty((C, H, W), dtype=torch.float32, device=self.device)
        uvf = torch.empty((C, H, W, 3) if with_uv else (1, 1, 1, 3), dtype=torch.float32, device=self.device)
        k = self.calib
        with warp_bridge.scoped(rgb):
            wp.launch(
                raycast.raycast_kernel, dim=(C, H, W),
                inputs=[
                    self.mesh.id, warp_bridge.to_warp(c2w, dtype=wp.mat44), float(k.fx), float(k.fy), float(k.cx),
                    float(k.cy), int(self.supersample), self.max_dist, self.face_tex, self.face_uv, self.face_density,
                    self.texels, self.level_offset, self.tex_size, self.light_pos, self.light_power, self.ambient,
                    int(self.shadows), wp.vec3(0.0, 0.0, 0.0),
                    warp_bridge.to_warp(rgb, dtype=wp.vec3), warp_bridge.to_warp(depth), int(with_uv),
                    warp_bridge.to_warp(uvf, dtype=wp.vec3),
                ],
            )
        if self.scale != 1.0:
            rgb *= self.scale
        return (rgb, depth, uvf) if with_uv else (rgb, depth)
