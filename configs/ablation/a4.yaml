# A4 temporal modulation only: A2 + adaptive sample count (eq. 8), kernel untouched
inherit_from: ../motiongs.yaml
method:
  blur_model: true
  event_loss: true
  spatial_modulation: false
  temporal_modulation: true
