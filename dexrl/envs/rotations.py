"""Vectorised Euler/quaternion conversions in the convention of mj_envs (v0).

The hammer observation and the pen's target orientation use these; they act on
arrays of any leading shape so a whole batch converts in one call.
"""

import numpy as np

_EPS4 = np.finfo(np.float64).eps * 4.0


def quat2mat(quat: np.ndarray) -> np.ndarray:
    quat = np.asarray(quat, np.float64)
    w, x, y, z = np.moveaxis(quat, -1, 0)
    nq = (quat * quat).sum(-1)
    regular = nq > np.finfo(np.float64).eps
    s = np.where(regular, 2.0 / np.where(regular, nq, 1.0), 0.0)  # a near-zero quaternion: the identity
    X, Y, Z = x * s, y * s, z * s
    wX, wY, wZ, xX, xY, xZ = w * X, w * Y, w * Z, x * X, x * Y, x * Z
    yY, yZ, zZ = y * Y, y * Z, z * Z
    rows = [
        [1.0 - (yY + zZ), xY - wZ, xZ + wY],
        [xY + wZ, 1.0 - (xX + zZ), yZ - wX],
        [xZ - wY, yZ + wX, 1.0 - (xX + yY)],
    ]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def mat2euler(mat: np.ndarray) -> np.ndarray:
    cy = np.hypot(mat[..., 2, 2], mat[..., 1, 2])
    regular = cy > _EPS4
    ez = np.where(regular, -np.arctan2(mat[..., 0, 1], mat[..., 0, 0]),
                  -np.arctan2(-mat[..., 1, 0], mat[..., 1, 1]))
    ey = -np.arctan2(-mat[..., 0, 2], cy)
    ex = np.where(regular, -np.arctan2(mat[..., 1, 2], mat[..., 2, 2]), 0.0)
    return np.stack([ex, ey, ez], -1)


def quat2euler(quat: np.ndarray) -> np.ndarray:
    return mat2euler(quat2mat(quat))


def euler2quat(euler: np.ndarray) -> np.ndarray:
    euler = np.asarray(euler, np.float64)
    ai, aj, ak = euler[..., 2] / 2, -euler[..., 1] / 2, euler[..., 0] / 2
    si, sj, sk = np.sin(ai), np.sin(aj), np.sin(ak)
    ci, cj, ck = np.cos(ai), np.cos(aj), np.cos(ak)
    cc, cs, sc, ss = ci * ck, ci * sk, si * ck, si * sk
    return np.stack([cj * cc + sj * ss, cj * cs - sj * sc,
                     -(cj * ss + sj * cc), cj * sc - sj * cs], -1)
