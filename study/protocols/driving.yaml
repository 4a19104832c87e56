# Study 2 — driving, PECAN vs APReL (SPEC §6). 10 participants, within subjects.
# Units: style_1 = maximum speed (km/h), style_2 = minimum distance to the other car (ft).
id: driving
title: "Study 2: driving, PECAN vs APReL"
conditions: [pecan, aprel]
domain: driving
interfaces: {pecan: square, aprel: queries}
tasks: [highway, intersection]
# One random target style, to be reached in both tasks at once (task: null).
targets:
  - {task: null, count: 1, preview: false}
sampling:
  # uniform over the style box (40–100 km/h × 10–30 ft) shrunk by `margin` at each end, at least
  # `min_distance_from_demos` (Euclidean, in units of each range: speed/60, gap/20) from every
  # training demo's commanded style; seeded by (participant seed, method, block kind).
  margin: 0.1
  min_distance_from_demos: 0.1
tolerance: [15.0, 5.0]    # ±15 km/h and ±5 ft, in every task
# The paper had no limit in Study 2; a generous cap of 30 clicks/queries keeps a session finite.
attempt_limit: 30
practice: null
aprel:
  query_task: highway     # the task whose two trajectories a query shows side by side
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
