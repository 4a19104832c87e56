"""Questionnaires as data: instrument definitions, validation and scoring."""
