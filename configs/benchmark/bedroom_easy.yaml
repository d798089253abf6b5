# bedroom, slow motion, short exposure, clean: the sanity check of the suite
inherit_from: easy.yaml
seed: 2
frames: 150
scene:
  name: bedroom
