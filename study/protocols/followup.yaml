# Follow-up — experienced users, PECAN vs APReL (SPEC §6). 10 participants, within subjects.
id: followup
title: "Follow-up: experienced users, PECAN vs APReL"
conditions: [pecan, aprel]
