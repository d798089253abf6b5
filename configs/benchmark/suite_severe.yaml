# The suite's scenes under persistent severe blur (severe.yaml): `motiongs simulate OUT --suite
# --suite-list suite_severe`. Scenes, seeds and low-light noise as in suite.yaml.
sequences:
  - office_severe
  - living_severe
  - bedroom_severe
  - kitchen_severe
  - library_severe
  - studio_severe
