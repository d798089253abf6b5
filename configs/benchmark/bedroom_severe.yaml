# bedroom under severe blur, clean images
inherit_from: severe.yaml
seed: 2
scene:
  name: bedroom
