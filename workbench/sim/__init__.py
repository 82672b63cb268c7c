"""The simulated world: scenarios and roads, the driver, the closed loop of plant, actuators and
controller, the sensors and the information chain, the standard manoeuvres, the metrics of a run."""
