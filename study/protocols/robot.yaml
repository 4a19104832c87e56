# Study 1 — robot arm, PECAN vs SeGMA (SPEC §6). 14 participants, within subjects.
# Units: robot styles are the distance the arm keeps from the user, in cm.
id: robot
title: "Study 1: robot arm, PECAN vs SeGMA"
conditions: [pecan, segma]
domain: robot
# interface per method: slider (1D canonical space), square (2D canonical space) or queries (APReL)
interfaces: {pecan: slider, segma: slider}
tasks: [handover_plate, place_cup, pour_coffee]
# Targets, in this fixed order. `preview` says whether the simulation preview button is enabled.
targets:
  - {task: handover_plate, count: 1, preview: true}
  - {task: place_cup, count: 1, preview: true}
  - {task: pour_coffee, count: 2, preview: false}
sampling:
  # uniform within the task's style range (study.envs.robot.style_range), shrunk by `margin`
  # (fraction of the range at each end), at least `min_distance_from_demos` (style units, cm)
  # away from every training demo's style; seeded by (participant seed, method, block kind).
  margin: 0.1
  min_distance_from_demos: 3.0
tolerance: [3.0]          # success: |achieved - target| <= 3 cm
attempt_limit: 3          # real executions per target; previews are not limited
practice: null
questionnaire:
  pecan: [easy, intuitive, accurate, easy_without_visuals, prefer]
  segma: [easy, intuitive, accurate, easy_without_visuals, prefer]
comments: true            # an open-ended comment box after each method's questionnaire
final:
  preferred: true         # "which interface did you prefer?" (method ids are never shown)
  comments: true
