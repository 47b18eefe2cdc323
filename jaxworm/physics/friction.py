"""LuGre friction (Canudas de Wit et al. 1995, paper Eqs. 8-10), scaled by the normal load.

For a loaded interface every force of the canonical model is proportional to the normal load N::

    dz/dt = v - |v| sigma0 z / g(v),       g(v) = mu_c + (mu_s - mu_c) exp(-(v/v_s)^2),
    F     = N (sigma0 z + sigma1 dz/dt + sigma2 v),

so ``z`` is a bristle deflection (m), ``sigma0`` (1/m) sets the presliding range ``mu_c/sigma0``,
``sigma1`` (s/m) the bristle damping and ``sigma2`` (s/m) the viscous part, all per newton of normal
load. In steady sliding dz/dt = 0 and F = N (g(v) sign(v) + sigma2 v), the Stribeck curve.

The bristle state is advanced by backward Euler at the known slip speed, which is unconditionally
stable however stiff ``sigma0 |v| / g`` gets, so the time step is not limited by the bristles.
The right-hand side stays continuous through stick and slip, which keeps gradients meaningful.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class LuGre(NamedTuple):
    """LuGre coefficients of one interface, per newton of normal load."""

    mu_coulomb: float  # Coulomb friction coefficient mu_c (-)
    mu_static: float  # static (stiction) coefficient mu_s (-)
    stribeck_speed_m_per_s: float  # v_s (m/s)
    sigma0_per_m: float  # bristle stiffness per unit normal load (1/m)
    sigma1_s_per_m: float  # bristle damping per unit normal load (s/m)
    sigma2_s_per_m: float  # viscous coefficient per unit normal load (s/m)


def stribeck(v, p: LuGre):
    """g(v) (-): the steady friction coefficient without the viscous part."""
    # times the reciprocal of a parameter, not divided by it: in a time loop XLA then computes the
    # reciprocal once, outside the loop (a division is the slowest arithmetic of a step)
    return p.mu_coulomb + (p.mu_static - p.mu_coulomb) * jnp.exp(-((v * (1.0 / p.stribeck_speed_m_per_s)) ** 2))


def bristle_update(z, v, dt, p: LuGre):
    """Backward-Euler step of dz/dt = v - |v| sigma0 z / g(v) at fixed slip speed ``v``.

    Returns ``(z_new, dz_dt)``; the update is the exact minimiser of the implicit residual, since
    the equation is linear in z at fixed v.
    """
    g = stribeck(v, p)
    # double where: a frictionless interface (g = 0, sigma0 = 0) has no relaxation and no NaN,
    # neither in the value nor in its gradient
    g_safe = jnp.where(g > 0.0, g, 1.0)
    a = jnp.where(g > 0.0, jnp.abs(v) * p.sigma0_per_m / g_safe, 0.0)
    z_new = (z + dt * v) / (1.0 + dt * a)
    return z_new, (z_new - z) * (1.0 / dt)


def friction_coefficient(z, dz_dt, v, p: LuGre):
    """F/N (-): the friction force per newton of normal load, opposing the slip ``v``."""
    return p.sigma0_per_m * z + p.sigma1_s_per_m * dz_dt + p.sigma2_s_per_m * v


def steady_friction_coefficient(v, p: LuGre):
    """Steady-sliding F/N = g(v) sign(v) + sigma2 v, the closed form the dynamics must reach."""
    return stribeck(v, p) * jnp.sign(v) + p.sigma2_s_per_m * v
