"""Module C, the online Gait Adaptor (the paper's Section 3.3, eqs. 15-24).

* :mod:`.swing_time`: eqs. (17)-(20), each leg's swing time from the body's balance.
* :mod:`.leg_lift`: eqs. (21)-(24), the allowable leg-stage combinations scored in one
  batch and the lift-now-or-wait rule.
* :mod:`.swing_cost`: module A's swing costs for all legs at once.
* :mod:`.gait_adaptor`: the GaitAdaptor system (Drake), between the estimator and the
  scheduler.

The first three are numpy only.
"""
