"""The simulated DelFly II in the wind tunnel: small modules of typed functions and frozen
parameter dataclasses, free of Gymnasium. :class:`~delfly_gym.plant.simulator.TunnelSimulator`
puts them together around a MuJoCo model."""
