# The 2-RPR manipulator of Özdemir (2008), Section 4.6 (SI units).
# Read by rpr-run and passed to the plant and the controller as ROS parameters.
a: 1.0        # m, AC
b: 0.4        # m, BD
c: 0.2        # m, BP
alpha: 0.0    # rad, angle PBD
m1: 2.0       # kg
m2: 1.5
m3: 2.0
m4: 1.5
m5: 1.0
I1: 0.05      # kg.m^2, centroidal
I2: 0.03
I3: 0.05
I4: 0.03
I5: 0.02
g1: 0.15      # m, mass-centre offsets (Eqs. 4.34-4.38)
g2: 0.15
g3: 0.15
g4: 0.15
g5: 0.15
beta: 0.0     # rad
gravity: 9.81 # m/s^2, along -y
