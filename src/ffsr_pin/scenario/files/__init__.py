"""TOML scenario files: ``schema`` (the declared tables and the one reader that checks them), ``tables``
(robot, trajectory, disturbance, wrench, initial, simulation), ``events`` (``[target]``, ``[[event]]``), ``task``
(``[task]``), ``plan`` (``[plan]``), ``reader`` (the file, ``[controller]``, building the scenario) and ``values``
(the checks of single values)."""
