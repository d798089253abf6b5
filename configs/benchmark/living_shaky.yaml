# living_harsh with a fast handheld shake (1.5 degrees, sines around 8 Hz): an exposure of 1/20 s spans
# most of a shake cycle, so the rotation blurs nearly every frame, not only the turns. On living_harsh
# the blurred input's PSNR swings 22-33 dB over the first 30 frames, so a protocol that scores every
# frame mostly scores frames where the map, not the blur, is the larger error (docs/results.md
# section 6, twenty-ninth session, item c).
inherit_from: living_harsh.yaml
trajectory:
  shake_deg: 1.5
  shake_hz: 8.0
