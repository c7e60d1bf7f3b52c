"""Type stubs for the Rust extension ``fimrs._core``."""

from collections.abc import Sequence
from typing import Any, Literal, Self, final, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from typing_extensions import disjoint_base

__all__ = [
    "__version__",
    "FimrsError",
    "NumericalError",
    "QUATERNION_TOLERANCE",
    "RigidBody6",
    "Planar3",
    "TapeModel",
    "Rollout",
    "fisher_information",
    "info_cost",
    "info_gauss_newton",
    "lqr_gains",
    "fly_closed_loop",
    "UKF",
    "UKFHistory",
    "ChangeDetector",
    "QpStage",
    "Tape",
    "_restore_ukf",
]
__version__: str
QUATERNION_TOLERANCE: float
"""Accepted ``| |q| - 1 |`` of a state quaternion; beyond it a state is rejected."""

class FimrsError(ValueError):
    """Invalid input: wrong shape, non-finite or non-physical value, bad option."""

class NumericalError(FimrsError):
    """A numerical failure of a well-posed computation."""

@final
class Rollout:
    """A trajectory and the exact derivatives of the discrete RK4 map."""

    @property
    def x(self) -> NDArray[np.float64]:
        """States ``x_0..x_N``, shape ``(N+1, nx)``."""
    @property
    def A(self) -> NDArray[np.float64]:
        """``A_k = dx_{k+1}/dx_k``, shape ``(N, nx, nx)``."""
    @property
    def B(self) -> NDArray[np.float64]:
        """``B_k = dx_{k+1}/du_k``, shape ``(N, nx, nu)``."""
    @property
    def theta_jac(self) -> NDArray[np.float64]:
        """``dx_{k+1}/dtheta`` through one interval, shape ``(N, nx, ntheta)``."""
    @property
    def phi(self) -> NDArray[np.float64]:
        """Sensitivities ``phi_k = dx_k/dtheta`` from ``x_0``, shape ``(N+1, nx, ntheta)``."""
    @property
    def N(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def substeps(self) -> int: ...
    def __len__(self) -> int: ...

class _Model:
    """Methods shared by the model classes."""

    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def ntheta(self) -> int: ...
    @property
    def state_names(self) -> list[str]: ...
    @property
    def input_names(self) -> list[str]: ...
    @property
    def param_names(self) -> list[str]: ...
    @property
    def measured(self) -> list[int]:
        """Indices of the measured (velocity) states: the rows of ``C``."""
    @property
    def pose_indices(self) -> list[int]:
        """Indices of the pose (non-measured) states."""
    @property
    def quaternion(self) -> int | None:
        """Index of the state's unit quaternion ``(x, y, z, w)``, or None."""
    @property
    def angles(self) -> list[int]:
        """Indices of the angle states (their error wraps at ±π)."""
    @property
    def positions(self) -> list[int]:
        """Indices of the position states."""
    @property
    def positive(self) -> list[int]:
        """Indices of the parameters that must be positive."""
    @property
    def constraints(self) -> list[tuple[str, list[float]]]:
        """Linear constraints ``a @ theta >= 0`` beyond positivity, as ``(name, a)``."""
    @property
    def name(self) -> str:
        """The model's name."""
    def check_physical(self, theta: ArrayLike) -> None:
        """Raise ``FimrsError`` unless ``theta`` is a physical parameter vector."""
    def physical_violation(self, theta: ArrayLike) -> str | None:
        """Why ``theta`` is not physical (expected, then found), or None if it is."""
    def f(self, x: ArrayLike, u: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]:
        """Continuous dynamics ``f(x, u, theta)``, shape ``(nx,)``."""
    def step(
        self,
        x: ArrayLike,
        u: ArrayLike,
        theta: ArrayLike,
        dt: float,
        substeps: int = 1,
        renormalize: bool = True,
    ) -> NDArray[np.float64]:
        """One RK4 interval; the quaternion is re-normalized before and after."""
    def propagate(
        self, x0: ArrayLike, U: ArrayLike, theta: ArrayLike, dt: float, substeps: int = 1
    ) -> NDArray[np.float64]:
        """Plain RK4 over a horizon (no re-normalization), shape ``(N+1, nx)``."""
    def rollout(
        self, x0: ArrayLike, U: ArrayLike, theta: ArrayLike, dt: float, substeps: int = 1
    ) -> Rollout:
        """Rollout with the exact derivatives of the discrete RK4 map."""

@final
class RigidBody6(_Model):
    """The paper's 6DoF free flyer.

    State ``[r(3), q(4: x, y, z, w), v(3), omega(3)]``, input ``[F(3), tau(3)]``,
    parameters ``[m, Ixx, Iyy, Izz]``. ``force_frame="body"`` rotates ``F`` from the
    body frame (``v' = R(q) F / m``).

    ``inertia="full"``: parameters ``[m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``,
    the centre of mass ``c`` relative to the body origin (the tracked point, where
    ``F`` and ``tau`` act) in body axes and the inertia tensor about the centre of mass
    in body axes by its entries (``Ixy`` is its ``(0, 1)`` entry, ``-∫xy dm``).
    Newton-Euler about the origin: ``I_C w' = tau - c x F_b - w x (I_C w)``,
    ``v' = F / m + R (c x w' - w x (w x c))``. ``c`` and the products may be of either
    sign; ``check_physical`` requires a physical inertia tensor.

    Parameters
    ----------
    force_frame : {"inertial", "body"}, optional
        Frame of the force input ``F``: inertial (the paper's equations, default) or
        body-fixed thrusters.
    inertia : {"principal", "full"}, optional
        Parameters: mass and principal inertias about the centre of mass (4, default),
        or mass, centre-of-mass offset and the full inertia tensor (10).

    Examples
    --------
    >>> import numpy as np, fimrs
    >>> m = fimrs.RigidBody6("body")
    >>> x = np.zeros(13); x[6] = 1.0
    >>> round(float(m.step(x, [1, 0, 0, 0, 0, 0], [10.0, 1, 1, 1], 1.0)[7]), 12)  # F t / m
    0.1
    """

    def __new__(
        cls,
        force_frame: Literal["inertial", "body"] = "inertial",
        inertia: Literal["principal", "full"] = "principal",
    ) -> Self: ...
    @property
    def force_frame(self) -> Literal["inertial", "body"]: ...
    @property
    def inertia(self) -> Literal["principal", "full"]: ...

@final
class Planar3(_Model):
    """The paper's 3DoF planar free flyer: state ``[px, py, psi, vx, vy, wz]``,
    input ``[Fx, Fy, tz]``, parameters ``[m, Izz]``."""

    def __new__(cls) -> Self: ...

@disjoint_base
class TapeModel(_Model):
    """A model whose continuous dynamics ``f(x, u, theta)`` are a :class:`Tape`.

    Every kernel (RK4 and its exact derivatives, sensitivities, Fisher information, the
    information cost and its gradient, the UKF, the NMPC's QP stage) runs the tape as it
    runs the built-in models. Subclass it from Python (``fimrs.CasadiModel`` does) and call
    ``super().__new__(cls, tape, measured, ...)``.

    ``positive=None`` means every parameter must be positive; a parameter not in
    ``positive`` may take either sign (the UKF estimates it in plain, not log,
    coordinates). ``constraints`` are ``(name, a)`` pairs meaning ``a @ theta >= 0``.
    Defaults: ``angles``, ``positions`` and ``constraints`` empty, ``name`` ``"TapeModel"``;
    names ``x0.., u0.., theta0..``. Sizes: ``nx <= 32``, ``nu <= 32``,
    ``ntheta <= 16``, and the states ``f`` depends on plus ``nu + ntheta`` at most 64.
    """

    def __new__(
        cls,
        tape: Tape,
        measured: Sequence[int],
        quaternion: int | None = None,
        angles: Sequence[int] = ...,
        positions: Sequence[int] = ...,
        positive: Sequence[int] | None = None,
        constraints: Sequence[tuple[str, Sequence[float]]] = ...,
        name: str = ...,
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        param_names: Sequence[str] | None = None,
    ) -> Self: ...
    @property
    def tape(self) -> Tape:
        """The tape of ``f(x, u, theta)``."""
    @property
    def cyclic(self) -> list[int]:
        """States ``f`` does not depend on (their columns of ``A`` are unit vectors)."""
    def __reduce__(self) -> tuple[Any, ...]: ...

def fisher_information(
    rollout: Rollout,
    Sigma: ArrayLike,
    prior_information: ArrayLike | None = None,
    weights: ArrayLike | float | None = None,
) -> NDArray[np.float64]:
    """Accumulated Fisher information ``F_1..F_N``, shape ``(N, ntheta, ntheta)``.

    ``F_i = prior + sum_{k=1..i} w_k phi_k^T C^T Sigma^-1 C phi_k`` with ``C`` selecting
    the model's measured states.

    Parameters
    ----------
    rollout : Rollout
        A rollout with sensitivities (``model.rollout``); ``phi_k`` is its ``phi[k]``,
        the sensitivity ``d x_k / d theta`` of node ``k``.
    Sigma : array_like, shape (ny, ny)
        Measurement noise covariance of the measured states (symmetric positive
        definite).
    prior_information : array_like, shape (ntheta, ntheta), optional
        ``P_theta^-1`` of the estimator's prior (symmetric positive semi-definite);
        default zero.
    weights : float or array_like, shape (N,), optional
        Measurements per interval ``w_k`` (default 1), non-negative.

    Returns
    -------
    ndarray, shape (N, ntheta, ntheta)
        ``F_1..F_N``, symmetric.

    Raises
    ------
    FimrsError
        Wrong shapes, non-finite values, a ``Sigma`` that is not positive definite.
    """

@overload
def info_cost(
    model: _Model,
    x0: ArrayLike,
    U: ArrayLike,
    theta: ArrayLike,
    dt: float,
    Sigma: ArrayLike,
    prior_information: ArrayLike | None = None,
    criterion: Literal["A", "D", "E", "a", "d", "e"] = "A",
    accumulate: Literal["sum", "terminal"] = "sum",
    substeps: int = 1,
    *,
    weights: ArrayLike | float | None = None,
    scale: ArrayLike | None = None,
    mask: Sequence[bool] | None = None,
    gradient: Literal[True] = True,
) -> tuple[float, NDArray[np.float64]]: ...
@overload
def info_cost(
    model: _Model,
    x0: ArrayLike,
    U: ArrayLike,
    theta: ArrayLike,
    dt: float,
    Sigma: ArrayLike,
    prior_information: ArrayLike | None = None,
    criterion: Literal["A", "D", "E", "a", "d", "e"] = "A",
    accumulate: Literal["sum", "terminal"] = "sum",
    substeps: int = 1,
    *,
    weights: ArrayLike | float | None = None,
    scale: ArrayLike | None = None,
    mask: Sequence[bool] | None = None,
    gradient: Literal[False],
) -> tuple[float, None]: ...
@overload
def info_cost(
    model: _Model,
    x0: ArrayLike,
    U: ArrayLike,
    theta: ArrayLike,
    dt: float,
    Sigma: ArrayLike,
    prior_information: ArrayLike | None = None,
    criterion: Literal["A", "D", "E", "a", "d", "e"] = "A",
    accumulate: Literal["sum", "terminal"] = "sum",
    substeps: int = 1,
    *,
    weights: ArrayLike | float | None = None,
    scale: ArrayLike | None = None,
    mask: Sequence[bool] | None = None,
    gradient: bool,
) -> tuple[float, NDArray[np.float64] | None]:
    """The information cost (without γ) and its exact gradient with respect to ``U``.

    The criterion of the accumulated Fisher information (:func:`fisher_information`) of
    the rollout of ``U`` from ``x0``: ``sum_i crit(F~_i)`` (``accumulate="sum"``) or
    ``crit(F~_N)`` (``"terminal"``), with ``F~ = D F D`` and ``crit`` the A (``tr F~^-1``),
    D (``log det F~^-1``) or E (``lambda_max(F~^-1)``) criterion. The gradient comes from
    one forward pass on dual numbers and one reverse sweep, exact (no finite differences).

    Parameters
    ----------
    model : RigidBody6, Planar3 or TapeModel
        The dynamics.
    x0 : array_like, shape (nx,)
        Initial state.
    U : array_like, shape (N, nu)
        Inputs.
    theta : array_like, shape (ntheta,)
        Parameters (physical).
    dt : float
        Interval length (s).
    Sigma : array_like, shape (ny, ny)
        Covariance of the measured states (SPD).
    prior_information : array_like, shape (ntheta, ntheta), optional
        Added to every ``F_i`` (the estimator's ``P_theta^-1``).
    criterion : {"A", "D", "E"}
        Optimality criterion (either case).
    accumulate : {"sum", "terminal"}
        Sum over the horizon or the last stage only.
    substeps : int
        RK4 substeps per interval.
    weights : float or array_like, shape (N,), optional
        Measurement weights ``w_k`` (e.g. ``dt / dt_meas``).
    scale : array_like, shape (ntheta,), optional
        ``D`` in ``F~ = D F D``; ``1 / theta`` makes the criterion relative uncertainty.
    mask : sequence of bool, shape (ntheta,), optional
        Parameters that count: the criterion is taken of their marginal covariance.
    gradient : bool
        Compute the gradient. With ``True`` (the default) the result is
        ``(value, grad)``; with ``False`` it is ``(value, None)``.

    Returns
    -------
    value : float
    grad : ndarray, shape (N, nu), or None
        ``d value / dU``; None when ``gradient=False``.

    Raises
    ------
    FimrsError
        Bad shapes, non-finite values, non-positive parameters, ``Sigma`` not SPD.
    NumericalError
        An ``F_i`` is not positive definite (no prior and too little excitation).
    """

def info_gauss_newton(
    model: _Model,
    x0: ArrayLike,
    U: ArrayLike,
    theta: ArrayLike,
    dt: float,
    Sigma: ArrayLike,
    prior_information: ArrayLike | None = None,
    accumulate: Literal["sum", "terminal"] = "sum",
    substeps: int = 1,
    *,
    weights: ArrayLike | float | None = None,
    scale: ArrayLike | None = None,
    mask: Sequence[bool] | None = None,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Newton residuals of the A-criterion information cost.

    Returns ``(value, grad, residuals, jacobian)``: ``value = r @ r``,
    ``grad = 2 J^T r`` of shape ``(N, nu)``, ``r`` of shape ``(n_r,)`` and
    ``J = dr/dU`` of shape ``(n_r, N * nu)``.
    """

def lqr_gains(H: ArrayLike, Hu: ArrayLike, At: ArrayLike, Bt: ArrayLike) -> NDArray[np.float64]:
    """Gains ``K_k`` (``du_k = K_k dx_k``, shape ``(N, nu, ne)``) of the unconstrained LQ
    problem with state weights ``H (N, ne, ne)``, input weight ``Hu (nu, nu)`` and dynamics
    ``At (N, ne, ne)``, ``Bt (N, ne, nu)``, by the backward Riccati recursion."""

def fly_closed_loop(
    model: _Model,
    x: ArrayLike,
    U: ArrayLike,
    K: ArrayLike,
    X_ref: ArrayLike,
    theta: ArrayLike,
    dt: float,
    u_min: ArrayLike,
    u_max: ArrayLike,
    substeps: int = 1,
) -> NDArray[np.float64]:
    """``u_j = clip(U_j + K_j (x_j - X_ref_j), u_min, u_max)`` flown on the model from ``x``
    (quaternion re-normalized at every step); the inputs, shape ``(N, nu)``."""

@final
class UKFHistory:
    """Estimates after each step of ``UKF.batch_filter`` (row ``k``: after update ``k``)."""

    @property
    def x(self) -> NDArray[np.float64]:
        """Joint means ``[v, theta]``, shape ``(K, n)``."""
    @property
    def P(self) -> NDArray[np.float64]:
        """Joint covariances, shape ``(K, n, n)``."""
    @property
    def theta(self) -> NDArray[np.float64]:
        """Parameter estimates, shape ``(K, ntheta)``."""
    @property
    def P_theta(self) -> NDArray[np.float64]:
        """Parameter covariances, shape ``(K, ntheta, ntheta)``."""
    @property
    def theta_std(self) -> NDArray[np.float64]:
        """Parameter standard deviations, shape ``(K, ntheta)``."""
    @property
    def nis(self) -> NDArray[np.float64]: ...
    @property
    def log_likelihood(self) -> NDArray[np.float64]: ...
    @property
    def accepted(self) -> NDArray[np.bool_]:
        """False where the gate rejected the measurement."""
    @property
    def steps(self) -> int: ...
    def __len__(self) -> int: ...

@final
class ChangeDetector:
    """Detection of unannounced parameter changes on a UKF's innovations.

    Pass one to ``UKF(..., detector=...)``. After every accepted measurement the filter
    runs a generalized likelihood ratio (GLR) test for a jump of the parameters at an
    unknown time (``channels`` onsets staggered over ``window`` measurements) and a test
    of the sum of the last ``window`` normalized innovations squared, each at level
    ``1 / (false_alarm_interval * (channels + 1))``: a filter whose model is right raises
    at most one false alarm per ``false_alarm_interval`` measurements on average. On an
    alarm the filter adds its prior parameter covariance back, records the event in
    ``UKF.events``, and the detector holds off for ``holdoff`` measurements.

    Parameters
    ----------
    false_alarm_interval : float, optional
        Mean number of measurements between false alarms (at least 1).
    window : int, optional
        Window of the NIS test and the longest onset the GLR looks back (at least 2).
    channels : int, optional
        Staggered GLR onsets within the window (1 to ``window``).
    holdoff : int or None, optional
        Measurements without alarms after an alarm or an announced change (None:
        ``window``).
    """

    def __new__(
        cls,
        *,
        false_alarm_interval: float = 36000.0,
        window: int = 50,
        channels: int = 10,
        holdoff: int | None = None,
    ) -> Self: ...
    @property
    def false_alarm_interval(self) -> float: ...
    @property
    def window(self) -> int: ...
    @property
    def channels(self) -> int: ...
    @property
    def holdoff(self) -> int: ...

@final
class UKF:
    """Unscented Kalman filter for the velocities and mass/inertia parameters of a model.

    Joint state ``x = [v, theta]``: the model's measured (velocity) states, then its
    parameters (RigidBody6: 10, Planar3: 5). ``predict`` propagates every sigma point with
    the model's RK4 from the known pose; the parameters follow a random walk. ``update``
    uses ``y = v + w``, ``w ~ N(0, R)``. The filter runs on ``[v, log theta]`` for the
    parameters that must be positive (so every sigma point is physical) and projects the
    mean onto violated triangle inequalities of the principal inertias. Every operation
    either succeeds or leaves the filter unchanged.

    Parameters
    ----------
    model : RigidBody6, Planar3 or TapeModel
        The dynamics model.
    theta0 : array_like, shape (ntheta,)
        Initial parameter estimate, physical (``model.check_physical``).
    P_theta0 : array_like, shape (ntheta, ntheta)
        Prior covariance of ``theta`` (SPD); wide priors are well posed.
    velocity0 : array_like, shape (ny,), optional
        Initial velocity estimate (default zeros).
    P_velocity0 : array_like, shape (ny, ny), optional
        Initial velocity covariance (default ``R``).
    Q : array_like, shape (n, n), optional
        Process noise of ``[v, theta]`` per ``predict`` (default
        ``diag(1e-2 R, (1e-5 theta0)**2)``).
    R : array_like, shape (ny, ny)
        Measurement noise covariance (SPD). Required.
    alpha, beta, kappa : float, optional
        Van der Merwe sigma-point parameters (``0 < alpha <= 1``, ``beta >= 0``,
        ``n + kappa > 0``).
    substeps : int, optional
        RK4 substeps per ``predict`` interval.
    gate : float or None, optional
        Innovation gate: a measurement whose NIS exceeds the chi-square quantile of this
        probability is rejected and leaves the filter unchanged. None accepts every
        measurement.
    reacquire : int or None, optional
        After this many consecutive gated measurements the next one that fails the gate
        re-acquires the velocities (their covariance is widened and it is used). None
        never re-acquires.
    nis_window : int, optional
        Window (measurements) of the consistency monitor, see :meth:`consistency`.
    detector : ChangeDetector or None, optional
        Detect unannounced parameter changes; None assumes constant parameters.

    Raises
    ------
    FimrsError
        Bad shapes, a non-physical ``theta0``, a covariance that is not SPD.
    """

    def __new__(
        cls,
        model: _Model,
        theta0: ArrayLike,
        P_theta0: ArrayLike,
        *,
        velocity0: ArrayLike | None = None,
        P_velocity0: ArrayLike | None = None,
        Q: ArrayLike | None = None,
        R: ArrayLike,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        substeps: int = 1,
        gate: float | None = 0.9999,
        reacquire: int | None = 10,
        nis_window: int = 100,
        detector: ChangeDetector | None = None,
    ) -> Self: ...
    def predict(self, u: ArrayLike, dt: float, pose: ArrayLike) -> None:
        """Time update over ``dt`` from the known pose at the start of the interval."""
    def update(self, y: ArrayLike, R: ArrayLike | None = None) -> bool:
        """Measurement update; False if the gate rejected ``y`` (state unchanged).

        ``R`` is this measurement's own noise covariance ``(ny, ny)`` (SPD; default the
        filter's ``R``, which it does not change).
        """
    def batch_filter(
        self, U: ArrayLike, poses: ArrayLike, Y: ArrayLike, dt: ArrayLike | float
    ) -> UKFHistory:
        """``predict``/``update`` over a recorded sequence without the GIL; all or nothing."""
    def nees(self, x_true: ArrayLike) -> float:
        """Normalized estimation error squared of a true ``[v, theta]``."""
    def copy(self) -> UKF: ...
    def __copy__(self) -> UKF: ...
    def __reduce__(self) -> tuple[Any, ...]:
        """Pickles as its model and a snapshot of its complete state."""
    @property
    def theta(self) -> NDArray[np.float64]: ...
    @property
    def P_theta(self) -> NDArray[np.float64]: ...
    @property
    def theta_std(self) -> NDArray[np.float64]: ...
    @property
    def x(self) -> NDArray[np.float64]: ...
    @property
    def velocity(self) -> NDArray[np.float64]:
        """The velocity estimate ``x[:ny]``, shape ``(ny,)``."""
    @property
    def P_velocity(self) -> NDArray[np.float64]:
        """Its covariance ``P[:ny, :ny]``, shape ``(ny, ny)``."""
    @property
    def P(self) -> NDArray[np.float64]: ...
    @property
    def x_filter(self) -> NDArray[np.float64]:
        """Mean in the filter's coordinates ``[v, log theta]``."""
    @property
    def P_filter(self) -> NDArray[np.float64]: ...
    @property
    def nis(self) -> float:
        """NIS of the last update (NaN before the first)."""
    @property
    def log_likelihood(self) -> float: ...
    @property
    def gated(self) -> bool: ...
    @property
    def n_gated(self) -> int: ...
    @property
    def n_projected(self) -> int: ...
    @property
    def n_updates(self) -> int: ...
    @property
    def n_reacquired(self) -> int: ...
    @property
    def reacquired(self) -> bool: ...
    @property
    def reacquire(self) -> int | None: ...
    @property
    def nis_window(self) -> int: ...
    def consistency(self) -> dict[str, Any]:
        """Windowed NIS and gate statistics of the last ``nis_window`` measurements."""
    def reset_parameters(self, theta: ArrayLike | None = None, *, P_theta: ArrayLike) -> None:
        """An announced change: new estimate (kept if None) and covariance, uncorrelated
        with the velocities; a change detector restarts."""
    def inflate_parameters(self, factor: float) -> None:
        """An announced change of unknown size: parameter covariance times ``factor`` (≥ 1)."""
    @property
    def events(self) -> list[dict[str, Any]]:
        """Detected changes: ``update``, ``test``, ``statistic``, ``threshold``, ``onset``,
        ``jump``."""
    @property
    def detector(self) -> ChangeDetector | None: ...
    @property
    def detector_state(self) -> dict[str, float] | None:
        """``glr``, ``glr_threshold``, ``nis_sum``, ``nis_threshold``, ``holdoff``."""
    @property
    def gate(self) -> float | None: ...
    @property
    def gate_threshold(self) -> float | None: ...
    @property
    def Wm(self) -> NDArray[np.float64]: ...
    @property
    def Wc(self) -> NDArray[np.float64]: ...
    @property
    def alpha(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def kappa(self) -> float: ...
    @property
    def substeps(self) -> int: ...
    @property
    def Q(self) -> NDArray[np.float64]: ...
    @property
    def R(self) -> NDArray[np.float64]:
        """Measurement noise covariance of updates given none, ``(ny, ny)``; settable."""
    @R.setter
    def R(self, value: ArrayLike) -> None: ...
    @property
    def model(self) -> _Model: ...
    @property
    def dim_x(self) -> int: ...
    @property
    def dim_y(self) -> int: ...

@final
class QpStage:
    """Every decoupled QP group of one NMPC's SQP subproblem, solved in one call.

    Group ``(sx, su)`` has the variables ``z = [δu_0, δx_1, δu_1, …, δu_{N-1}, δx_N]``
    restricted to its error-state indices ``sx`` and input indices ``su``; the QP is
    ``min Σ ½ δxᵀ H_k δx + h_kᵀ δx + ½ δuᵀ H_u δu + g_kᵀ δu`` subject to the error-state
    dynamics, ``lo_k <= δu_k <= hi_k`` and the linearized keep-out half-spaces. The
    sparsity is fixed by the boolean patterns; Clarabel's data is updated in place.

    Parameters
    ----------
    horizon : int
        Number of intervals ``N``.
    groups : sequence of (array_like of int, array_like of int)
        The groups' ``(sx, su)``; an input belongs to at most one group.
    Hx_pat, Hu_pat, A_pat, B_pat : array_like of bool
        Patterns of ``H_k`` ``(ne, ne)``, ``H_u`` ``(nu, nu)``, ``Ã_k`` ``(ne, ne)`` and
        ``B̃_k`` ``(ne, nu)``.
    pos : array_like of int
        Error-state indices of the position.
    n_keep_out : int, optional
        Number of keep-out spheres ``S``.
    tol : float, optional
        Clarabel's gap, feasibility and KKT-ratio tolerance.
    max_iter : int, optional
        Clarabel's iteration cap.
    lift_rank : int, optional
        Rank ``r`` of a low-rank input Hessian ``L Lᵀ`` lifted as ``w = Lᵀ δU`` (``r``
        variables after the stage variables, ``r`` equality rows after the dynamics).
    rate_limits : bool, optional
        Rows ``rate_lo_k <= δu_k − δu_{k−1} <= rate_hi_k`` after the keep-out rows.
    soft : array_like of int, optional
        Soft-bounded error-state indices: slacks ``s >= 0`` with the linear cost
        ``soft_weight`` and rows ``δx − s <= soft_hi``, ``−δx − s <= −soft_lo``,
        ``−s <= 0`` after the rate rows (the layout of :class:`fimrs.qp.HorizonQP`).
    parallel : bool, optional
        Solve the groups on two threads, split by size (the results do not depend on
        it); also the attribute :attr:`parallel`.
    solver : {"clarabel", "riccati"}, optional
        The interior-point method of the groups whose only inequalities are their input
        bounds: Clarabel on the sparse KKT system, or Mehrotra's predictor-corrector
        whose Newton steps are Riccati recursions (same tolerance semantics; groups
        with keep-out rows or optional blocks always use Clarabel).
    """

    parallel: bool
    def __new__(
        cls,
        horizon: int,
        groups: Sequence[tuple[ArrayLike, ArrayLike]],
        Hx_pat: ArrayLike,
        Hu_pat: ArrayLike,
        A_pat: ArrayLike,
        B_pat: ArrayLike,
        pos: ArrayLike,
        n_keep_out: int = 0,
        *,
        tol: float = 1e-06,
        max_iter: int = 100,
        lift_rank: int = 0,
        rate_limits: bool = False,
        soft: ArrayLike | None = None,
        parallel: bool = True,
        solver: Literal["clarabel", "riccati"] = "clarabel",
    ) -> Self: ...
    def solve(
        self,
        H: ArrayLike,
        h: ArrayLike,
        Hu: ArrayLike,
        g: ArrayLike,
        At: ArrayLike,
        Bt: ArrayLike,
        lo: ArrayLike,
        hi: ArrayLike,
        ko_normals: ArrayLike | None = None,
        ko_rhs: ArrayLike | None = None,
        lift: ArrayLike | None = None,
        rate_lo: ArrayLike | None = None,
        rate_hi: ArrayLike | None = None,
        soft_lo: ArrayLike | None = None,
        soft_hi: ArrayLike | None = None,
        soft_weight: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64], float, int, bool, str]:
        """Solve every group: ``(dU (N, nu), objective, IPM iterations, ok, status)``.

        Parameters
        ----------
        H : ndarray, shape (N, ne, ne)
            Stage Hessians of ``δx_1..δx_N``.
        h : ndarray, shape (N, ne)
            Their linear terms.
        Hu : ndarray, shape (nu, nu)
            Input Hessian.
        g : ndarray, shape (N, nu)
            Input linear terms.
        At, Bt : ndarray, shapes (N, ne, ne), (N, ne, nu)
            Error-state dynamics.
        lo, hi : ndarray, shape (N, nu)
            Finite bounds of ``δu``.
        ko_normals : ndarray, shape (S, N, ne), optional
            Keep-out normals (required when ``n_keep_out > 0``).
        ko_rhs : ndarray, shape (S, N), optional
            Keep-out offsets.
        lift : ndarray, shape (N, nu, r), optional
            Factor ``L`` of the lifted input Hessian (absent: zero).
        rate_lo, rate_hi : ndarray, shape (N, nu), optional
            Bounds of ``δu_k − δu_{k−1}`` (required with ``rate_limits``).
        soft_lo, soft_hi : ndarray, shape (N, ne), optional
            Soft bounds of ``δx_k`` (required with ``soft``).
        soft_weight : ndarray, shape (ne,), optional
            Penalty per soft-bounded error state (required with ``soft``).

        Returns
        -------
        dU : ndarray, shape (N, nu)
            Input steps (zeros unless ``ok``).
        objective : float
            Sum of the groups' ``½ zᵀ P z + qᵀ z`` (NaN unless ``ok``).
        iterations : int
            Interior-point iterations summed over the groups.
        ok : bool
            Every group solved.
        status : str
            ``"Solved"`` or Clarabel's status of the first failed group.
        """
    def set_objective(
        self,
        model: _Model,
        goal: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        u_min: ArrayLike,
        u_max: ArrayLike,
        Q_terminal: ArrayLike | None = None,
        centers: ArrayLike | None = None,
        radii: ArrayLike | None = None,
        *,
        X_ref: ArrayLike | None = None,
        U_ref: ArrayLike | None = None,
        attitude_error: str = "rotvec",
    ) -> None:
        """Set the objective that :meth:`assemble` builds the QP data from.

        Parameters
        ----------
        model : RigidBody6, Planar3 or TapeModel
            The dynamics; its description (``quaternion``, ``angles``, ``positions``)
            selects the error-state coordinates.
        goal : array_like, shape (nx,)
        Q : array_like, shape (ne, ne)
            Error weight.
        R : array_like, shape (nu, nu)
            Input weight.
        u_min, u_max : array_like, shape (nu,)
            Input bounds.
        Q_terminal : array_like, shape (ne, ne), optional
            Extra weight of the last error.
        centers : array_like, shape (S, npos), optional
            Keep-out centers (required when ``n_keep_out > 0``).
        radii : array_like, shape (S,), optional
            Keep-out radii.
        X_ref : array_like, shape (N, nx), optional
            Targets of the nodes ``x_1..x_N`` (default: the goal).
        U_ref : array_like, shape (N, nu), optional
            Input reference (default: zero).
        attitude_error : {"rotvec", "quaternion"}, optional
            The attitude error of a model with a quaternion.
        """
    def assemble(
        self,
        x: ArrayLike,
        A: ArrayLike,
        B: ArrayLike,
        U: ArrayLike,
        g_info: ArrayLike,
        rho: float,
        trust: float,
    ) -> None:
        """Assemble the QP data of one SQP iteration from a rollout.

        Parameters
        ----------
        x : ndarray, shape (N+1, nx)
            The rollout's states.
        A, B : ndarray, shapes (N, nx, nx), (N, nx, nu)
            Its discrete Jacobians.
        U : ndarray, shape (N, nu)
            The rollout's inputs.
        g_info : ndarray, shape (N, nu)
            Weighted gradient of the information cost.
        rho : float
            Proximal weight (``H_u = 2 (R + ρ I)``).
        trust : float
            Trust region as a fraction of the input range.
        """
    def solve_at(
        self,
        x: ArrayLike,
        A: ArrayLike,
        B: ArrayLike,
        U: ArrayLike,
        g_info: ArrayLike,
        rho: float,
        trust: float,
    ) -> tuple[NDArray[np.float64], float, int, bool, str, NDArray[np.float64]]:
        """:meth:`assemble` then :meth:`solve_assembled` in one call.

        Returns ``(dU, objective, iterations, ok, status, gradient)``: the first five as
        :meth:`solve` (``status`` is ``"NonFiniteData"`` and nothing is solved when the
        assembled data is not finite), then the reduced gradient ``∇_U J`` ``(N, nu)``
        of the QP model at ``δU = 0``.
        """
    def tracking(self, X: ArrayLike, U: ArrayLike) -> float:
        """The objective's tracking cost at states ``X (N+1, nx)`` and inputs ``U (N, nu)``."""
    @property
    def reduced_gradient(self) -> NDArray[np.float64]:
        """The reduced gradient ``∇_U J`` of the last :meth:`assemble`, ``(N, nu)``."""
    def solve_assembled(self) -> tuple[NDArray[np.float64], float, int, bool, str]:
        """Solve the data of the last :meth:`assemble`; returns as :meth:`solve`."""
    @property
    def assembled(self) -> tuple[NDArray[np.float64] | None, ...]:
        """The arrays of the last :meth:`assemble` in the argument order of :meth:`solve`."""
    @property
    def groups(self) -> list[tuple[NDArray[np.int64], NDArray[np.int64]]]:
        """The groups as ``(error-state indices, input indices)``."""
    @property
    def horizon(self) -> int: ...
    @property
    def ne(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def n_keep_out(self) -> int: ...
    @property
    def lift_rank(self) -> int: ...
    @property
    def rate_limits(self) -> bool: ...
    @property
    def soft(self) -> NDArray[np.int64]: ...
    @property
    def sizes(self) -> list[tuple[int, int]]:
        """``(variables, constraint rows)`` of every group's QP."""

@final
class Tape:
    """The tape of ``y = f(x, u, theta)`` read from a casadi ``SX`` function."""

    def __new__(
        cls,
        sizes: tuple[int, int, int],
        n_out: int,
        instructions: list[tuple[str, list[int], list[int], float]],
    ) -> Self: ...
    @property
    def sizes(self) -> tuple[int, int, int]: ...
    @property
    def n_out(self) -> int: ...
    def __len__(self) -> int: ...
    def eval(self, x: ArrayLike, u: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]: ...
    def jacobian(
        self, x: ArrayLike, u: ArrayLike, theta: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
    def vjp(
        self, x: ArrayLike, u: ArrayLike, theta: ArrayLike, lam: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...

def _restore_ukf(model: _Model, state: bytes) -> UKF:
    """The filter of ``model`` in the state ``state`` (the bytes of ``UKF.__reduce__``)."""
