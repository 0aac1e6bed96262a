#!/usr/bin/env python3
"""Which motion prior bridges a gap where every marker is hidden?

A research check, not part of the build or the tests (docs/formulation_batch.md,
"All markers hidden: the motion prior"). Per marker and per coordinate, with no
rigid body: the gap protocol of ../shared/data/REFERENCE.md with every marker
of the body hidden, filled by
  - spline: the reference, a cubic spline through 10 frames either side;
  - wna:    the smoother of a white-noise-acceleration prior (constant velocity;
            the batch smoother's prior today), the frames of
            [s - history, s + L + 10) where every marker of the body is seen
            as observations (a frame with one marker hidden is left out whole);
  - wnj:    the same with a white-noise-jerk prior (constant acceleration).
Each smoother is the exact least-squares solution of its prior and the
observations; only the ratio lambda = q / sigma^2 (prior intensity over marker
noise variance, sigma in metres) matters, and the table gives the RMSE at each
lambda of a grid: the best of each row is what an intensity estimate can reach
at most, not what it reaches. The last lines give a two-fold cross-validation
over the windows: the prior and lambda best on the even windows fill the odd
ones and the reverse (each window scored once, by a choice made without it),
for each prior alone and for a choice between both. The same lambda grid serves
both priors (their lambdas have different units, 1/s^3 and 1/s^5); a best
lambda at the grid's edge is flagged.

Input: a marker CSV (build/mocap_convert CAPTURE.c3d OUT.csv --markers=...).
Needs python3-numpy and python3-scipy (Debian packages).

  build/mocap_convert ../shared/data/Vicon.c3d /tmp/boite.csv --body_prefix=boite
  python3 scripts/experiments/motion_prior_interpolation.py /tmp/boite.csv --gap_s=0.25
"""
import argparse

import numpy as np
from scipy.interpolate import CubicSpline


def read_marker_csv(path):
    data = np.genfromtxt(path, delimiter=',', skip_header=1, filling_values=np.nan)
    time_s = data[:, 0]
    positions_m = data[:, 1:].reshape(len(time_s), -1, 3)  # frames x markers x 3
    return time_s, positions_m


def gap_starts(positions_m, seen, dt_s, gap_frames, rng, trials):
    """The protocol's candidates (every marker seen over [s - 0.2 s, s + L + 10),
    mean marker speed over the gap above 0.2 m/s), `trials` drawn at random."""
    n = positions_m.shape[0]
    before = int(round(0.2 / dt_s))
    candidates = []
    for s in range(before, n - gap_frames - 10 + 1):
        if not seen[s - before:s + gap_frames + 10].all():
            continue
        steps = np.diff(positions_m[s:s + gap_frames + 1], axis=0)
        if np.linalg.norm(steps, axis=2).mean() / dt_s > 0.2:
            candidates.append(s)
    if not candidates:
        return []
    return rng.choice(candidates, size=min(trials, len(candidates)), replace=False)


def prior(order, dt_s):
    """Transition F and inverse covariance of one step of the prior: order 2,
    (position, velocity) under white acceleration; 3, (position, velocity,
    acceleration) under white jerk; unit intensity."""
    if order == 2:
        F = np.array([[1.0, dt_s], [0.0, 1.0]])
        Q = np.array([[dt_s**3 / 3, dt_s**2 / 2], [dt_s**2 / 2, dt_s]])
    else:
        F = np.array([[1.0, dt_s, dt_s**2 / 2], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
        Q = np.array([[dt_s**5 / 20, dt_s**4 / 8, dt_s**3 / 6],
                      [dt_s**4 / 8, dt_s**3 / 3, dt_s**2 / 2],
                      [dt_s**3 / 6, dt_s**2 / 2, dt_s]])
    return F, np.linalg.inv(Q)


def smooth(y, observed, order, dt_s, lam):
    """argmin sum_observed |p_k - y_k|^2 + sum_k |x_k+1 - F x_k|^2_(lam Q)^-1,
    each column of y a series; returns the positions."""
    n, d = len(observed), order
    F, Q_inv = prior(order, dt_s)
    B = np.hstack([-F, np.eye(d)])
    step = B.T @ (Q_inv / lam) @ B
    H = np.zeros((n * d, n * d))
    b = np.zeros((n * d, y.shape[1]))
    for k in range(n - 1):
        H[k * d:(k + 2) * d, k * d:(k + 2) * d] += step
    for k in np.flatnonzero(observed):
        H[k * d, k * d] += 1.0
        b[k * d] += y[k]
    H += 1e-12 * np.eye(n * d)  # a ridge on every state, against round-off (the start is diffuse)
    return np.linalg.solve(H, b)[0::d]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('csv')
    parser.add_argument('--gap_s', type=float, default=0.25)
    parser.add_argument('--history_s', type=float, default=2.0)
    parser.add_argument('--trials', type=int, default=60)
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()

    time_s, positions_m = read_marker_csv(args.csv)
    seen = np.all(np.isfinite(positions_m), axis=2)
    dt_s = float(np.median(np.diff(time_s)))
    gap = int(round(args.gap_s / dt_s))
    history = int(round(args.history_s / dt_s))
    rng = np.random.default_rng(args.seed)
    starts = gap_starts(positions_m, seen, dt_s, gap, rng, args.trials)
    if len(starts) == 0:
        raise SystemExit(f'{args.csv}: no gap window of {args.gap_s} s fits the protocol')
    lambdas = [10.0**e for e in np.arange(5.0, 13.01, 0.5)]
    squared = {'spline': []}
    for name in ('wna', 'wnj'):
        for lam in lambdas:
            squared[(name, lam)] = []
    n = positions_m.shape[0]
    for s in starts:
        lo, hi = max(0, s - history), min(n, s + gap + 10)
        y = positions_m[lo:hi].reshape(hi - lo, -1)
        observed = np.all(np.isfinite(y), axis=1)  # a frame with every marker seen
        observed[s - lo:s - lo + gap] = False
        truth = positions_m[s:s + gap].reshape(gap, -1)
        knots = np.r_[s - 10:s, s + gap:s + gap + 10]
        spline = CubicSpline(time_s[knots], positions_m[knots].reshape(len(knots), -1), axis=0)
        squared['spline'].append(((spline(time_s[s:s + gap]) - truth)**2).mean())
        y = np.where(np.isfinite(y), y, 0.0)
        for order, name in ((2, 'wna'), (3, 'wnj')):
            for lam in lambdas:
                p = smooth(y, observed, order, dt_s, lam)
                squared[(name, lam)].append(((p[s - lo:s - lo + gap] - truth)**2).mean())

    def rmse_mm(values):  # pooled over the hidden samples, 3D per marker
        return 1000.0 * np.sqrt(3.0 * np.mean(values))

    print(f'{args.csv}: every marker hidden for {args.gap_s} s ({gap} frames at {1 / dt_s:.4g} Hz), '
          f'{len(starts)} windows, seed {args.seed}; RMSE mm')
    print(f'spline {rmse_mm(squared["spline"]):.2f}')
    print('lambda ' + ' '.join(f'{lam:8.0e}' for lam in lambdas))
    for name in ('wna', 'wnj'):
        values = [rmse_mm(squared[(name, lam)]) for lam in lambdas]
        best = int(np.argmin(values))
        edge = '  (at the grid\'s edge)' if best in (0, len(lambdas) - 1) else ''
        print(f'{name:6s} ' + ' '.join(f'{v:8.2f}' for v in values) +
              f'   best {values[best]:.2f} at {lambdas[best]:.0e}{edge}')

    # Two-fold cross-validation over the windows: the prior (and lambda) that
    # is best on the even windows fills the odd ones and the reverse, so the
    # choice never sees the gaps it is scored on. "wna|wnj" chooses among both.
    folds = [np.arange(len(starts)) % 2 == f for f in (0, 1)]

    def cross_validated(names):
        keys = [(name, lam) for name in names for lam in lambdas]
        held_out, chosen = [], []
        for f in (0, 1):
            fit, score = folds[f], folds[1 - f]
            key = min(keys, key=lambda k: np.mean(np.asarray(squared[k])[fit]))
            chosen.append(f'{key[0]} {key[1]:.0e}')
            held_out.extend(np.asarray(squared[key])[score])
        return rmse_mm(held_out), chosen

    for names in (('wna',), ('wnj',), ('wna', 'wnj')):
        value, chosen = cross_validated(names)
        print(f'cross-validated {"|".join(names):8s} {value:8.2f}  (chose {", ".join(chosen)})')


if __name__ == '__main__':
    main()
