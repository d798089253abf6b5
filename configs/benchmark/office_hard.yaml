# office, fast handheld walk with aggressive bursts, long exposure, low light
inherit_from: hard.yaml
seed: 0
scene:
  name: office
