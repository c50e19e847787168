"""Seed App. E "Strider" (3 DoF planar biped in SSP-L): Lagrange in closed form (sympy)
against Pinocchio on the same 3-link model (eq. E.1-E.24)."""

import numpy as np
import pinocchio as pin
import pytest

sp = pytest.importorskip("sympy")

G = 9.81
# The seed gives no numbers for Strider (Fig. E.1 is lost): lengths (m), masses (kg) and
# inertias (kg m^2) of our choosing, with CoM offsets off the link lines (b_y != 0) so that
# every term of eq. E.5 is exercised.  Vectors are (y, z): motion in the y-z plane, x ignored
# (eq. E.4).
A = {1: (0.02, 0.05), 2: (0.01, 0.45), 3: (-0.03, 0.40)}
B = {2: (0.015, 0.20), 3: (-0.02, 0.15), 4: (0.01, 0.30)}
MASS = {2: 3.0, 3: 6.5, 4: 1.7}
JX = {2: 0.05, 3: 0.11, 4: 0.03}


def strider_lagrange():
    """M(theta), V(theta, theta'), G(theta) from eq. E.1-E.15 (Christoffel symbols)."""
    th = sp.symbols("theta1:4")
    thd = sp.symbols("thetad1:4")

    def rot(a):
        return sp.Matrix([[sp.cos(a), -sp.sin(a)], [sp.sin(a), sp.cos(a)]])

    def vec(v):
        return sp.Matrix(v)

    R1 = rot(th[0])
    R12 = rot(th[0] + th[1])
    R123 = rot(th[0] + th[1] + th[2])
    # eq. E.1 / E.5: CoM positions (y, z) of links 2..4; link 1 (the foot) is fixed
    P = {2: vec(A[1]) + R1 * vec(B[2]),
         3: vec(A[1]) + R1 * vec(A[2]) + R12 * vec(B[3]),
         4: vec(A[1]) + R1 * vec(A[2]) + R12 * vec(A[3]) + R123 * vec(B[4])}
    thv = sp.Matrix(th)
    thdv = sp.Matrix(thd)
    ekin = 0
    for n in (2, 3, 4):
        Jn = P[n].jacobian(thv)
        vel = Jn * thdv
        ekin += sp.Rational(1, 2) * MASS[n] * (vel.T * vel)[0]
    w = {2: thd[0], 3: thd[0] + thd[1], 4: thd[0] + thd[1] + thd[2]}
    ekin += sum(sp.Rational(1, 2) * JX[n] * w[n] ** 2 for n in (2, 3, 4))  # eq. E.10
    epot = sum(MASS[n] * G * P[n][1] for n in (2, 3, 4))  # eq. E.11
    M = sp.hessian(ekin, thdv)
    Gv = sp.Matrix([sp.diff(epot, t) for t in th])
    V = sp.zeros(3, 1)
    for i in range(3):
        for j in range(3):
            for k in range(3):
                c = sp.diff(M[i, j], th[k]) - sp.Rational(1, 2) * sp.diff(M[j, k], th[i])
                V[i] += c * thd[j] * thd[k]
    args = (th, thd)
    return (sp.lambdify(args, M, "numpy"), sp.lambdify(args, V, "numpy"),
            sp.lambdify(args, Gv, "numpy"))


def strider_pinocchio() -> pin.Model:
    """The same chain as a Pinocchio fixed-base model: three revolute-x joints."""
    m = pin.Model()
    m.gravity.linear = np.array([0.0, 0.0, -G])
    parent = 0
    for n, a in zip((2, 3, 4), (A[1], A[2], A[3]), strict=True):
        placement = pin.SE3(np.eye(3), np.array([0.0, *a]))
        parent = m.addJoint(parent, pin.JointModelRX(), placement, f"theta{n - 1}")
        # J_x of eq. E.10 about the link CoM; the y/z inertias play no part in planar motion
        inertia = pin.Inertia(MASS[n], np.array([0.0, *B[n]]), np.diag([JX[n], 0.02, 0.02]))
        m.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
    return m


def test_strider_lagrange_matches_pinocchio():
    M_f, V_f, G_f = strider_lagrange()
    model = strider_pinocchio()
    data = model.createData()
    rng = np.random.default_rng(42)
    worst = 0.0
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 3)
        v = rng.uniform(-5, 5, 3)
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        g_pin = pin.computeGeneralizedGravity(model, data, q)
        V_pin = pin.nonLinearEffects(model, data, q, v) - g_pin
        M_sym = np.array(M_f(q, v), float)
        V_sym = np.array(V_f(q, v), float).ravel()
        G_sym = np.array(G_f(q, v), float).ravel()
        worst = max(worst, np.abs(M_pin - M_sym).max(), np.abs(V_pin - V_sym).max(),
                    np.abs(g_pin - G_sym).max())
        # the full eq. E.23 torque for a random acceleration, RNEA vs closed form
        a = rng.uniform(-10, 10, 3)
        tau_sym = M_sym @ a + V_sym + G_sym
        worst = max(worst, np.abs(pin.rnea(model, data, q, v, a) - tau_sym).max())
    # the bound: the two derivations are exact, only rounding (~1e-14) separates them
    assert worst < 1e-9
