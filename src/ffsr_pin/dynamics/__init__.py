"""Layer 2, dynamics: the physics on a Pinocchio model, and the backends that compute it.

``configuration`` (joint coordinates <-> Pinocchio configuration), ``reduction``
(M*, C*, J*, base twist: pure functions on ``model``/``data``), ``wrenches``
(external wrenches on frames), ``backend`` (the dynamics-backend protocol and
its pure-Python implementation), ``kernel_build`` (building and caching the
compiled kernel), ``compiled`` (the compiled backend over it) and ``registry``
(the backends by name: which are available, and why not; ``kernel`` keeps the
old names). Nothing here knows a :class:`~ffsr_pin.model.robot.SpaceRobot`.
"""
