"""tools/run_suite.py: the paper's targets are computed on the sequences where both A0 and A5 finished."""

from conftest import load_tool


def _tool():
    return load_tool("run_suite")


def test_targets_use_matched_sequences_only():
    tool = _tool()
    finished = {
        "A0": {"a": {"ate_rmse_cm": 2.0, "psnr": 20.0}, "b": {"ate_rmse_cm": 10.0, "psnr": 25.0},
               "c": {"ate_rmse_cm": 1.0, "psnr": 30.0}},
        # c is missing for A5; b has no keyframe ATE (too few keyframes) but a PSNR
        "A5": {"a": {"ate_rmse_cm": 1.0, "psnr": 26.0}, "b": {"ate_rmse_cm": None, "psnr": 27.0}},
    }
    text = "\n".join(tool.target_lines(finished))
    assert "50.0 % (mean 1.00 vs 2.00 cm on a)" in text  # only a has both ATEs
    assert "+4.00 dB (mean over a, b)" in text  # (6 + 2) / 2; c does not count
    assert "no sequence" in "\n".join(tool.target_lines({"A0": {"a": {}}, "A5": {"b": {}}}))
