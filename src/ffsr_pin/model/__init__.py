"""Layer 3, model: the robot and what is read from its files.

``urdf_reading`` and ``robot`` (:class:`~ffsr_pin.model.robot.SpaceRobot`: a URDF
or an example-robot-data arm on a base, free-flyer root, zero gravity),
``description`` (meshes, the description a result embeds), ``scaling``
(scaled masses and inertias) and ``check`` (the physics checks of any URDF).
"""
