# Combined-slip Magic Formula tyre (paper eqs 18-23, as docs/modelling.md reads them), 205/60R15.
# D = mu Fz (paper). Slip stiffnesses are proportional to the load, so B = K / (C D) does not depend
# on Fz and the force is linear in Fz for fixed slips.
lateral:
  C: 1.3                 # shape factor (paper Table 2)
  E: -3.0                # curvature factor (paper Table 2)
  K_per_Fz: 11.502       # cornering stiffness / Fz [1/rad]; ASSUMED: Pacejka 2006 Table A3.1 at Fz0 = 4000 N
                         #   (|PKY1| sin(2 atan(1/PKY2)) = 11.502)
longitudinal:
  C: 1.685               # ASSUMED: PCX1, Pacejka 2006 Table A3.1 (tyre_mf_205_60R15.yaml)
  E: 0.344               # ASSUMED: PEX1 at Fz0, Pacejka 2006 Table A3.1
  K_per_Fz: 21.51        # longitudinal slip stiffness / Fz [-]; ASSUMED: PKX1 at Fz0, Pacejka 2006 Table A3.1
combined:
  # Pacejka 2006 ch. 4.3.2 cosine weighting functions without shifts (docs/modelling.md):
  #   G_xa = cos(rCx1 atan(B_xa alpha_n)),  B_xa = rBx1 cos(atan(rBx2 kappa_n))
  #   G_yk = cos(rCy1 atan(B_yk kappa_n)),  B_yk = rBy1 cos(atan(rBy2 alpha_n))
  rBx1: 12.35            # ASSUMED: Pacejka 2006 Table A3.1 (RBX1)
  rBx2: -10.77           # ASSUMED: Pacejka 2006 Table A3.1 (RBX2)
  rCx1: 1.092            # ASSUMED: Pacejka 2006 Table A3.1 (RCX1)
  rBy1: 6.461            # ASSUMED: Pacejka 2006 Table A3.1 (RBY1)
  rBy2: 4.196            # ASSUMED: Pacejka 2006 Table A3.1 (RBY2)
  rCy1: 1.081            # ASSUMED: Pacejka 2006 Table A3.1 (RCY1)
# The book's combined-slip coefficients belong to its dry-road pure-slip curves. Our pure-slip curves
# peak at slips about mu_ref / mu times smaller (slip stiffness held, D = mu Fz), so the weighting
# functions take slips normalised to the book tyre's peak slips (Pacejka's similarity method):
#   kappa_n = kappa * kappa_peak_ref / kappa_peak(mu),  alpha_n = alpha * alpha_peak_ref / alpha_peak(mu).
# Without it the combined force leaves the friction ellipse by up to 32 % at mu = 0.3; with it the
# resultant stays inside (tests/test_tyre.py). Reference = Pacejka 2006 Table A3.1 pure slip at Fz0.
similarity_reference:
  lateral:      {B: 9.7389, C: 1.193, E: -1.0862}   # ASSUMED: book set at Fz0 (tyre_mf_205_60R15.yaml, lateral_pure)
  longitudinal: {B: 10.5501, C: 1.685, E: 0.344}    # ASSUMED: book set at Fz0 (tyre_mf_205_60R15.yaml, longitudinal_pure)
