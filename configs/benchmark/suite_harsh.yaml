# The suite's scenes under the harsher motion of office_harsh.yaml (harsh variants of suite_severe):
# the regime where the blur is the larger error (docs/results-log.md section 1, twenty-first session).
# Their speed changes from the first frame on (trajectory.speed_change; since the twenty-third session).
# `motiongs simulate OUT --suite --suite-list suite_harsh`. Scenes, seeds and noise as in suite_severe.
sequences:
  - office_harsh
  - living_harsh
  - bedroom_harsh
  - kitchen_harsh
  - library_harsh
  - studio_harsh
