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
# What participants read (study.protocols.consent). Replace every "FILL IN" before a real session:
# the console warns while one is left. Markdown is allowed in the texts.
consent:
  text: >-
    You are invited to take part in a study about teaching a robot arm how to behave. You will
    set how far a robot arm keeps from you while it hands over a plate, places a cup and pours
    coffee, with two different interfaces, and answer short questionnaires. It takes about
    30–45 minutes. Only a pseudonymous code is stored with your answers; no name or e-mail
    address. Taking part is voluntary: you may stop at any time without giving a reason.
  investigator:                 # who participants can contact about the study
    name: "FILL IN: name of the principal investigator"
    email: "FILL IN: investigator's e-mail address"
  ethics_board:                 # the board that approved the study, with its approval number
    name: "FILL IN: name of the ethics board (IRB)"
    approval: "FILL IN: approval number"
    email: "FILL IN: the board's e-mail address"
  decline_text: >-
    You chose not to take part. Nothing more will be recorded about you. Thank you for your time;
    you can close this page.
debrief: >-
  Thank you for taking part. The study compares two ways of personalising a robot's behaviour:
  both interfaces you used map one control to the robot's distance from you, learned from
  demonstrations in different ways. Your answers help us find out which one people can use more
  easily and more accurately. If you have questions, or wish your data to be withdrawn, please
  contact the investigator below and quote your participant code.
# Online panels (e.g. Prolific): a completion code shown on the last page and/or a URL the
# "Return to the panel" button opens, e.g. {code: C1A2B3, redirect_url: "https://app.prolific.com/submissions/complete?cc=C1A2B3"}.
completion: null
