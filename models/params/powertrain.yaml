# Front-axle motor and battery around the ADVISOR data files shipped beside this file
# (mc_pm49.yaml, ess_li.yaml: verbatim copies of the ADVISOR files, with their source headers).
motor:
  data_file: mc_pm49.yaml
  # ASSUMED (docs/modelling.md): fixed gear so that the map's top speed 8500 rpm is 150 km/h with R = 0.313 m:
  #   890.118 rad/s * 0.313 m / 41.667 m/s = 6.686.
  gear_ratio: 6.686
  # ASSUMED: no gear or differential losses (the paper models none).
  # Regenerative torque fades to zero at low motor speed (paper section 2.3, shaded area of Fig. 4):
  # the limit is multiplied by tanh((omega_m / omega_fade)^2). ASSUMED omega_fade = 30 rad/s at the motor,
  # i.e. about 5 km/h at the wheels with the gear above; the limit is 99 % of the map's above ~10 km/h.
  omega_fade: 30.0
  # Smooth max-generating-torque curve: T_max / (1 + (omega / omega_base)^n)^(1/n), the smooth minimum
  # of the constant-torque and constant-power parts of the map's max_gen_trq; n chosen so that the
  # curve is within 1 % of every table point from 1000 rpm up (tests/test_powertrain.py).
  corner_sharpness: 50.0
battery:
  data_file: ess_li.yaml
  temperature_C: 25.0         # the 25 C row of ESS_LI7_temp (docs/modelling.md)
  # ASSUMED pack for a small EV (docs/modelling.md): 30 modules (90 cells) in series and capacity
  # scale 8 (8 strings in parallel): 301-351 V open circuit, 56.3 Ah, about 18 kWh at SoC 0.6.
  modules_in_series: 30
  capacity_scale: 8.0
  soc_initial: 0.6            # ASSUMED (docs/modelling.md)
  # Charge/discharge resistance blend by terminal power P (> 0 charging):
  # R = R_dis + (R_chg - R_dis) (1 + tanh(P / P_eps)) / 2, so the current is smooth in P.
  # ASSUMED P_eps = 200 W (numerical; 0.4 % of the motor's 45 kW).
  P_eps: 200.0
