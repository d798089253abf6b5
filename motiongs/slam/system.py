"""The SLAM system: the tracking front-end and the mapping back-end over one sequence.

Sequential mode (``system.sequential``, deterministic, for tests) tracks a frame, and when it becomes a
keyframe inserts it and runs the window BA before the next frame. Concurrent mode runs the back-end in
a thread fed by a keyframe queue; the front-end tracks against a snapshot of the map taken under the
mapper's lock at each frame, so both share the device. ``track_only`` localises against a frozen map.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import torch

from motiongs import lie
from motiongs.data.sequence import load_frame_depth, load_frame_image, load_sharp_image
from motiongs.data.types import Sequence
from motiongs.errors import DataError
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure, sweep
from motiongs.slam.config import Config
from motiongs.slam.finite import NonFiniteGuard
from motiongs.slam.keyframes import is_new_keyframe
from motiongs.slam.mapper import Mapper
from motiongs.slam.tracker import Tracker, TrackResult, predict

CHECKPOINT = "checkpoint.pt"


@dataclass
class FrameRecord:
    """Per-frame outcome, kept for outputs and metrics."""

    viewmat_start: torch.Tensor  # [4, 4]
    viewmat_end: torch.Tensor  # [4, 4]
    brightness: torch.Tensor  # [2]
    loss: float = 0.0
    inlier_ratio: float = 1.0
    coverage: float = 1.0  # share of the informative pixels the map covers (TrackResult.coverage)
    iters: int = 0
    failed: bool = False
    n_samples: int = 1
    keyframe: bool = False
    bend: torch.Tensor | None = None  # [6] the exposure path's bend (blur.motion_model "quadratic")

    @classmethod
    def tracked(cls, res: TrackResult) -> FrameRecord:
        return cls(res.viewmat_start, res.viewmat_end, res.brightness, res.loss, res.inlier_ratio, res.coverage,
                   res.iters, res.failed, res.n_samples, bend=res.bend)

    @property
    def mid(self) -> torch.Tensor:
        """[4, 4] world-to-camera at mid-exposure (`exposure.mid_pose`)."""
        return exposure.mid_pose(self.viewmat_start, self.viewmat_end, self.bend)


@dataclass
class RunState:
    records: dict[int, FrameRecord] = field(default_factory=dict)
    keyframes: list[int] = field(default_factory=list)  # frame indices
    seconds: float = 0.0
    retracked: list[int] | None = None  # frames whose poses tracking.final_retrack changed (None: not run)
    start_sweep: dict | None = None  # what StartConfig's sweep did (None: not run)


class SLAM:
    def __init__(self, seq: Sequence, cfg: Config, device: torch.device, progress=None):
        self.seq, self.cfg, self.device, self.progress = seq, cfg, device, progress
        c = seq.calib
        self.full_size = (c.width, c.height)
        self.K_full = torch.tensor(c.K, dtype=torch.float32, device=device)  # [3, 3] of the sequence
        s = cfg.system.downscale
        self.width, self.height = max(1, c.width // s), max(1, c.height // s)
        # the working resolution: pixel coordinates scale with the image (pixel centres stay at +0.5)
        scale = torch.tensor([self.width / c.width, self.height / c.height, 1.0], device=device)
        self.K = self.K_full * scale[:, None]  # [3, 3]
        if "contrast_threshold" in seq.meta:  # the sensor's own threshold beats the config's fallback
            cfg.events.contrast_threshold = float(seq.meta["contrast_threshold"])
        self.gen = torch.Generator().manual_seed(cfg.system.seed)
        self.tracker = Tracker(cfg, self.K, self.width, self.height)
        self.mapper = Mapper(cfg, self.K, self.width, self.height, self.gen)
        self.state = RunState()
        n = len(seq.frames)
        self.n_frames = min(n, cfg.system.max_frames) if cfg.system.max_frames > 0 else n
        if cfg.system.input == "sharp" and any(f.sharp_path is None for f in seq.frames[: self.n_frames]):
            raise DataError(seq.root, "system.input=sharp needs the sharp ground-truth images (sharp.txt)")
        if cfg.system.depth_input and any(f.depth_path is None for f in seq.frames[: self.n_frames]):
            raise DataError(seq.root, "system.depth_input needs a depth map for every frame (depth/<image>.npy|png)")
        if cfg.system.init_depth_input and seq.frames[0].depth_path is None:
            raise DataError(seq.root, "system.init_depth_input needs the first frame's depth map "
                                      "(depth/<image>.npy|png)")
        if cfg.start.sweep_frame >= self.n_frames:
            raise DataError(seq.root, f"start.sweep_frame {cfg.start.sweep_frame} is not a frame of this run "
                                      f"(frames 0..{self.n_frames - 1}); give one inside it, or 0 for no sweep")
        if cfg.method.uses_events and seq.events is None:
            raise DataError(seq.root, "this config uses events (method.event_loss) but the sequence has none; "
                                      "run with --config ablation/a1.yaml (or a0) for frames only")
        self._events = seq.events
        if cfg.method.uses_events and s > 1:
            self._events = seq.events.downscaled(s, self.width, self.height)

    # ------------------------------------------------------------------ inputs
    def image(self, i: int) -> torch.Tensor:  # [H, W, 3]
        f = self.seq.frames[i]
        img = load_sharp_image(self.seq, f) if self.cfg.system.input == "sharp" else load_frame_image(self.seq, f)
        if img.shape[:2] != (self.height, self.width):
            img = cv2.resize(img, (self.width, self.height), interpolation=cv2.INTER_AREA)
        return torch.from_numpy(np.ascontiguousarray(img)).float().to(self.device)

    def depth(self, i: int, first: bool = False) -> torch.Tensor | None:  # [H, W] metres, or None in monocular mode
        """Frame i's depth map at the working resolution where the map takes depths: every keyframe with
        system.depth_input, the first (``first``) with system.init_depth_input."""
        if not (self.cfg.system.depth_input or (first and self.cfg.system.init_depth_input)):
            return None
        return self.depth_map(i)

    def depth_map(self, i: int) -> torch.Tensor | None:  # [H, W] metres
        """Frame i's depth map (the sequence's depth/) at the working resolution; None where it has none."""
        d = load_frame_depth(self.seq, self.seq.frames[i])
        if d is None:
            return None
        if d.shape != (self.height, self.width):  # nearest: averaging would invent depths across edges
            d = cv2.resize(d, (self.width, self.height), interpolation=cv2.INTER_NEAREST)
        return torch.from_numpy(np.ascontiguousarray(d)).float().to(self.device)

    def events(self, i: int):
        if not self.cfg.method.uses_events:
            return None
        f = self.seq.frames[i]
        return self._events.slice(f.t_start, f.t_end)

    # ------------------------------------------------------------------ the run
    def run(self, checkpoint_dir: Path | None = None, resume: bool = False) -> RunState:
        cfg = self.cfg
        start = 0
        if resume and checkpoint_dir is not None and (checkpoint_dir / CHECKPOINT).is_file():
            start = self._load_checkpoint(checkpoint_dir / CHECKPOINT)
        backend = None if cfg.system.sequential else Backend(self.mapper, cfg.mapping.iters)
        if backend is not None:
            backend.start()
        t0 = time.perf_counter() - self.state.seconds
        try:
            for i in range(start, self.n_frames):
                self._step(i, backend)
                self.state.seconds = time.perf_counter() - t0
                if self.progress is not None:
                    self.progress.update(self, i)
                every = cfg.system.checkpoint_every
                if checkpoint_dir is not None and every > 0 and (i + 1) % every == 0 and i + 1 < self.n_frames:
                    if backend is not None:
                        backend.drain()
                    self._save_checkpoint(checkpoint_dir / CHECKPOINT, i + 1)
        finally:
            if backend is not None:
                backend.stop()
        if cfg.mapping.final_ba_iters > 0:
            if self.progress is not None:
                self.progress.message("bundle adjustment over every keyframe")
            self._global_ba(cfg.mapping.final_ba_iters)
        if self.progress is not None:
            self.progress.message("final refinement")
        self.mapper.final_refine(cfg.mapping.final_refine_iters)
        self._sync_keyframe_poses()
        if cfg.tracking.final_retrack:
            if self.progress is not None:
                self.progress.message("tracking the frames again against the final map")
            self.state.retracked = retrack(self, self.mapper.snapshot())
        self.state.seconds = time.perf_counter() - t0
        return self.state

    def _step(self, i: int, backend) -> None:
        f = self.seq.frames[i]
        image, events = self.image(i), self.events(i)
        if i == 0 and not self.mapper.keyframes:
            eye = torch.eye(4, device=exposure.POSE_DEVICE)
            self.mapper.initialise(i, image, events, f.t_start, f.t_end, eye, depth=self.depth(i, first=True))
            self._last_kf_visible = self.mapper.keyframes[0].visible
            self.state.records[i] = FrameRecord(eye, eye, torch.zeros(2, device=self.device), keyframe=True)
            self.state.keyframes.append(i)
            return
        self._sync_keyframe_poses()
        res = self._track(i, image, events, self.mapper.snapshot())
        if i == self.cfg.start.sweep_frame:
            again = self._sweep_start(i, backend)  # frame i tracked again between two sweep rounds, or None
            res = res if again is None else again
        last = self.state.keyframes[-1]
        kf_record = self.state.records[last]
        mid, kf_mid = exposure.mid_pose(res.viewmat_start, res.viewmat_end, res.bend), kf_record.mid
        # a flagged frame may still become a keyframe: refusing it would freeze the map exactly where it
        # is too poor to track against (relocalisation is the robustness layer's job)
        if is_new_keyframe(res.visible, self._last_kf_visible, _distance(mid, kf_mid), res.mean_depth,
                           self.cfg.keyframes, _angle_deg(mid, kf_mid), i - last, res.coverage,
                           is_last=i == self.n_frames - 1):
            self.state.records[i].keyframe = True
            self.state.keyframes.append(i)
            self._last_kf_visible = res.visible
            job = (i, image, events, f.t_start, f.t_end, res.viewmat_start, res.viewmat_end, res.brightness,
                   res.visible, self.depth(i), res.bend)
            m = self.cfg.mapping
            bootstrap = len(self.state.keyframes) - 1 <= m.bootstrap_keyframes
            iters, poses = (m.bootstrap_iters, m.bootstrap_poses) if bootstrap else (m.iters, True)
            if backend is None:
                self.mapper.add_keyframe(*job)
                self.mapper.optimise(iters, poses=poses)
            else:
                backend.submit(job, iters, poses)
        elif self.cfg.mapping.iters_per_frame > 0:
            if backend is None:
                self.mapper.optimise(self.cfg.mapping.iters_per_frame)
            else:
                backend.submit(None, self.cfg.mapping.iters_per_frame)

    def _sweep_start(self, n: int, backend) -> TrackResult | None:
        """`StartConfig`: frame 0's depth by a plane sweep against frames 1..n at their tracked mid poses, and
        the map's Gaussians moved to it along frame 0's rays. Returns frame n's result where a later round
        tracked it again (None: its first tracking stands)."""
        if backend is not None:
            backend.drain()  # the window BA must not move the map under the move
        self._sync_keyframe_poses()
        ref_pose = self.state.records[0].mid.double()
        to_ref = torch.linalg.inv(ref_pose)
        greys = [sweep.grey(self.image(j)) for j in range(n + 1)]  # read once: only the poses change by round
        rounds, retracked, last = [], [], None
        for r in range(self.cfg.start.sweep_rounds):
            if r > 0:
                changed = self._track_start_again(n)
                retracked.append(sorted(changed))
                last = changed.get(n, last)
            sources = [(greys[j], self.state.records[j].mid.double() @ to_ref) for j in range(1, n + 1)]
            depth, found = sweep.start_depth(self.cfg.start, self.cfg.mapping.init_depth_mean, greys[0], sources,
                                             self.K)
            if depth is None:
                if self.progress is not None:
                    self.progress.message(f"start: no reliable depth from frames 1..{n}; the map stays as it is")
                break
            moved = self.mapper.restructure(ref_pose.float(), depth.float(), self.cfg.start.sweep_keep_scale)
            rounds.append({**found, "moved": moved, "median_depth": float(depth.median())})
            if self.progress is not None:
                self.progress.message(f"start: frame 0's depth from frames 1..{n} ({found['reliable']:.0%} of its "
                                      f"pixels{', one plane' if found['plane'] else ''}), {moved} Gaussians moved")
        if rounds:
            self.state.start_sweep = {"frame": n, **rounds[-1]}
            if self.cfg.start.sweep_rounds > 1:
                self.state.start_sweep.update(rounds=rounds, retracked=retracked)
        return last

    def _track_start_again(self, n: int) -> dict[int, TrackResult]:
        """`StartConfig.sweep_rounds`: frames 1..n tracked again against the map as the sweep left it; a
        keyframe's new poses replace its BA poses. Returns the new results of the frames whose poses changed."""
        gmap, changed = self.mapper.snapshot(), {}
        for i in range(1, n + 1):
            res = track_again(self, self.tracker, gmap, i)
            if res is None:
                continue
            changed[i] = res
            if self.state.records[i].keyframe:
                with self.mapper.lock:
                    kf = next(k for k in self.mapper.keyframes if k.frame_index == i)
                    kf.set_pose(res.viewmat_start, res.viewmat_end, res.bend)
        return changed

    def _track(self, i: int, image, events, gmap: GaussianMap) -> TrackResult:
        f = self.seq.frames[i]
        prev = [(r.viewmat_start, r.viewmat_end, self.seq.frames[j].t_start, self.seq.frames[j].t_end, r.bend)
                for j, r in sorted(self.state.records.items())[-2:]]
        blur_model = self.cfg.method.blur_model
        if self.cfg.tracking.constant_velocity:
            init_s, init_e = predict(prev, f.t_start, f.t_end, blur_model)
        else:
            init_s, init_e = prev[-1][0], prev[-1][1]
        brightness = self.state.records[max(self.state.records)].brightness
        res = self.tracker.track(gmap, image, init_s, init_e, events, f.t_start, f.t_end, brightness)
        self.state.records[i] = FrameRecord.tracked(res)
        return res

    def _global_ba(self, iters: int) -> None:
        """`Mapper.global_ba`, then each non-keyframe carried along with the keyframes around it: each
        keyframe's move is the right factor M = V_old^-1 V_new of its mid pose (world-to-camera), and a frame
        between keyframes a and b takes the SE(3) interpolation of M_a and M_b at its place in time (after
        the last keyframe, M of the last), so the final retrack, if any, starts where the corrected
        keyframes put it. (A frame carried by one keyframe's move alone would keep the old scale between
        keyframes far apart.)"""
        self._sync_keyframe_poses()
        kfs = sorted(self.state.keyframes)
        before = {k: self.state.records[k].mid.double() for k in kfs}
        self.mapper.global_ba(iters)
        self._sync_keyframe_poses()
        move = {k: torch.linalg.inv(before[k]) @ self.state.records[k].mid.double() for k in kfs}
        t = [self.seq.frames[k].t for k in kfs]
        for i, rec in self.state.records.items():
            if rec.keyframe:
                continue
            j = int(np.searchsorted(t, self.seq.frames[i].t)) - 1  # the keyframe before frame i
            m = move[kfs[j]]
            if j + 1 < len(kfs):
                u = (self.seq.frames[i].t - t[j]) / (t[j + 1] - t[j])
                m = lie.interpolate(m, move[kfs[j + 1]], u)
            m = m.to(rec.viewmat_start)
            rec.viewmat_start, rec.viewmat_end = rec.viewmat_start @ m, rec.viewmat_end @ m

    def _sync_keyframe_poses(self) -> None:
        """Keyframe poses and affine brightness refined by the window BA replace their tracked estimates."""
        with self.mapper.lock:
            for kf in self.mapper.keyframes:
                rec = self.state.records.get(kf.frame_index)
                if rec is not None:
                    rec.viewmat_start, rec.viewmat_end, rec.bend = (
                        None if v is None else v.detach().clone() for v in kf.exposure_pose(self.cfg))
                    rec.brightness = kf.brightness.detach().clone()

    def non_finite_counts(self) -> dict[str, int]:
        """Gradient entries the run's guards zeroed (`finite.NonFiniteGuard`), by what they belonged to;
        empty when none was needed."""
        return {**self.tracker.guard.counts(), **self.mapper.guard.counts()}

    # ------------------------------------------------------------------ checkpoints
    def _save_checkpoint(self, path: Path, next_frame: int) -> None:
        self._sync_keyframe_poses()
        state = {
            "next_frame": next_frame, "mapper": self.mapper.state_dict(), "seconds": self.state.seconds,
            "keyframes": list(self.state.keyframes), "generator": self.gen.get_state(),
            "tracker_non_finite": self.tracker.guard.counts(), "start_sweep": self.state.start_sweep,
            "records": {i: {**r.__dict__, "viewmat_start": r.viewmat_start.cpu(), "viewmat_end": r.viewmat_end.cpu(),
                            "brightness": r.brightness.cpu(), "bend": None if r.bend is None else r.bend.cpu()}
                        for i, r in self.state.records.items()},
        }
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        tmp.replace(path)  # atomic: an interrupted save leaves the previous checkpoint intact

    def _load_checkpoint(self, path: Path) -> int:
        try:
            state = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as e:  # torch raises several types for damaged files
            raise DataError(path, f"checkpoint is unreadable ({e}); delete it to start afresh") from None
        dev = self.device
        self.gen.set_state(state["generator"])
        self.mapper.load_state_dict(state["mapper"], lambda i: (self.image(i), self.events(i)))
        self.tracker.guard = NonFiniteGuard(state.get("tracker_non_finite"))  # absent before the fifty-second session
        self.state.keyframes = list(state["keyframes"])
        self.state.seconds = float(state["seconds"])
        self.state.start_sweep = state.get("start_sweep")  # absent before the fifty-fourth session
        self._last_kf_visible = self.mapper.keyframes[-1].visible
        self.state.records = {
            int(i): FrameRecord(**{**r, "viewmat_start": r["viewmat_start"].to(exposure.POSE_DEVICE),
                                   "viewmat_end": r["viewmat_end"].to(exposure.POSE_DEVICE),
                                   "brightness": r["brightness"].to(dev),
                                   "bend": None if r.get("bend") is None else r["bend"].to(exposure.POSE_DEVICE)})
            for i, r in state["records"].items()}
        return int(state["next_frame"])


def track_only(seq: Sequence, cfg: Config, gmap: GaussianMap, device: torch.device, progress=None,
               first_pose: tuple[torch.Tensor, torch.Tensor] | None = None) -> RunState:
    """Localise every frame against a frozen map (``motiongs track``); frame 0 starts at ``first_pose``
    (world-to-camera [4, 4] at its exposure start and end), by default the identity (the pose the map's
    first keyframe had)."""
    slam = SLAM(seq, cfg, device, progress)
    frozen = gmap.detached()
    eye = torch.eye(4, device=exposure.POSE_DEVICE)
    start, end = first_pose if first_pose is not None else (eye, eye)
    t0 = time.perf_counter()
    for i in range(slam.n_frames):
        image, events = slam.image(i), slam.events(i)
        if i == 0:
            f = seq.frames[0]
            res = slam.tracker.track(frozen, image, start, end, events, f.t_start, f.t_end)
            slam.state.records[0] = FrameRecord.tracked(res)
        else:
            slam._track(i, image, events, frozen)
        slam.state.seconds = time.perf_counter() - t0
        if progress is not None:
            progress.update(slam, i, n_gaussians=len(frozen))
    slam.mapper.gmap = frozen
    return slam.state


def retrack(slam: SLAM, gmap: GaussianMap) -> list[int]:
    """Every non-keyframe of ``slam.state`` tracked again against ``gmap`` (the final map; tracking.
    final_retrack), starting from its own tracked poses and bend; a frame keeps the new poses where they
    lower its tracking loss against that map (a poor start must not make it worse). Returns the frames
    whose poses changed. With tracking.retrack_event_loss the tracker has lambda_evt L_LI in its loss
    (both scores) where loss.event_in_tracking kept it out of the first tracking; with tracking.
    final_retrack_keyframes the keyframes are tracked again too, from their BA poses (still keyframes)."""
    tracker, cfg = slam.tracker, slam.cfg
    if cfg.tracking.retrack_event_loss and cfg.method.uses_events and not cfg.loss.event_in_tracking:
        tracker = Tracker(replace(cfg, loss=replace(cfg.loss, event_in_tracking=True)), slam.K, slam.width,
                          slam.height, guard=slam.tracker.guard)
    frames = [i for i, rec in sorted(slam.state.records.items())
              if cfg.tracking.final_retrack_keyframes or not rec.keyframe]
    return [i for i in frames if track_again(slam, tracker, gmap, i) is not None]


def track_again(slam: SLAM, tracker: Tracker, gmap: GaussianMap, i: int) -> TrackResult | None:
    """Frame i tracked again against ``gmap`` from its recorded poses and bend (a keyframe's: the BA's,
    synced before); its record takes the new poses only where they lower its tracking loss against that map
    (a poor start must not make it worse). Returns the new result, or None where the old poses stay."""
    rec, f = slam.state.records[i], slam.seq.frames[i]
    args = (gmap, slam.image(i), rec.viewmat_start, rec.viewmat_end, slam.events(i), f.t_start, f.t_end,
            rec.brightness)  # a keyframe's: the BA's (a, b)
    before = tracker.track(*args, init_bend=rec.bend, iters=0)  # the kept poses' loss on this map
    after = tracker.track(*args, init_bend=rec.bend)
    if not after.loss < before.loss:
        return None
    slam.state.records[i] = replace(FrameRecord.tracked(after), keyframe=rec.keyframe)
    return after


class Backend(threading.Thread):
    """The mapping thread: inserts queued keyframes and runs the window BA after each."""

    def __init__(self, mapper: Mapper, iters: int):
        super().__init__(daemon=True, name="motiongs-mapper")
        self.mapper, self.iters = mapper, iters
        self.jobs: queue.Queue = queue.Queue()
        self.error: BaseException | None = None

    def submit(self, job, iters: int | None = None, poses: bool = True) -> None:
        """Queue a keyframe (then ``self.iters`` BA iterations; ``poses`` False holds the window's poses in
        them), or with job None just ``iters`` of them."""
        self._check()
        self.jobs.put((job, self.iters if iters is None else iters, poses))

    def drain(self) -> None:
        self.jobs.join()
        self._check()

    def stop(self) -> None:
        self.jobs.put(None)
        self.join()
        self._check()

    def _check(self) -> None:
        if self.error is not None:
            raise self.error

    def run(self) -> None:
        while True:
            job = self.jobs.get()
            try:
                if job is None:
                    return
                keyframe, iters, poses = job
                if self.error is None:
                    if keyframe is not None:
                        self.mapper.add_keyframe(*keyframe)
                    self.mapper.optimise(iters, poses=poses)
            except BaseException as e:  # handed to the front-end, which re-raises it
                self.error = e
            finally:
                self.jobs.task_done()


def _distance(a: torch.Tensor, b: torch.Tensor) -> float:
    """Distance between the camera centres of two viewmats [4, 4]."""
    return float((lie.se3_inverse(a)[:3, 3] - lie.se3_inverse(b)[:3, 3]).norm())


def _angle_deg(a: torch.Tensor, b: torch.Tensor) -> float:
    """Rotation angle between the orientations of two viewmats [4, 4], in degrees."""
    return float(torch.rad2deg(lie.so3_log(a[:3, :3] @ b[:3, :3].T).norm()))
