"""The compiled kernels agree with their own Python source (guards against mis-compilation)."""

import numpy as np
import pytest

from ibmflow.fluid import operators as ops
from ibmflow.fluid import tridiagonal

SHAPE = (7, 6, 5)  # ghosted


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def fields(rng, n, shape=SHAPE):
    return [rng.standard_normal(shape) for _ in range(n)]


def test_momentum_stage_compiled_equals_python(rng):
    u, v, w, du, dv, dw = fields(rng, 6)
    phi = rng.standard_normal(tuple(n - 2 for n in SHAPE))
    args = (0.3, 0.4, 0.5, 0.01, 0.2, -0.1, 0.05, 0.1, 0.2, 0.3, phi, 0.0, True, True, True)
    outs = []
    for fn in (ops.momentum_stage, ops.momentum_stage.py_func):
        h = [a.copy() for a in (du, dv, dw)]
        s = [np.zeros(SHAPE) for _ in range(3)]
        fn(u, v, w, *h, *s, *args)
        outs.append(np.concatenate([a.ravel() for a in (*h, *s)]))
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, False), (False, False, False)])
def test_momentum_stage_takes_the_pressure_gradient_as_project_does(rng, periodic):
    """The predictor with the last pressure's gradient in its pass (incremental pressure) is the
    predictor without it followed by ``project`` with no shift, to the bit, on every kind of
    axis."""
    u, v, w, du, dv, dw = fields(rng, 6)
    phi = rng.standard_normal(tuple(n - 2 for n in SHAPE))
    base = (0.3, 0.4, 0.5, 0.01, 0.2, -0.1, 0.05, 0.1, 0.2, 0.3, phi)
    h1, s1 = [a.copy() for a in (du, dv, dw)], [np.zeros(SHAPE) for _ in range(3)]
    ops.momentum_stage(u, v, w, *h1, *s1, *base, 0.0, *periodic)
    ops.project(*s1, phi, 0.3, 0.4, 0.5, 0.7, *periodic, 0.0, 0.0, 0.0, *s1)
    h2, s2 = [a.copy() for a in (du, dv, dw)], [np.zeros(SHAPE) for _ in range(3)]
    ops.momentum_stage(u, v, w, *h2, *s2, *base, 0.7, *periodic)
    for a, b in zip(h1 + s1, h2 + s2):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, False), (False, False, False)])
def test_project_compiled_equals_python(rng, periodic):
    us, vs, ws = fields(rng, 3)
    phi = rng.standard_normal(tuple(n - 2 for n in SHAPE))
    outs = []
    for fn in (ops.project, ops.project.py_func):
        o = [np.zeros(SHAPE) for _ in range(3)]
        fn(us, vs, ws, phi, 1.5, 2.0, 2.5, 0.7, *periodic, 0.1, 0.2, 0.3, *o)
        outs.append(np.stack(o))
    np.testing.assert_array_equal(outs[0], outs[1])


def test_divergence_and_fill_compiled_equals_python(rng):
    u, v, w = fields(rng, 3)
    res = []
    for fn in (ops.divergence, ops.divergence.py_func):
        out = np.zeros(tuple(n - 2 for n in SHAPE))
        total = fn(u, v, w, 1.0, 2.0, 3.0, 0.5, out, 1)
        res.append((out, total))
    np.testing.assert_allclose(res[0][0], res[1][0], rtol=1e-14)
    assert res[0][1] == pytest.approx(res[1][1], rel=1e-14)
    wall = rng.standard_normal((3, 2, 3))
    for comp in range(3):
        for per in ([True, False, True], [False, False, False]):
            a, b = u.copy(), u.copy()
            ops.fill_ghosts(a, comp, np.array(per), wall)
            ops.fill_ghosts.py_func(b, comp, np.array(per), wall)
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_tridiagonal_compiled_equals_python(rng, axis):
    x = rng.standard_normal((6, 5, 7)) + 1j * rng.standard_normal((6, 5, 7))
    other = tuple(s for a, s in enumerate(x.shape) if a != axis)
    lam = -rng.random(other)
    kernel = tridiagonal.solve_last if axis == 2 else tridiagonal.solve_middle
    pre = int(np.prod(x.shape[:axis]))
    post = int(np.prod(x.shape[axis + 1:]))
    a = x.copy() if axis == 2 else x.reshape(pre, x.shape[axis], post).copy()
    la = lam if axis == 2 else lam.reshape(pre, post)
    b = a.copy()
    kernel(a, la, 0.5, 1.0, 4.0, -1.0, -3.0, False)
    kernel.py_func(b, la, 0.5, 1.0, 4.0, -1.0, -3.0, False)
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
