#!/usr/bin/env python3
"""Vectorised numpy baseline for `rig bench`: the same stepped-sine sweep as rig's benchmark sweep.

All sweep points advance together as numpy arrays: the ideal-damper test bed (6.78 kg, 11.3 kN/m,
zeta_max 0.8), base amplitude 2 mm, r from 0.5 to 5, 2 kHz control with 10 RK4 sub-steps per period,
R-S on the true signs (beta = 0), half the time settling and half measuring Max-Max eta and lambda.
Prints `sim_s_per_wall_s N` (simulated seconds summed over points per wall second).
"""
import argparse
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=2.0)
    a = ap.parse_args()

    m, k, zmax, Y = 6.78, 11300.0, 0.8, 2e-3
    wn = np.sqrt(k / m)
    r = np.linspace(0.5, 5.0, a.points)
    w = r * wn
    period, sub = 5e-4, 10
    h = period / sub
    n = int(round(a.seconds / period))
    settle = n // 2
    x = np.zeros(a.points)
    v = np.zeros(a.points)
    acc_max = np.zeros(a.points)
    xr_max = np.zeros(a.points)
    yw2 = Y * w * w

    t0 = time.perf_counter()
    t = 0.0
    for i in range(n):
        zeta = np.where(x * v <= 0.0, zmax, 0.0)
        c = 2.0 * zeta * wn
        for _ in range(sub):
            f1 = yw2 * np.sin(w * t)
            f2 = yw2 * np.sin(w * (t + 0.5 * h))
            f3 = yw2 * np.sin(w * (t + h))
            k1x, k1v = v, -c * v - wn * wn * x + f1
            x2, v2 = x + 0.5 * h * k1x, v + 0.5 * h * k1v
            k2x, k2v = v2, -c * v2 - wn * wn * x2 + f2
            x3, v3 = x + 0.5 * h * k2x, v + 0.5 * h * k2v
            k3x, k3v = v3, -c * v3 - wn * wn * x3 + f2
            x4, v4 = x + h * k3x, v + h * k3v
            k4x, k4v = v4, -c * v4 - wn * wn * x4 + f3
            x = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            t += h
        if i >= settle:
            zeta = np.where(x * v <= 0.0, zmax, 0.0)
            a_rel = -2.0 * zeta * wn * v - wn * wn * x + yw2 * np.sin(w * t)
            a_abs = a_rel - yw2 * np.sin(w * t)
            acc_max = np.maximum(acc_max, np.abs(a_abs))
            xr_max = np.maximum(xr_max, np.abs(x))
    wall = time.perf_counter() - t0
    eta = acc_max / (wn * wn * Y)
    lam = xr_max / Y
    print(f"points {a.points} seconds {a.seconds} wall {wall:.3f}")
    print(f"eta_mean {eta.mean():.4f} lambda_mean {lam.mean():.4f}")
    print(f"sim_s_per_wall_s {a.points * a.seconds / wall:.1f}")


if __name__ == "__main__":
    main()
