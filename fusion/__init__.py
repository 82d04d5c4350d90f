"""Pure estimation mathematics for seapath.

Nothing in this package opens a file, a socket, a clock or a logger. Kernels take
numpy arrays, floats or frozen dataclasses and an explicit time step, and return
new values. Engines are push-based (``add_imu``, ``add_heading``, ...), so the
daemon, replay and the tests run exactly the same code.

Frames, signs and units (declared once, here)
----------------------------------------------
* ``n``  navigation frame: local-level North-East-Down at the current position.
* ``b``  body frame: Forward-Starboard-Down (x forward, y starboard, z down).
* ``s``  sensor frame: the slightly non-orthogonal frame of the sensor triad.
* ``e``  Earth-centred Earth-fixed (WGS84).
* ``C_nb`` is the 3x3 direction cosine matrix that maps body to navigation
  coordinates: ``v_n = C_nb @ v_b``. ``C_bn = C_nb.T``.
* Quaternions are Hamilton, scalar first ``[w, x, y, z]``; ``q_nb`` maps body to
  navigation: ``v_n = q_nb * v_b * conj(q_nb)``.
* Euler angles are the ZYX (yaw-pitch-roll) sequence:
  ``C_nb = Rz(heading) @ Ry(pitch) @ Rx(roll)``. Roll + starboard down (port up),
  pitch + bow up, heading clockwise from true north, in ``[0, 2*pi)``.
* Heave is + down (it is the down component of displacement from the mean).
* Specific force ``f = a - g``: a level sensor at rest measures ``f_b = (0, 0, -g)``.
* Attitude error ``eps_n``: the computed DCM is ``C_nb_est = (I - [eps_n x]) C_nb``.
* SI units and radians everywhere; degrees, knots and deg/h only at the ``io``
  and ``config`` boundaries.
"""
import math

DEG = math.pi / 180.0     # one degree in radians: ``x_deg * DEG`` is radians, ``x_rad / DEG`` degrees
G0 = 9.80665              # standard gravity [m/s^2]: the unit of the g and mg of datasheets and config
MG = 9.80665e-3           # one milli-g [m/s^2] (written out: the same bits as the literal everywhere)
