# A3 spatial modulation only: A2 + event-aligned 2D kernel prior and L_shape, fixed sample count
inherit_from: ../motiongs.yaml
method:
  blur_model: true
  event_loss: true
  spatial_modulation: true
  temporal_modulation: false
