# Vehicle parameters of the 8-DOF model (Jansen, Alirezaei, Kanarachos, TNO: "Adaptive regenerative
# braking ... SDRE", Table 1). Units SI. Values not in Table 1 say where they come from.
m: 1737.0          # vehicle mass [kg] (Table 1)
h_roll: 0.51       # h', distance from roll axis to CG [m] (Table 1)
a: 1.4591          # front axle to CG [m] (Table 1)
b: 1.2429          # rear axle to CG [m] (Table 1)
theta_r: 0.043     # roll axis angle with the XY plane [rad] (Table 1)
I_z: 2877.0        # yaw moment of inertia [kg m^2] (Table 1)
I_y: 1500.0        # pitch moment of inertia [kg m^2] (Table 1)
I_x: 500.0         # roll moment of inertia [kg m^2] (Table 1)
I_xz: 0.0          # roll-yaw product of inertia [kg m^2]; ASSUMED 0: named in the text, absent from Table 1
k_phi1: 800.0      # roll damping, front axle [N m s/rad] (Table 1, "axle i")
k_phi2: 800.0      # roll damping, rear axle [N m s/rad] (Table 1, "axle i")
c_phi1: 30000.0    # roll stiffness, front axle [N m/rad] (Table 1, "axle i")
c_phi2: 30000.0    # roll stiffness, rear axle [N m/rad] (Table 1, "axle i")
l: 0.765           # half track [m] (Table 1); right wheels at y = -l, left at y = +l
h_rc: 0.0707       # h, ground to roll axis at the CG, used as both axles' roll-centre height in eq (17) [m] (Table 1)
I_w: 1.1           # effective wheel moment of inertia [kg m^2] (Table 1)
R: 0.313           # wheel radius [m]; ASSUMED: Table 1 omits it; loaded radius of the 205/60R15 (Pacejka 2006, Table A3.1, R0)
g: 9.81            # gravitational acceleration [m/s^2]
max_friction_torque: 3000.0  # friction brake torque per wheel [N m]; ASSUMED: not in the paper; above what any wheel here can transmit (mu Fz R = 1.5 x 5 kN x 0.313 m = 2.3 kN m), so the tyre, not the brake, limits
steering_ratio: 16.0  # hand-wheel angle / front wheel angle [-]; ASSUMED: not in the paper; a typical passenger car's overall ratio (15-20:1, Gillespie, Fundamentals of Vehicle Dynamics, SAE 1992); only converts the standards' hand-wheel angles (FMVSS 126's A) for the report
# Optional quasi-static longitudinal load transfer dFz = -m h_cg a_x / (2 (a + b)) per wheel, with
# h_cg = h_rc + h_roll. The paper has no pitch and no longitudinal transfer: off for the reproduction.
longitudinal_load_transfer: false
# Smooth regularisations (ASSUMED, numerical, not physical parameters; each is exact to machine
# precision or to the relative error quoted when the car is well away from the bound):
v_eps: 0.5         # [m/s] slip denominators use sqrt(u^2 + v_eps^2): relative slip error 1.6e-4 at 100 km/h
omega_eps: 0.5     # [rad/s] brake torque acts as M tanh(omega / omega_eps): opposes rotation, exact above ~5 rad/s
Fz_eps: 10.0       # [N] tyre load used as (Fz + sqrt(Fz^2 + Fz_eps^2)) / 2 >= 0: 6e-3 N error at 4 kN, keeps a lifted wheel at zero force
