"""The MuJoCo edge: MJCF worlds (``mjcf``), physics with ``mj_ray`` LOS (``physics``), the vehicle
models and their onboard loops (``vehicles``, ``responses``), the GL backend (``gl``).

On ``mjlos.core``; thin around MuJoCo, no numerics of the method.
"""
