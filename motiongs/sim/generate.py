"""Generate one synthetic sequence: blurred frames, sharp ground truth, depth, events, poses.

Timeline: frame i is exposed over [i / fps, i / fps + exposure_s] and stamped at mid-exposure. The
scene is rendered densely over the whole recording, exposures and the gaps between them: each
exposure by N_i >= min_subframes equally spaced sharp renders (both ends included, as in
motiongs.blur) with N_i raised until no pixel moves more than ``max_subframe_motion_px`` between two,
each gap by renders at most ``max_step_motion_px`` apart. Every render feeds the event simulator in
time order, so events run continuously across frames; the blurred frame is the mean of its exposure's
renders in linear intensity, then (optionally) Poisson-Gaussian sensor noise.

Randomness: one seed, split into independent streams for scene, trajectory, sensor noise and event
sensor, all drawn on the host, so a seed gives the same sequence, bit for bit on the same device.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from motiongs.blur import samples_for
from motiongs.data.sequence import SequenceWriter
from motiongs.data.tum import Trajectory
from motiongs.data.types import Calibration
from motiongs.events.stream import EventStream
from motiongs.sim.camera import make_calibration, pixel_motion, sensor_noise
from motiongs.sim.esim import EventSimulator, log_luminance
from motiongs.sim.params import SimParams, params_to_dict, validate
from motiongs.sim.preview import write_preview
from motiongs.sim.render import MeshRenderer
from motiongs.sim.scenes import Scene, build_scene
from motiongs.sim.trajectory import CameraPath

RENDER_BATCH_BYTES = 64 << 20  # renders per launch: about this much float32 RGB
MOTION_PROBES = 16  # trajectory samples per frame interval for the motion bound
SAME_TIME_S = 1e-9  # a render this close to the last one in time is the same render (no events)


def frame_times(p: SimParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # [F] t_start, t_mid, t_end
    start = np.arange(p.frames, dtype=np.float64) / p.camera.fps
    end = start + p.camera.exposure_s
    return start, 0.5 * (start + end), end


def _schedule(path: CameraPath, calib, depth, mid_pose, t0, t1, t_next, p: SimParams):
    """Render times of one frame interval: the exposure samples [t0, t1] and the gap (t1, t_next)."""
    cam, ev = p.camera, p.events
    probe = np.linspace(t0, t1, MOTION_PROBES + 1)
    exp_rate = pixel_motion(path.c2w(probe), calib, depth, mid_pose).max() * MOTION_PROBES  # px per exposure
    n_exp = samples_for(exp_rate, cam.max_subframe_motion_px, cam.min_subframes, cam.max_subframes)
    times = [np.linspace(t0, t1, n_exp)]
    if t_next is not None and t_next > t1:
        gap = np.linspace(t1, t_next, MOTION_PROBES + 1)
        gap_rate = pixel_motion(path.c2w(gap), calib, depth, mid_pose).max() * MOTION_PROBES
        n_gap = samples_for(gap_rate, ev.max_step_motion_px, 2, cam.max_subframes)
        times.append(np.linspace(t1, t_next, n_gap)[1:-1])
    return np.concatenate(times), n_exp, exp_rate


def generate(params: SimParams, root: str | Path, *, device: str | torch.device = "cpu",
             progress: Callable[[int, int], None] | None = None, name: str | None = None) -> Path:
    """Write the sequence described by ``params`` to ``root``; ``progress(done, total)`` per frame."""
    device = torch.device(device)
    threads = torch.get_num_threads()
    if device.type == "cpu":
        # the per-render tensors are small: intra-op threads cost far more than they save (10 ms
        # instead of 10 us per op on a loaded 2-core machine); Warp's CPU launches are serial anyway
        torch.set_num_threads(1)
    try:
        return _generate(params, Path(root), device, progress, name)
    finally:
        torch.set_num_threads(threads)


@dataclass
class World:
    """Everything a sequence is rendered from; rebuilt identically from the same parameters."""

    params: SimParams
    calib: Calibration
    scene: Scene
    path: CameraPath
    renderer: MeshRenderer
    t_start: np.ndarray  # [F]
    t_mid: np.ndarray  # [F]
    t_end: np.ndarray  # [F]


def build_world(params: SimParams, device: str | torch.device = "cpu") -> World:
    p = validate(params)
    calib = make_calibration(p.camera)
    scene = build_scene(p.scene, p.seed)
    t_start, t_mid, t_end = frame_times(p)
    path = CameraPath(scene, p.trajectory, float(t_end[-1]), np.random.default_rng([p.seed, 1]))
    renderer = MeshRenderer(scene, calib, device, supersample=p.camera.supersample, shadows=p.scene.shadows)
    first, _ = renderer.render(path.c2w(t_mid[:1]))
    # one fixed exposure scale for the whole sequence: brightness constancy, no auto-exposure
    renderer.scale = p.camera.target_mean / max(float(first.mean()), 1e-6)
    return World(p, calib, scene, path, renderer, t_start, t_mid, t_end)


def _generate(params: SimParams, root: Path, device: torch.device, progress, name) -> Path:
    w = build_world(params, device)
    p, calib, scene, path, renderer = w.params, w.calib, w.scene, w.path, w.renderer
    t_start, t_mid, t_end = w.t_start, w.t_mid, w.t_end
    cam, ev = p.camera, p.events
    sensor_rng = np.random.default_rng([p.seed, 2])
    esim = EventSimulator(ev, cam.width, cam.height, device, np.random.default_rng([p.seed, 3]))
    noise_rng = np.random.default_rng([p.seed, 4])
    batch = max(1, RENDER_BATCH_BYTES // (cam.width * cam.height * 12))

    writer = SequenceWriter(root, calib, {}, events_format=ev.format, bit_depth=cam.bit_depth)
    events: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    subframes, blur, renders = [], [], 0
    preview_index = p.frames // 2
    for i in range(p.frames):
        pose = path.c2w(t_mid[i : i + 1])
        sharp, depth = renderer.render(pose)
        t_next = float(t_start[i + 1]) if i + 1 < p.frames else None
        times, n_exp, blur_px = _schedule(path, calib, depth[0].cpu().numpy(), pose[0], t_start[i], t_end[i], t_next, p)
        subframes.append(n_exp)
        blur.append(blur_px)
        renders += len(times)
        acc = torch.zeros((cam.height, cam.width, 3), dtype=torch.float64, device=device)
        step_events = []
        chunk_t0 = esim.last_t if esim.ref is not None else float(times[0])  # this frame's events: (t0, t1]
        for b0 in range(0, len(times), batch):
            chunk = times[b0 : b0 + batch]
            rgb, _ = renderer.render(path.c2w(chunk))
            n_in_exposure = max(0, min(len(chunk), n_exp - b0))
            acc += rgb[:n_in_exposure].double().sum(0)
            L = log_luminance(rgb, ev.log_eps)
            for j, t in enumerate(chunk):
                if esim.ref is None:
                    esim.reset(L[j], t)
                elif abs(t - esim.last_t) > SAME_TIME_S:  # exposure = 1/fps: it starts where the last ended
                    step_events.append(esim.step(L[j], t))
        events.append(_collect(step_events, esim, noise_rng, chunk_t0, esim.last_t))
        blurred = (acc / n_exp).float().clamp_(0.0, 1.0).cpu().numpy()
        if cam.noise:
            blurred = sensor_noise(blurred, cam, sensor_rng)
        sharp_img = sharp[0].clamp(0.0, 1.0).cpu().numpy()
        writer.add_frame(t_mid[i], t_start[i], t_end[i], blurred, sharp=sharp_img, depth=depth[0].cpu().numpy())
        if i == preview_index:
            preview = (blurred, sharp_img, t_start[i], t_end[i])
        if progress is not None:
            progress(i + 1, p.frames)

    pix = np.concatenate([e[0] for e in events])
    stream = EventStream(
        x=(pix % cam.width).astype(np.int32), y=(pix // cam.width).astype(np.int32),
        t=np.concatenate([e[1] for e in events]), p=np.concatenate([e[2] for e in events]),
        width=cam.width, height=cam.height,
    )
    writer.set_events(stream)
    writer.set_groundtruth(_groundtruth(path, p, t_start, t_mid, t_end))
    writer.meta = _meta(p, name, scene, renderer.scale, subframes, blur, renders, len(stream), device)
    out = writer.close()
    write_preview(out / "preview.png", preview[0], preview[1], stream.slice(preview[2], preview[3]))
    return out


def _collect(step_events, esim: EventSimulator, rng, t0: float, t1: float):
    """One frame's events, all in (t0, t1] (its renders' span), plus shot noise in the same span,
    sorted by time (ties: step, then pixel order). Spans of consecutive frames abut, so the
    concatenation over frames stays sorted."""
    if step_events:
        pix = torch.cat([s[0] for s in step_events]).cpu().numpy()
        t = torch.cat([s[1] for s in step_events]).cpu().numpy()
        pol = torch.cat([s[2] for s in step_events]).cpu().numpy()
    else:
        pix, t, pol = np.empty(0, np.int64), np.empty(0), np.empty(0, np.int8)
    n_pix, n_t, n_p = esim.noise_events(t0, t1, rng)
    pix, t, pol = np.concatenate([pix, n_pix]), np.concatenate([t, n_t]), np.concatenate([pol, n_p])
    order = np.argsort(t, kind="stable")
    return pix[order], t[order], pol[order]


def _groundtruth(path: CameraPath, p: SimParams, t_start, t_mid, t_end) -> Trajectory:
    """Poses on a regular grid plus every frame's start, middle and end of exposure."""
    grid = np.arange(0.0, float(t_end[-1]), 1.0 / p.gt_rate_hz)
    t = np.unique(np.concatenate([grid, t_start, t_mid, t_end]))
    t = t[np.concatenate([[True], np.diff(t) > 1e-9])]
    return Trajectory(t=t, c2w=path.c2w(t))


def _meta(p: SimParams, name, scene, scale, subframes, blur, renders, n_events, device) -> dict:
    ev = p.events
    return {
        "generator": "motiongs simulate",
        "name": name or f"{p.scene.name}_s{p.seed}",
        "seed": p.seed,
        "fps": p.camera.fps,
        "exposure_s": p.camera.exposure_s,
        "contrast_threshold": 0.5 * (ev.threshold_pos + ev.threshold_neg),
        "contrast_threshold_pos": ev.threshold_pos,
        "contrast_threshold_neg": ev.threshold_neg,
        "events_monochrome": True,
        "event_count": n_events,
        "image_noise": p.camera.noise,
        "exposure_scale": scale,
        "subframes_per_frame": [int(n) for n in subframes],
        # longest image path of a scene point during each exposure (bound from the sharp depth), pixels
        "blur_px_per_frame": [round(float(b), 2) for b in blur],
        "blur_px_mean": round(float(np.mean(blur)), 2),
        "renders": renders,
        "device": device.type,
        "scene_summary": scene.summary(),
        "params": params_to_dict(p),
    }
