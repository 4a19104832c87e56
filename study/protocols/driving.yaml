# Study 2 — driving, PECAN vs APReL (SPEC §6). 10 participants, within subjects.
id: driving
title: "Study 2: driving, PECAN vs APReL"
conditions: [pecan, aprel]
