# A1 blur model only: exposure integral over (T_start, T_end), no events
inherit_from: ../motiongs.yaml
method:
  blur_model: true
  event_loss: false
  spatial_modulation: false
  temporal_modulation: false
