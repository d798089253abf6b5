# A5 full system: A2 + spatial and temporal modulation
inherit_from: ../motiongs.yaml
method:
  blur_model: true
  event_loss: true
  spatial_modulation: true
  temporal_modulation: true
