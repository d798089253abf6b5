# The synthetic benchmark: `motiongs simulate OUT --suite` writes OUT/<name>/ for each entry
# (name = a YAML of this folder). Scene x trajectory x exposure x noise.
sequences:
  - office_hard
  - living_lowlight
  - bedroom_easy
  - kitchen_fast
  - library_hard
  - studio_medium
