# Follow-up — experienced users, PECAN vs APReL (SPEC §6). 10 participants, within subjects.
# Units: style_1 = maximum speed (km/h), style_2 = minimum distance to the other car (ft).
id: followup
title: "Follow-up: experienced users, PECAN vs APReL"
conditions: [pecan, aprel]
domain: driving
interfaces: {pecan: square, aprel: queries}
tasks: [highway, intersection]
# Four target styles per method, each to be reached in both tasks at once.
targets:
  - {task: null, count: 4, preview: false}
sampling:
  margin: 0.1
  min_distance_from_demos: 0.1
tolerance: [15.0, 5.0]
attempt_limit: 10         # at most ten clicks/queries per target
# Practice before each method's test block: free use with a practice target and no attempt
# limit, a visible countdown; it ends when the time is up or the experimenter skips it.
practice:
  minutes: 10
  skippable: true
aprel:
  query_task: highway
  acquisition: mutual_information
  # Reward features. "linear" (SPEC §5: w·(speed, gap)) can only ever show a corner of the style
  # grid as the learned behaviour, so interior targets would be unreachable by construction;
  # "quadratic" (w·(u, v, -u², -v²)) keeps a linear reward over known features whose optimum can
  # lie inside the grid. See study/preference.py.
  features: quadratic
questionnaire:
  pecan: [easy, intuitive, accurate, easy_without_visuals, prefer, learn]
  aprel: [easy, intuitive, accurate, easy_without_visuals, prefer, learn]
comments: true
final:
  preferred: true
  comments: true
# What participants read (study.protocols.consent). Replace every "FILL IN" before a real session:
# the console warns while one is left. Markdown is allowed in the texts.
consent:
  text: >-
    You are invited to take part in a study about teaching a simulated car how to drive. You will
    set the car's driving style (its speed and the gap it keeps to another car) with two
    different interfaces and answer short questionnaires. It takes about 60 minutes, with a practice period before each interface. Only a
    pseudonymous code is stored with your answers; no name or e-mail address. Taking part is
    voluntary: you may stop at any time without giving a reason.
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
  Thank you for taking part. The study compares two ways of personalising an autonomous car's
  driving style: one lets you pick a style directly in a square learned from demonstrations, the
  other learns your preference from comparisons between two behaviours. Your answers help us find
  out which one people can use more easily and more accurately. If you have questions, or wish
  your data to be withdrawn, please contact the investigator below and quote your participant code.
# Online panels (e.g. Prolific): a completion code shown on the last page and/or a URL the
# "Return to the panel" button opens, e.g. {code: C1A2B3, redirect_url: "https://app.prolific.com/submissions/complete?cc=C1A2B3"}.
completion: null
