# A0 baseline: MonoGS-like, one sharp pose per frame, blurred images only, no events
inherit_from: ../motiongs.yaml
method:
  blur_model: false
  event_loss: false
  spatial_modulation: false
  temporal_modulation: false
