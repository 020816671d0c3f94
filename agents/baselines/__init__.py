"""The baselines' control laws alone (the cascade PID, the scheduled LQG, a trained policy's linearised law) and
the one registry of named baselines (:mod:`agents.baselines.registry`)."""
