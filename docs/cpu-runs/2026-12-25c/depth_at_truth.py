"""map_at_truth with the monocular start (system.depth_input=false): can the BA learn frame 0's depth
when every keyframe pose is true? Frame 0's rendered depth against the truth after the run.

    python docs/cpu-runs/2026-12-25c/depth_at_truth.py SEQ CONFIG ITERS mono|truth [KEY=VALUE ...]

(tools/map_at_truth.py now prints the same agreement, at the true mid-exposure pose.)"""

import sys

import cv2
import numpy as np
import torch

sys.path.insert(0, "tools")
from map_at_truth import AT_TRUTH, as_rendered, map_at_truth, true_viewmats  # noqa: E402
from two_view_depth import agreement  # noqa: E402

from motiongs import warp_bridge  # noqa: E402
from motiongs.data.sequence import load_frame_depth, read_sequence  # noqa: E402
from motiongs.slam import exposure  # noqa: E402
from motiongs.slam.config import load_config  # noqa: E402

warp_bridge.init()
seqp, config, iters, mono = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "mono"
extra = sys.argv[5:]
seq = read_sequence(seqp)
sets = ["system.downscale=2", "blur.n0=5", *(["system.depth_input=false"] if mono else []), *extra]
cfg = load_config(config, [*AT_TRUTH, *sets])
res = map_at_truth(seq, cfg, torch.device("cpu"), [0, 3, 6, 9, 12, 14], [1, 4, 7, 10, 13], iters, log=lambda m: None)
s = cfg.system.downscale
W, H = seq.calib.width // s, seq.calib.height // s
K = torch.tensor(seq.calib.K, dtype=torch.float32) * torch.tensor([1 / s, 1 / s, 1.0])[:, None]
vs, ve = as_rendered(cfg, seq, 0, *true_viewmats(seq, 0))  # frame 0's true exposure start (A1)
d, a, _ = exposure.render_sharp(res["map"], vs, K, W, H, cfg, render_mode="ED")
d, a = d[..., 0].detach().numpy(), a[..., 0].detach().numpy()
zt = cv2.resize(load_frame_depth(seq, seq.frames[0]), (W, H), interpolation=cv2.INTER_NEAREST)
m = (a > 0.95) & (zt > 0)
ag = agreement(d[m], zt[m])
print(seqp.split("/")[-1], config, iters, "mono" if mono else "truth-seeded", extra, f"PSNR {res['mean']:.2f}",
      f"covered {m.mean():.2f}", {k: round(v, 3) for k, v in ag.items()},
      f"median {np.median(d[m]):.3f} true {np.median(zt[m]):.3f}", f"{res['seconds']:.0f} s", flush=True)
