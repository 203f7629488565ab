"""TOML scenario files: ``reader`` (robot, trajectory, controllers, simulation), ``events``
(``[target]``, ``[[event]]``), ``task`` (``[task]``) and ``values`` (the shared checks of values)."""
