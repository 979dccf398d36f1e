"""The TOML configuration format.

A configuration describes one design problem. Two plant models exist:

``model = "joint"`` — one robot joint ``m θ'' + b θ' + k θ = u + d + τ``, ``y = θ + noise·n``::

    [plant]
    model = "joint"
    inertia = 1.2          # m  [N·m·s²/rad], > 0
    damping = 7.232        # b  [N·m·s/rad]
    stiffness = 10.0       # k  [N·m/rad] (negative: an unstable, inverted load)
    noise = 0.01           # angle-sensor noise scale [rad], > 0
    [desired]
    inertia = 0.24
    damping = 1.4464
    stiffness = 2.0
    [weights]              # z1 = [position·(θ-θ_d), velocity·(θ'-θ_d'), effort·u]
    position = 1000.0
    velocity = 10.0
    effort = 1.0
    [robust]
    gamma = "optimal"      # a number, or "optimal" (the default; the paper's file sets 11)
    gamma_margin = 0.01    # used with "optimal": design at (1 + margin)·gamma_opt, > 0
    [feedforward]          # the feed-forward design (14)
    method = "auto"        # "auto" (default), "kyp" or "cutting-plane"
    # force_filter = 20.0  # optional: the feed-forward acts on a low-pass of the force, cut-off [Hz] (issue #23)
    # force_filter_order = 1  # its Butterworth order (1 to 4)
    [scenario]             # simulation (admittance simulate); Section IV's values by default
    duration = 20.0        # [s]
    rate = 1000.0          # controller sampling rate [Hz]
    force_amplitude = 4.0  # τ = amplitude·sin(2π·frequency·t) [N·m]
    force_frequency = 0.5  # [Hz]
    onset = 10.0           # disturbance start [s]
    gravity = 20.0         # d = gravity·sin(θ) + step + pulse [N·m]
    step = -60.0
    pulse_amplitude = 90.0
    pulse_period = 0.6     # [s]
    pulse_width = 0.5      # duty cycle
    noise = 0.0            # angle-sensor noise standard deviation [rad]
    seed = 0

``model = "joints"`` — a ``k``-joint robot ``M q'' + B q' + K q = u + d + τ``
with the same keys, ``inertia``, ``damping``, ``stiffness`` given as ``k x k``
matrices (lists of rows; ``M`` symmetric positive definite, ``B`` and ``K``
symmetric) in ``[plant]`` and ``[desired]``, and ``noise`` and the weights as a
number or a list of ``k`` numbers.

``model = "urdf"`` — a robot from a URDF file linearized about a pose, with a
joint-space or a Cartesian admittance at a frame (see :mod:`admittance.config.robot`).

Every model takes an optional ``[guard]`` table, the run-time guard of the exported
controller (:class:`~admittance.export.runtime.GuardSettings`; absent: the guard is on,
with no saturation and no rate limit)::

    [guard]
    torque_limit = 87.0        # |u| <= limit [N·m]: a number or one per joint
    torque_rate_limit = 1000.0 # |du/dt| <= limit [N·m/s]: a number or one per joint
    period_tolerance = 0.5     # a step with |dt - T| > tolerance·T holds the state

Every model takes the optional tables of the declared operating envelope (issue #23;
:mod:`admittance.config.envelope`): ``[environment]`` (ranges of the mass, damping and stiffness
on each interaction port), ``[uncertainty]`` (ranges of the sweep's parameters ``payload`` with
its ``lever``, ``inertia_scale``, ``damping_scale``, ``stiffness_scale``, and for a URDF model a
``pose`` box around ``plant.pose``) and ``[deployment]`` (``rate``, ``delay_samples`` 0 or 1,
the force-sensor low-pass ``filter_cutoff`` and ``filter_order``, ``hold = "zoh"``). They become
:attr:`DesignConfig.envelope` (an :class:`~admittance.envelope.declared.Envelope`; ``None``
without any of them, and then nothing changes)::

    [deployment]
    rate = 1000.0
    delay_samples = 0
    [environment]
    mass = [0.0, 1.0]          # [low, high] on every port, or [[low, high], ...] one per port
    damping = [0.0, 5.0]
    stiffness = [0.0, 1e3]
    [uncertainty]
    payload = [-2.0, 2.0]      # [kg]
    lever = 0.3                # [m]
    damping_scale = [0.5, 1.5]

``model = "state-space"`` — the matrices of (6), (7), (9), (10) given directly
(``[plant]`` takes ``A, B1, B2, B3, C1, D13, C3, D31, Cd``; ``[desired]`` takes
``Ad, Bd``; there is no ``[weights]`` section).

:func:`load_config` reads and validates a file; every error is a
:class:`~admittance.exceptions.ConfigError` naming the key at fault.

One module per concern:

* :mod:`~admittance.config.keys` — the table of keys (every model's sections, the optional keys
  and their defaults);
* :mod:`~admittance.config.values` — the one number and matrix validator (on
  :mod:`admittance.validation`);
* :mod:`~admittance.config.scenario` — the one ``[scenario]`` parser (joint models and robots);
* :mod:`~admittance.config.robot` — the ``model = "urdf"`` problem;
* :mod:`~admittance.config.envelope` — the envelope's ``[environment]``, ``[uncertainty]``,
  ``[deployment]`` tables;
* :mod:`~admittance.config.core` — :class:`DesignConfig`, :func:`parse_config`, :func:`load_config`.
"""

from __future__ import annotations

from ..defaults import DEFAULT_GAMMA_MARGIN
from .core import DesignConfig, default_config_text, feedforward_method, load_config, parse_config

__all__ = ["DesignConfig", "load_config", "parse_config", "default_config_text", "feedforward_method",
           "DEFAULT_GAMMA_MARGIN"]
