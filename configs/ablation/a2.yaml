# A2 event association: A1 + events through L_LI, no kernel modulation
inherit_from: ../motiongs.yaml
method:
  blur_model: true
  event_loss: true
  spatial_modulation: false
  temporal_modulation: false
