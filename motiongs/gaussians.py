"""The Gaussian map: raw parameters, their activations, insertion, densify/prune, and 3DGS PLY files.

Raw parameters are what the optimiser sees (unconstrained); the activations are what the renderer
takes. Colours are degree-0 spherical harmonics (RGB = 0.5 + C0 f_dc), as in MonoGS' monocular mode.
Every structural change (append, keep) also moves the Adam moments of the surviving Gaussians, so
optimisation continues across densification and keyframe insertion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from motiongs.errors import DataError

SH_C0 = 0.28209479177387814  # Y_0^0, the degree-0 SH basis constant
NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh_dc")


def quat_to_rotmat(q: torch.Tensor) -> torch.Tensor:
    """[..., 4] wxyz (any norm) -> [..., 3, 3]."""
    w, x, y, z = torch.unbind(q / q.norm(dim=-1, keepdim=True), -1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], -1).reshape(q.shape[:-1] + (3, 3))


def rgb_to_sh_dc(rgb: torch.Tensor) -> torch.Tensor:
    return (rgb - 0.5) / SH_C0


class GaussianMap:
    """N 3D Gaussians. ``params`` maps each name in NAMES to a leaf tensor that requires grad:
    means [N, 3], quats [N, 4] wxyz (unnormalised), log_scales [N, 3], opacity_logits [N], sh_dc [N, 3].
    ``origin`` [N] int64: the keyframe that inserted each Gaussian (-1: unknown); clones and split
    children inherit their parent's, so the mapper can tell new Gaussians from confirmed ones.
    """

    def __init__(self, means, quats, log_scales, opacity_logits, sh_dc, origin: torch.Tensor | None = None):
        self.params: dict[str, torch.Tensor] = {}
        for name, value in zip(NAMES, (means, quats, log_scales, opacity_logits, sh_dc)):
            self.params[name] = value.detach().float().contiguous().requires_grad_(True)
        n = len(self)
        # densification statistics: accumulated screen-space gradient norm and how often it was seen
        self.grad_accum = torch.zeros(n, device=self.device)  # [N]
        self.grad_count = torch.zeros(n, device=self.device)  # [N]
        self.origin = (torch.full((n,), -1, dtype=torch.int64, device=self.device) if origin is None
                       else origin.to(device=self.device, dtype=torch.int64).clone())  # [N]

    # ------------------------------------------------------------------ construction
    @classmethod
    def empty(cls, device) -> GaussianMap:
        z = lambda *s: torch.zeros(s, device=device)
        return cls(z(0, 3), z(0, 4), z(0, 3), z(0), z(0, 3))

    @classmethod
    def from_points(cls, points: torch.Tensor, rgb: torch.Tensor, scales: torch.Tensor,
                    opacity: float) -> GaussianMap:
        """Isotropic Gaussians at ``points`` [N, 3] with colours ``rgb`` [N, 3] and std ``scales`` [N]."""
        n, dev = len(points), points.device
        quats = torch.zeros(n, 4, device=dev)
        quats[:, 0] = 1.0
        log_scales = scales.clamp_min(1e-7).log()[:, None].expand(n, 3)
        logits = torch.full((n,), float(np.log(opacity / (1 - opacity))), device=dev)
        return cls(points, quats, log_scales, logits, rgb_to_sh_dc(rgb))

    # ------------------------------------------------------------------ activations
    def __len__(self) -> int:
        return self.params["means"].shape[0]

    @property
    def device(self) -> torch.device:
        return self.params["means"].device

    @property
    def means(self) -> torch.Tensor:  # [N, 3]
        return self.params["means"]

    @property
    def quats(self) -> torch.Tensor:  # [N, 4] unit wxyz
        q = self.params["quats"]
        return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    @property
    def scales(self) -> torch.Tensor:  # [N, 3]
        return self.params["log_scales"].exp()

    @property
    def opacities(self) -> torch.Tensor:  # [N]
        return torch.sigmoid(self.params["opacity_logits"])

    @property
    def colors(self) -> torch.Tensor:  # [N, 3]
        return (0.5 + SH_C0 * self.params["sh_dc"]).clamp_min(0.0)

    def render_args(self) -> tuple[torch.Tensor, ...]:
        """(means, quats, scales, opacities, colors) in the rasterizer's order."""
        return self.means, self.quats, self.scales, self.opacities, self.colors

    def detached(self) -> GaussianMap:
        """A frozen copy (the tracker's view of the map while the mapper keeps optimising)."""
        copy = GaussianMap(*(self.params[n].detach().clone() for n in NAMES), origin=self.origin)
        for p in copy.params.values():
            p.requires_grad_(False)
        return copy

    # ------------------------------------------------------------------ optimisation
    def optimizer(self, lrs: dict[str, float]) -> torch.optim.Adam:
        """One Adam param group per parameter, named, with eps as 3DGS uses."""
        groups = [{"params": [self.params[n]], "lr": lrs[n], "name": n} for n in NAMES]
        return torch.optim.Adam(groups, lr=0.0, eps=1e-15)

    def _replace(self, new: dict[str, torch.Tensor], optimizer, moments) -> None:
        """Install new leaf tensors; ``moments(name, old_moment) -> new_moment`` rebuilds Adam state."""
        groups = {g["name"]: g for g in optimizer.param_groups} if optimizer is not None else {}
        for name in NAMES:
            old, fresh = self.params[name], new[name].detach().contiguous().requires_grad_(True)
            if name in groups:
                state = optimizer.state.pop(old, None)
                if state:
                    state = {k: (moments(name, v) if k in ("exp_avg", "exp_avg_sq") else v)
                             for k, v in state.items()}
                    optimizer.state[fresh] = state
                groups[name]["params"] = [fresh]
            self.params[name] = fresh

    def append(self, other: GaussianMap, optimizer: torch.optim.Optimizer | None = None) -> None:
        """Add ``other``'s Gaussians; their Adam moments start at zero."""
        n_new = len(other)
        new = {n: torch.cat([self.params[n].detach(), other.params[n].detach().to(self.device)]) for n in NAMES}
        pad = lambda name, m: torch.cat([m, m.new_zeros((n_new,) + m.shape[1:])])
        self._replace(new, optimizer, pad)
        self.grad_accum = torch.cat([self.grad_accum, self.grad_accum.new_zeros(n_new)])
        self.grad_count = torch.cat([self.grad_count, self.grad_count.new_zeros(n_new)])
        self.origin = torch.cat([self.origin, other.origin.to(self.device)])

    def keep(self, mask: torch.Tensor, optimizer: torch.optim.Optimizer | None = None) -> None:
        """Keep only the Gaussians where ``mask`` [N] is true."""
        new = {n: self.params[n].detach()[mask] for n in NAMES}
        self._replace(new, optimizer, lambda name, m: m[mask])
        self.grad_accum, self.grad_count, self.origin = self.grad_accum[mask], self.grad_count[mask], self.origin[mask]

    # ------------------------------------------------------------------ densify / prune
    def accumulate_grad(self, grad_norm: torch.Tensor, seen: torch.Tensor) -> None:
        """Add one render's screen-space gradient norm ``grad_norm`` [N] where ``seen`` [N] is true."""
        self.grad_accum += torch.where(seen, grad_norm.detach(), torch.zeros_like(grad_norm))
        self.grad_count += seen.float()

    def densify_and_prune(self, grad_threshold: float, extent: float, split_scale: float, prune_opacity: float,
                          prune_scale: float, max_gaussians: int, optimizer=None,
                          generator: torch.Generator | None = None) -> tuple[int, int, int, torch.Tensor]:
        """Adaptive density control (3DGS): clone small and split large Gaussians whose mean screen
        gradient exceeds ``grad_threshold``; prune transparent or oversized ones. Returns
        (cloned, split, pruned, keep): ``keep`` [N + cloned + 2 split] says which of the Gaussians
        after appending survived (to re-index anything measured per Gaussian)."""
        grad = self.grad_accum / self.grad_count.clamp_min(1)
        big = self.scales.max(dim=-1).values > split_scale * extent
        hot = grad >= grad_threshold
        room = max(0, max_gaussians - len(self))
        clone = hot & ~big
        split = hot & big
        if int(clone.sum()) + 2 * int(split.sum()) > room:  # over budget: densify nothing this round
            clone, split = torch.zeros_like(hot), torch.zeros_like(hot)
        n_clone, n_split = int(clone.sum()), int(split.sum())
        additions = []
        if n_clone:
            additions.append(GaussianMap(*(self.params[n].detach()[clone] for n in NAMES), origin=self.origin[clone]))
        if n_split:
            additions.append(self._split_children(split, generator))
        for extra in additions:
            self.append(extra, optimizer)
        n_new = len(self) - len(grad)
        drop = torch.cat([split, split.new_zeros(n_new)])  # split parents give way to their children
        drop |= self.opacities.detach() < prune_opacity
        drop |= self.scales.detach().max(dim=-1).values > prune_scale * extent
        self.keep(~drop, optimizer)
        self.grad_accum.zero_()
        self.grad_count.zero_()
        return n_clone, n_split, int(drop.sum()), ~drop

    def _split_children(self, mask: torch.Tensor, generator) -> GaussianMap:
        """Two children per parent, drawn from the parent's Gaussian, 1.6x smaller (3DGS)."""
        p = {n: self.params[n].detach()[mask] for n in NAMES}
        p = {n: torch.cat([v, v]) for n, v in p.items()}
        scales = p["log_scales"].exp()  # [2M, 3]
        noise = torch.randn(scales.shape, generator=generator, device="cpu").to(scales.device)
        offsets = (quat_to_rotmat(p["quats"]) @ (noise * scales)[..., None])[..., 0]
        return GaussianMap(p["means"] + offsets, p["quats"], (scales / 1.6).log(), p["opacity_logits"], p["sh_dc"],
                           origin=self.origin[mask].repeat(2))

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, torch.Tensor]:
        return {**{n: self.params[n].detach().cpu() for n in NAMES}, "origin": self.origin.cpu()}

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor], device) -> GaussianMap:
        return cls(*(state[n].to(device) for n in NAMES), origin=state.get("origin"))

    def save_ply(self, path: str | Path) -> None:
        """Standard 3DGS layout (binary little endian, float32): x y z nx ny nz f_dc_0..2 opacity
        scale_0..2 rot_0..3, logit opacity, log scales, wxyz quaternion; degree 0, so no f_rest_*."""
        from plyfile import PlyData, PlyElement

        s = self.state_dict()
        cols = {"x": s["means"][:, 0], "y": s["means"][:, 1], "z": s["means"][:, 2]}
        cols.update({k: torch.zeros(len(self)) for k in ("nx", "ny", "nz")})
        cols.update({f"f_dc_{i}": s["sh_dc"][:, i] for i in range(3)})
        cols["opacity"] = s["opacity_logits"]
        cols.update({f"scale_{i}": s["log_scales"][:, i] for i in range(3)})
        cols.update({f"rot_{i}": s["quats"][:, i] for i in range(4)})
        data = np.empty(len(self), dtype=[(k, "<f4") for k in cols])
        for k, v in cols.items():
            data[k] = v.numpy()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        PlyData([PlyElement.describe(data, "vertex")], byte_order="<").write(str(path))

    @classmethod
    def load_ply(cls, path: str | Path, device="cpu") -> GaussianMap:
        """Read a 3DGS PLY (any SH degree: only the degree-0 colour is kept)."""
        from plyfile import PlyData

        path = Path(path)
        if not path.is_file():
            raise DataError(path, "map file not found")
        try:
            vertex = PlyData.read(str(path))["vertex"]
        except Exception as e:  # plyfile raises several types for malformed files
            raise DataError(path, f"not a readable PLY file ({e})") from None
        names = set(vertex.data.dtype.names)
        need = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
                "rot_0", "rot_1", "rot_2", "rot_3"]
        missing = [k for k in need if k not in names]
        if missing:
            raise DataError(path, f"not a 3DGS PLY: missing vertex properties {', '.join(missing)}")
        col = lambda *ks: torch.from_numpy(np.stack([np.asarray(vertex[k], np.float32) for k in ks], -1))
        tensors = [col("x", "y", "z"), col("rot_0", "rot_1", "rot_2", "rot_3"), col("scale_0", "scale_1", "scale_2"),
                   col("opacity")[:, 0], col("f_dc_0", "f_dc_1", "f_dc_2")]
        if not all(torch.isfinite(t).all() for t in tensors):
            raise DataError(path, "map contains NaN or infinite values")
        return cls(*(t.to(device) for t in tensors))
