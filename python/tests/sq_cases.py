"""Random SQ cases and independent geometry shared by the geometry tests.

The samplers here do not use the library: surface points come from eq. 3 and the homogeneity of
G (x = d G(d)^(-eps1/2) for a direction d), evaluated with plain numpy powers on directions
scaled into the unit box, where nothing overflows.
"""
from __future__ import annotations

import numpy as np

#: worst measured value per named check: name -> (value, tolerance); printed by conftest
WORST: dict[str, tuple[float, float]] = {}


def record(name: str, value: float, tol: float) -> None:
    """Keep the worst (largest) value seen for a named check."""
    old = WORST.get(name)
    if old is None or value > old[0]:
        WORST[name] = (float(value), float(tol))


def check(name: str, value: float, tol: float, context: str = "") -> None:
    record(name, value, tol)
    assert value <= tol, f"{name}: {value:.3e} > {tol:.1e} {context}"


# ----------------------------------------------------------------------------- random cases
def random_eps(rng, ends=0.25, eps_max=2.0):
    """An exponent in [0.1, eps_max], at a range end with probability `ends`."""
    if rng.random() < ends:
        return float(rng.choice([0.1, eps_max]))
    return float(rng.uniform(0.1, eps_max))


def random_shape(rng, dim, ends=0.25, a_range=(0.05, 2.0), eps_max=2.0):
    """(a, eps) for a 2D or 3D SQ; semi-axes log-uniform in a_range."""
    a = np.exp(rng.uniform(np.log(a_range[0]), np.log(a_range[1]), dim))
    eps = [random_eps(rng, ends, eps_max) for _ in range(dim - 1)]
    return a, eps


def random_rotation(rng, dim):
    if dim == 2:
        th = rng.uniform(-np.pi, np.pi)
        return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def signed_permutation(rng, dim):
    """A rotation with entries in {-1, 0, 1}: applying it is exact in floating point."""
    while True:
        P = np.eye(dim)[rng.permutation(dim)] * rng.choice([-1.0, 1.0], size=dim)[:, None]
        if np.linalg.det(P) > 0:
            return P


def homogeneous(R, t):
    d = R.shape[0]
    T = np.eye(d + 1)
    T[:d, :d] = R
    T[:d, d] = t
    return T


def random_pose(rng, dim, scale=1.0):
    return homogeneous(random_rotation(rng, dim), rng.uniform(-2, 2, dim) * scale)


def unit_directions(rng, n, dim):
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def local_points(rng, a, eps, n):
    """Mixed local test points: generic, near-surface, near-axis / on-axis, far, the centre."""
    dim = a.size
    k = max(1, n // 6)
    generic = a * rng.uniform(-3, 3, (k, dim))
    near_surface = independent_surface(a, eps, unit_directions(rng, k, dim) * a)
    near_surface *= 1.0 + rng.uniform(-1e-3, 1e-3, (k, 1))
    near_axis = a * rng.uniform(-2, 2, (2 * k, dim))
    for i in range(near_axis.shape[0]):
        j = rng.integers(dim)
        near_axis[i, j] = 0.0 if i % 2 == 0 else rng.choice([-1.0, 1.0]) * 1e-9 * a[j] * rng.uniform(0.5, 2)
        if dim == 3 and i % 3 == 0:  # on a coordinate axis (two small / zero coordinates)
            j2 = (j + 1 + rng.integers(2)) % 3
            near_axis[i, j2] = 0.0 if i % 4 == 0 else 1e-9 * a[j2]
    far = unit_directions(rng, k, dim) * a * 10.0 ** rng.uniform(3, 6, (k, 1))
    centre = np.zeros((1, dim))
    return np.vstack([generic, near_surface, near_axis, far, centre])


# ----------------------------------------------------------------------- independent geometry
def direct_G(a, eps, x):
    """G = F + 1 of eq. 3 with plain powers (may overflow to inf far away; fine for signs)."""
    x = np.abs(np.asarray(x, dtype=float)) / a
    with np.errstate(over="ignore", under="ignore"):
        if a.size == 2:
            return x[:, 0] ** (2 / eps[0]) + x[:, 1] ** (2 / eps[0])
        e1, e2 = eps
        return (x[:, 0] ** (2 / e2) + x[:, 1] ** (2 / e2)) ** (e2 / e1) + x[:, 2] ** (2 / e1)


def direct_F(a, eps, x):
    return direct_G(a, eps, x) - 1.0


def independent_surface(a, eps, d):
    """Surface points along directions d (local frame) by homogeneity: d * G(d)^(-eps1/2).

    Directions should be of order a (e.g. a * unit vectors) so G(d) neither over- nor underflows.
    """
    G = direct_G(a, eps, d)
    return d * G[:, None] ** (-0.5 * eps[0])


def surface_samples_2d(a, eps, n):
    """n boundary points (ordered around the curve) and the largest gap between neighbours."""
    th = np.linspace(-np.pi, np.pi, n, endpoint=False)
    d = a * np.stack([np.cos(th), np.sin(th)], axis=-1)
    p = independent_surface(a, eps, d)
    gaps = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1)
    return p, float(gaps.max())


def surface_samples_3d(a, eps, n_lat, n_lon):
    """Grid of boundary points over (latitude, longitude) of scaled directions, and a bound on
    the distance from any surface point to the nearest sample (largest grid-cell diagonal)."""
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat)
    lon = np.linspace(-np.pi, np.pi, n_lon, endpoint=False)
    LA, LO = np.meshgrid(lat, lon, indexing="ij")
    u = np.stack([np.cos(LA) * np.cos(LO), np.cos(LA) * np.sin(LO), np.sin(LA)], axis=-1)
    p = independent_surface(a, eps, (a * u).reshape(-1, 3)).reshape(n_lat, n_lon, 3)
    nxt = np.roll(p, -1, axis=1)
    diag1 = np.linalg.norm(p[1:] - nxt[:-1], axis=-1)
    diag2 = np.linalg.norm(nxt[1:] - p[:-1], axis=-1)
    res = float(max(diag1.max(), diag2.max()))
    return p.reshape(-1, 3), res


def surface_samples(a, eps, density):
    """Dense boundary samples of a local SQ and their resolution (see the 2D / 3D samplers)."""
    if a.size == 2:
        return surface_samples_2d(a, eps, 400 * density)
    return surface_samples_3d(a, eps, 30 * density, 60 * density)


def to_world(T, p):
    d = T.shape[0] - 1
    return p @ T[:d, :d].T + T[:d, d]


def to_local(T, x):
    d = T.shape[0] - 1
    return (x - T[:d, d]) @ T[:d, :d]
