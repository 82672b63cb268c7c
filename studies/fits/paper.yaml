# Which values of the paper's unstated quantities bring the workbench closest to its six published
# rows (SDRE Q1 and Q2 in scenarios 1-3), within ranges a reader of the paper could defend.
# Targets: the paper study's paper_values. The reading tolerance sets each residual's unit: the
# deviation relative to the paper's (a residual of 1 = 100 % off; the issue's "within 2x" is
# about 0.5-1), the efficiency in units of 15 points (the tolerance the reproduction is judged by).
# The recuperated energy is left out: with the braking energy fixed by the manoeuvre it is the
# efficiency again (nearly redundant rows would only double its weight).
name: paper
description: >
  The paper's unstated steering level, actuator lag, gear ratio and tyre cornering stiffness,
  fitted to its six SDRE rows (Q as in docs/modelling.md: r, phi in deg).
study: ../paper.yaml
parameters:
  steering:
    path: scenario.steering.lateral_accel_fraction
    bounds: [0.4, 0.8]
    why: the paper shows the steering only in its Figure 7; 0.6 mu g is the workbench's reading
  actuator_tau:
    path: simulation.actuator_tau_s
    bounds: [0.05, 0.3]
    scale: log
    why: first-order torque lag of brake and motor (one constant for both in the simulator); 50-300 ms spans electric motors to hydraulic brakes
  gear_ratio:
    path: params.motor.gear_ratio
    bounds: [4.68, 8.69]
    why: the paper gives none; +-30 % of the assumed 6.686 (8500 rpm at 150 km/h)
  cornering_stiffness:
    path: params.tyre.lateral.K_per_Fz
    bounds: [8.0, 15.0]
    why: the paper's Table 2 gives C and E but not the stiffness; +-30 % of Pacejka 2006's 11.5 per unit load (205/60R15)
targets:
  source: paper_values
  metrics:
    deviation_20s_m: {normalise: relative}
    regen_efficiency: {normalise: 0.15}
optimiser:
  evaluations: 48
  population: 8
  sigma0: 0.25
  seed: 1
