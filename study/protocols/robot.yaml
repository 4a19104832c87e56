# Study 1 — robot arm, PECAN vs SeGMA (SPEC §6). 14 participants, within subjects.
id: robot
title: "Study 1: robot arm, PECAN vs SeGMA"
conditions: [pecan, segma]
