"""Layer 2, dynamics: the physics on a Pinocchio model, and the backends that compute it.

``configuration`` (joint coordinates <-> Pinocchio configuration), ``reduction``
(M*, C*, J*, base twist: pure functions on ``model``/``data``), ``wrenches``
(external wrenches on frames), ``backend`` (the dynamics-backend protocol and
its pure-Python implementation) and ``kernel`` (the compiled one). Nothing here
knows a :class:`~ffsr_pin.model.robot.SpaceRobot`.
"""
