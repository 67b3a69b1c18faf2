"""The HRL agent of thesis ch. 6: task SMDP discovered online (``smdp``), DDQN-PER workers (``workers``), manager (``manager``)."""
