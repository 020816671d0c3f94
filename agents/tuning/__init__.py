"""Tuning and design search of the baselines (:mod:`agents.baselines`): the PID's gains, the LQG's weights."""
