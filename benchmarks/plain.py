"""
Example 1 with Theorem 1 as a plain numpy script, written apart from the package.

The loop of ``config/example1_f_unknown.yaml`` (plant (43), law (3), update (12), 30
Gaussian neurons, RK4 with one substep, y_d = sin(2 pi t), 1 kHz) from the paper's equations,
the centres drawn as ``RBFNetwork.random`` draws them (seed 1): the yardstick for the speed of
``run_offline``, which runs the same loop::

    from benchmarks import plain
    steps_per_s, rms_after = plain.run(10.0)
"""

import math
import time

import numpy as np

RATE_HZ = 1000.0
KV = 20.0
LAMBDA = 15.0
F = 1.0
U_MAX = 100.0
NEURONS = 30
WIDTH = 1.0
SEED = 1
OMEGA = 2.0 * math.pi
X0 = (0.0, 2.0 * math.pi)
RMS_AFTER_S = 2.0


def sinc(y):
    """Return sin(pi y) / (pi y), 1 at y = 0."""
    if y == 0.0:
        return 1.0
    return math.sin(math.pi * y) / (math.pi * y)


def drift(x):
    """Return f of (43) at the state x."""
    return 16.0 * sinc(4.0 * x[0]) * sinc(x[1]) ** 2


def input_gain(x):
    """Return g of (43) at the state x."""
    return 2.0 + math.sin(3.0 * math.pi * (x[0] - 0.5))


def plant(x, u):
    """Return x' of (43) under the effort u."""
    return np.array([x[1], drift(x) + input_gain(x) * u])


def rk4(x, u, h):
    """Return the state one classical RK4 step of length h later, u held."""
    k1 = plant(x, u)
    k2 = plant(x + 0.5 * h * k1, u)
    k3 = plant(x + 0.5 * h * k2, u)
    k4 = plant(x + h * k3, u)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def run(duration_s=10.0):
    """
    Run the closed loop for ``duration_s`` simulated seconds.

    Returns
    -------
    steps_per_s : float
        Controller periods per wall second of the loop.
    rms_after : float
        RMS of e = y_d - y over the ticks at t >= 2 s.

    """
    dt = 1.0 / RATE_HZ
    steps = int(round(duration_s * RATE_HZ))
    centres = np.random.default_rng(SEED).uniform([0.0, 0.0], [1.0, 1.0], size=(NEURONS, 2))
    W = np.zeros(NEURONS)
    x = np.array(X0)
    errors = np.zeros(steps)
    start = time.perf_counter()
    for k in range(steps):
        t = k / RATE_HZ
        yd = math.sin(OMEGA * t)
        yd_dot = OMEGA * math.cos(OMEGA * t)
        yd_ddot = -OMEGA ** 2 * math.sin(OMEGA * t)
        e = yd - x[0]
        e_dot = yd_dot - x[1]
        r = e_dot + LAMBDA * e
        phi = np.exp(-np.sum((x - centres) ** 2, axis=1) / (2.0 * WIDTH ** 2))
        f_hat = W @ phi
        u = (-f_hat + KV * r + LAMBDA * e_dot + yd_ddot) / input_gain(x)
        u = min(max(u, -U_MAX), U_MAX)
        W = W - dt * F * phi * r
        errors[k] = e
        x = rk4(x, u, dt)
    elapsed = time.perf_counter() - start
    after = errors[int(round(RMS_AFTER_S * RATE_HZ)):]
    return steps / elapsed, float(np.sqrt(np.mean(after ** 2)))
