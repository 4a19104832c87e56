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
