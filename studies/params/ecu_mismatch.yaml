# The ECU's model of the car, deliberately wrong (studies/robustness.yaml, condition "mismatch"):
# the controllers, the VSE and the supervisor plan on it; the plant keeps models/params.
vehicle:
  m: 1910.7          # +10 % on the paper's 1737 kg (a loaded car the ECU does not know of)
tyre:
  lateral:
    K_per_Fz: 9.7767   # cornering stiffness -15 % on 11.502 per unit load (worn or cold tyres)
