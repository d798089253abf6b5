# library (dense book shelves: strong high-frequency texture), hard knobs
inherit_from: hard.yaml
seed: 4
scene:
  name: library
