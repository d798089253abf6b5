"""Frame 0's depth correlation after tools/map_at_truth.py on tiny simulated scenes: the flat start, and the
sweep start with Rec. 601 and Rec. 709 grey. Usage (repository root): python luma_seeds.py FIRST LAST SIZE"""
import pathlib
import sys
import tempfile

import torch
import warp as wp

sys.path.insert(0, "tests")
from conftest import load_tool  # noqa: E402

from motiongs.cli import main as motiongs_main  # noqa: E402
from motiongs.data.sequence import read_sequence  # noqa: E402
from motiongs.events.loss import LUMA  # noqa: E402
from motiongs.slam import sweep  # noqa: E402
from motiongs.slam.config import load_config  # noqa: E402

wp.init()
tool = load_tool("map_at_truth")
device = torch.device("cpu")
SWEEP = ["start.sweep_frame=2", "start.sweep_min_score=0.3", "start.sweep_patch=5", "start.sweep_planes=24"]


def first_depth_corr(seq_dir, sets):
    cfg = load_config("ablation/a2.yaml", [*tool.AT_TRUTH, "mapping.final_refine_iters=5",
                                            "system.depth_input=false", *sets])
    result = tool.map_at_truth(read_sequence(seq_dir), cfg, device, [0, 2, 3], [1], iters=5, log=lambda m: None)
    return round(result["first_depth"]["corr"], 3)


for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    seq_dir = pathlib.Path(tempfile.mkdtemp()) / "seq"
    motiongs_main(["simulate", str(seq_dir), "--frames", "5", "--size", sys.argv[3], "--device", "cpu",
                   "--set", "scene.texture_size=16", "--seed", str(seed)])
    row = [seed, first_depth_corr(seq_dir, [])]
    for name, weights in (("601", (0.299, 0.587, 0.114)), ("709", LUMA)):
        sweep.MATCH_LUMA = weights  # sweep.grey reads it at each call
        row += [name, first_depth_corr(seq_dir, SWEEP)]
    print(*row, flush=True)
