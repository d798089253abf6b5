import sys, tempfile, pathlib, torch
sys.path.insert(0, "tests")
from conftest import load_tool
from motiongs.cli import main as mg
from motiongs.data.sequence import read_sequence
from motiongs.slam.config import load_config
from motiongs.events.loss import luminance
import warp as wp
wp.init()
tool = load_tool("map_at_truth")
dev = torch.device("cpu")
def r601(img): return img[..., 0] * 0.299 + img[..., 1] * 0.587 + img[..., 2] * 0.114
for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    d = pathlib.Path(tempfile.mkdtemp()) / "seq"
    mg(["simulate", str(d), "--frames", "5", "--size", sys.argv[3], "--device", "cpu", "--set", "scene.texture_size=16", "--seed", str(seed)])
    base = [*tool.AT_TRUTH, "mapping.final_refine_iters=5", "system.depth_input=false"]
    flat = tool.map_at_truth(read_sequence(d), load_config("ablation/a2.yaml", base), dev, [0, 2, 3], [1], iters=5, log=lambda m: None)["first_depth"]
    row = [seed, round(flat["corr"], 3)]
    for name, f in (("601", r601), ("709", luminance)):
        tool.luminance = f
        sw = tool.map_at_truth(read_sequence(d), load_config("ablation/a2.yaml", base + ["start.sweep_frame=2", "start.sweep_min_score=0.3", "start.sweep_patch=5", "start.sweep_planes=24"]), dev, [0, 2, 3], [1], iters=5, log=lambda m: None)["first_depth"]
        row += [name, round(sw["corr"], 3)]
    print(*row, flush=True)
