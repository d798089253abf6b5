# kitchen under severe blur, clean images (as kitchen_fast)
inherit_from: severe.yaml
seed: 3
scene:
  name: kitchen
