# The car's sensors as the simulated world produces them and the ECU reads them (workbench/sim/sensors.py).
# Per signal: rate_hz (sampled at the controller sample nearest its period), noise (1-sigma white
# noise, signal units), bias (1-sigma of a constant offset drawn once per run from the run's seed),
# resolution (quantisation step; 0 = none) and latency_s (measurement to ECU; a measurement reaches
# the controller at the first sample at or after its arrival).
#
# Sources. [H] Hyundai service data of the ESP yaw-rate & lateral-G sensor (a production ESC
# cluster): yaw-rate offset within life and temperature 3.75 deg/s, lateral-G offset within +-0.09 g,
# upper cut-off 45-60 Hz (yaw) and 20-40 Hz (lateral G). ESC software learns and removes most of
# that offset at standstill and in straight running; the biases below are what is ASSUMED to be
# left after that compensation. Noise levels, CAN resolutions and latencies are ASSUMED typical of
# a 10 ms CAN cycle (one cycle of latency; wheel speeds one more for the ABS unit's processing).
a_x:       # longitudinal accelerometer of the IMU [m/s^2]; measures f_x (models.vehicle.imu_specific_force)
  rate_hz: 100.0
  noise: 0.05          # ASSUMED (about 5 mg)
  bias: 0.05           # ASSUMED after offset learning; raw offset up to 0.09 g [H]
  resolution: 0.01     # ASSUMED CAN scaling
  latency_s: 0.01      # ASSUMED: one 10 ms CAN cycle
a_y:       # lateral accelerometer of the IMU [m/s^2]; measures f_y, which includes the roll's gravity component
  rate_hz: 100.0
  noise: 0.05          # ASSUMED
  bias: 0.05           # ASSUMED after offset learning; raw offset up to 0.09 g [H]
  resolution: 0.01     # ASSUMED
  latency_s: 0.01      # ASSUMED
r:         # yaw-rate gyro [rad/s]
  rate_hz: 100.0
  noise: 0.0035        # ASSUMED: 0.2 deg/s
  bias: 0.0035         # ASSUMED after offset learning (0.2 deg/s); raw offset up to 3.75 deg/s [H]
  resolution: 0.000175 # ASSUMED: 0.01 deg/s CAN scaling
  latency_s: 0.01      # ASSUMED
omega:     # the four wheel-speed sensors [rad/s] (one spec for all four; omega_1r ... omega_2l)
  rate_hz: 100.0
  noise: 0.05          # ASSUMED: edge-timing jitter of a 48-tooth tone wheel, about 0.06 km/h
  bias: 0.0            # ASSUMED none (a rolling-radius error would be a scale error, not modelled)
  resolution: 0.0266   # ASSUMED: 0.03 km/h CAN scaling at R = 0.313 m
  latency_s: 0.02      # ASSUMED: ABS unit processing plus one CAN cycle
delta:     # front wheel steer angle from the steering-wheel angle sensor over the steering ratio [rad]
  rate_hz: 100.0
  noise: 0.0001        # ASSUMED: 0.1 deg at the hand wheel over a ratio of about 16
  bias: 0.0005         # ASSUMED: 0.5 deg hand-wheel centre offset after calibration, over the ratio
  resolution: 0.0001   # ASSUMED: 0.1 deg at the hand wheel over the ratio
  latency_s: 0.01      # ASSUMED
omega_m:   # motor speed from the inverter's resolver [rad/s]
  rate_hz: 100.0
  noise: 0.1           # ASSUMED
  bias: 0.0            # ASSUMED
  resolution: 0.1      # ASSUMED
  latency_s: 0.01      # ASSUMED
M_m:       # motor torque, the inverter's estimate at the shaft [N m, > 0 braking]
  rate_hz: 100.0
  noise: 1.0           # ASSUMED
  bias: 2.0            # ASSUMED (about 1 % of the motor's peak torque)
  resolution: 0.5      # ASSUMED
  latency_s: 0.01      # ASSUMED
V_batt:    # battery terminal voltage from the BMS [V]
  rate_hz: 10.0        # ASSUMED: a 100 ms BMS message
  noise: 0.5           # ASSUMED
  bias: 0.5            # ASSUMED
  resolution: 0.1      # ASSUMED
  latency_s: 0.1       # ASSUMED: one BMS cycle
I_batt:    # battery current from the BMS [A, > 0 charging]
  rate_hz: 10.0        # ASSUMED
  noise: 0.5           # ASSUMED
  bias: 0.2            # ASSUMED
  resolution: 0.1      # ASSUMED
  latency_s: 0.1       # ASSUMED
