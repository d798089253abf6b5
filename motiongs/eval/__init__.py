"""Evaluation: ATE (ate.py), PSNR/SSIM (image_metrics.py), LPIPS-Alex (lpips.py), the protocol of
DESIGN section 6 and rendering FPS (protocol.py), and `motiongs eval` (command.py).

Import the submodules directly; this package imports nothing so that `import motiongs.eval.ate` stays light.
"""
