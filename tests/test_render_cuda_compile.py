"""The rasterizer kernels compile for CUDA (sm_90 PTX through Warp's NVRTC), even on a machine without
a GPU: CUDA-only code paths (native snippets, shared-memory tiles) are checked in CPU-only CI too."""

import pytest
import warp as wp
from motiongs.kernels import binning, project, rasterize


@pytest.mark.parametrize("channels", [1, 4])
def test_kernels_compile_for_sm90(tmp_path, channels):
    if wp.config.mode == "debug":  # MOTIONGS_WARP_DEBUG=1: debug code spills to local memory by design
        pytest.skip("the no-local-memory check is for release builds")
    modules = [project, binning]
    for variant, block in (("simple", 0), ("tiled", 0), ("tiled", 32)):
        fwd, bwd, _ = rasterize.kernels(channels, variant, 16, block)
        modules += [fwd.module, bwd.module]
    for module in modules:
        files = wp.compile_aot_module(module, arch=90, module_dir=tmp_path, use_ptx=True)
        assert files and all(f.exists() and f.stat().st_size > 0 for f in files)
        assert ".local" not in files[0].read_text()  # no local-memory arrays (dynamic vector indexing)
