"""Gaussian mixture regression (GMR) with per-component anomaly thresholds (paper eqs. 1-3).

Notation (paper, Sec. "Probabilistic anomaly detection"): a skill's feature vector
``xi = [xi_I, xi_O]`` is modelled as a GMM ``sum_k pi_k N(mu_k, Sigma_k)`` (eq. 2). Given the
measured inputs ``x = xi_I``, GMR returns the moment-matched Gaussian of the outputs::

    h_k(x)   = pi_k N(x | mu_I,k, Sigma_II,k) / sum_j pi_j N(x | mu_I,j, Sigma_II,j)
    m_k(x)   = mu_O,k + A_k (x - mu_I,k),     A_k = Sigma_OI,k Sigma_II,k^-1
    S_k      = Sigma_OO,k - A_k Sigma_IO,k
    mu_O(x)  = sum_k h_k m_k
    Sigma_O  = sum_k h_k (S_k + (m_k - mu_O)(m_k - mu_O)^T)

and the Mahalanobis distance of the measured outputs (eq. 3) is computed per output modality with
that modality's diagonal block of ``Sigma_O``. ``D_max^k`` is the largest training distance among
the samples whose argmax input responsibility is ``k``.

Everything that does not depend on ``x`` is precomputed once (the stacked input whitening
matrices ``L_k^-1``, log normalisers, regression matrices and ``S_k``), so one step is a single
matrix-vector product, a log-sum-exp and one small linear solve.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

# A training distance is never exactly zero in practice; the floor keeps epsilon finite for a
# degenerate component (e.g. a constant output) instead of dividing by zero.
_D_MAX_FLOOR = 1e-12


@dataclass(frozen=True)
class GMRSpec:
    """Which feature groups a skill's GMR regresses on which.

    Attributes:
        inputs: Feature groups (keys of ``Observation.features``) conditioned on, in order,
            e.g. ``("pos_rel", "rot_rel")`` (box grasping) or ``("progress",)`` (pouring).
        outputs: Output modalities, each a tuple of feature groups, e.g.
            ``{"force": ("force",), "distance": ("pos_rel",)}``. Each modality gets its own
            Mahalanobis distance and threshold (the paper's "per sensor modality").
        n_components: Number of mixture components K.
        reg_covar: Added to the covariance diagonals during EM (sklearn's ``reg_covar``), in the
            squared units of the features.
        max_iter: EM iterations.
        noise: Per feature group, the standard deviation (its units) below which no component
            may be certain: ``noise[g]^2`` is added to the diagonal of every component's
            covariance after EM. With a handful of demonstrations EM makes components far
            tighter than the sensors are repeatable; the floor keeps thresholds honest.
        min_threshold: Lower bound on every ``D_max^k`` (the paper's is the largest training
            distance; 0 keeps exactly that). A few consistent demonstrations give thresholds
            well below 1 sigma of the floored covariance, which then flag ordinary noise.
    """

    inputs: tuple[str, ...]
    outputs: Mapping[str, tuple[str, ...]]
    n_components: int
    reg_covar: float = 1e-6
    max_iter: int = 200
    noise: Mapping[str, float] = field(default_factory=dict)
    min_threshold: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "outputs", {m: tuple(g) for m, g in dict(self.outputs).items()})
        object.__setattr__(self, "noise", {g: float(v) for g, v in dict(self.noise).items()})
        if not self.inputs:
            raise ValueError("GMRSpec.inputs: need at least one input feature group")
        if not self.outputs or any(not g for g in self.outputs.values()):
            raise ValueError("GMRSpec.outputs: need at least one modality, each with >= 1 group")
        out_groups = [g for gs in self.outputs.values() for g in gs]
        groups = list(self.inputs) + out_groups
        if len(set(groups)) != len(groups):
            raise ValueError(
                f"GMRSpec: a feature group appears twice in inputs/outputs: {groups}; "
                "each group is either an input or belongs to exactly one output modality"
            )
        if int(self.n_components) < 1:
            raise ValueError(f"GMRSpec.n_components must be >= 1, got {self.n_components}")
        if not self.reg_covar > 0:
            raise ValueError(f"GMRSpec.reg_covar must be > 0, got {self.reg_covar}")

    @property
    def output_groups(self) -> tuple[str, ...]:
        """All output groups, modality by modality, in the order of the output vector."""
        return tuple(g for gs in self.outputs.values() for g in gs)

    def to_dict(self) -> dict:
        """A JSON-serialisable form (round-trips through :meth:`from_dict`)."""
        return {
            "inputs": list(self.inputs),
            "outputs": {m: list(g) for m, g in self.outputs.items()},
            "n_components": int(self.n_components),
            "reg_covar": float(self.reg_covar),
            "max_iter": int(self.max_iter),
            "noise": dict(self.noise),
            "min_threshold": float(self.min_threshold),
        }

    @staticmethod
    def from_dict(d: Mapping) -> GMRSpec:
        """Inverse of :meth:`to_dict`."""
        return GMRSpec(
            inputs=tuple(d["inputs"]),
            outputs={m: tuple(g) for m, g in d["outputs"].items()},
            n_components=int(d["n_components"]),
            reg_covar=float(d["reg_covar"]),
            max_iter=int(d.get("max_iter", 200)),
            noise=dict(d.get("noise", {})),
            min_threshold=float(d.get("min_threshold", 0.0)),
        )


class GMRStep(NamedTuple):
    """Result of conditioning on one input vector.

    Attributes:
        d_m: Mahalanobis distance per modality (eq. 3), in modality order.
        k: Index of the component with the highest input responsibility.
    """

    d_m: list[float]
    k: int


_ONE = np.ones(1)


def _quad_form(mom: list[float], mu: list[float], e: list[float]) -> float:
    """``e^T Sigma^-1 e`` with ``Sigma = M - mu mu^T``, M given as its upper triangle.

    Blocks of up to 3 dimensions (force, position: the common case) use a closed-form LDL^T in
    plain Python, which is several times faster than a NumPy call on such tiny matrices.

    Returns NaN when ``Sigma`` is not positive definite (a pivot <= 0 or NaN). A conditional
    covariance always is, so that only happens when float64 broke down, e.g. on features so
    large that ``M - mu mu^T`` cancels to noise; the caller refuses NaN instead of reading a
    meaningless distance (possibly 0, "normal").
    """
    n = len(e)
    if n == 1:
        a = mom[0] - mu[0] * mu[0]
        if not a > 0.0:
            return math.nan
        return e[0] * e[0] / a
    if n == 2:
        a = mom[0] - mu[0] * mu[0]
        if not a > 0.0:
            return math.nan
        b = mom[1] - mu[0] * mu[1]
        d = mom[2] - mu[1] * mu[1]
        l10 = b / a
        d1 = d - l10 * b
        if not d1 > 0.0:
            return math.nan
        y1 = e[1] - l10 * e[0]
        return e[0] * e[0] / a + y1 * y1 / d1
    if n == 3:
        a = mom[0] - mu[0] * mu[0]
        if not a > 0.0:
            return math.nan
        b = mom[1] - mu[0] * mu[1]
        c = mom[2] - mu[0] * mu[2]
        d = mom[3] - mu[1] * mu[1]
        f = mom[4] - mu[1] * mu[2]
        g = mom[5] - mu[2] * mu[2]
        l10, l20 = b / a, c / a
        d1 = d - l10 * b
        if not d1 > 0.0:
            return math.nan
        l21 = (f - l20 * b) / d1
        d2 = g - l20 * c - l21 * l21 * d1
        if not d2 > 0.0:
            return math.nan
        y1 = e[1] - l10 * e[0]
        y2 = e[2] - l20 * e[0] - l21 * y1
        return e[0] * e[0] / a + y1 * y1 / d1 + y2 * y2 / d2
    cov = np.empty((n, n))
    iu = np.triu_indices(n)
    cov[iu] = mom
    cov.T[iu] = mom
    mu_a, e_a = np.asarray(mu), np.asarray(e)
    cov -= np.outer(mu_a, mu_a)
    try:
        chol = np.linalg.cholesky(cov)  # fails exactly when cov is not positive definite
    except np.linalg.LinAlgError:
        return math.nan
    y = np.linalg.solve(chol, e_a)
    return float(y @ y)


@dataclass
class GMRModel:
    """A fitted per-skill GMR model. Build with :func:`fit_gmr` or :meth:`from_gmm`.

    Attributes:
        spec: The feature split.
        group_dims: Dimension of every input/output feature group.
        priors_: Mixing coefficients pi_k, shape (K,).
        means_: Joint means, shape (K, d_in + d_out); inputs first, then outputs.
        covariances_: Joint covariances, shape (K, d, d).
        d_max_: Thresholds ``D_max^k`` per component and modality, shape (K, n_modalities).
        empty_components_: Components to which no training sample was assigned; their
            thresholds fall back to the largest training distance over all samples of that
            modality (the conservative choice: such a component never decided a training tick).
        d_max_data_: The training maxima before ``spec.min_threshold`` raised any of them,
            shape of ``d_max_``; set by :meth:`calibrate` (not stored in model files: the
            training provenance reports how many thresholds the floor set).
    """

    spec: GMRSpec
    group_dims: Mapping[str, int]
    priors_: np.ndarray
    means_: np.ndarray
    covariances_: np.ndarray
    d_max_: np.ndarray | None = None
    empty_components_: tuple[int, ...] = ()
    d_max_data_: np.ndarray | None = field(default=None, repr=False)
    _pre: dict = field(default_factory=dict, repr=False)
    _fast: tuple = field(default=(), repr=False)

    # ----------------------------------------------------------------------------- construction
    @classmethod
    def from_gmm(
        cls,
        spec: GMRSpec,
        group_dims: Mapping[str, int],
        priors: np.ndarray,
        means: np.ndarray,
        covariances: np.ndarray,
        d_max: np.ndarray | None = None,
        empty_components: Sequence[int] = (),
    ) -> GMRModel:
        """Wrap given GMM parameters (joint order: inputs, then outputs) and precompute."""
        model = cls(
            spec=spec,
            group_dims={g: int(group_dims[g]) for g in spec.inputs + spec.output_groups},
            priors_=np.asarray(priors, dtype=float),
            means_=np.asarray(means, dtype=float),
            covariances_=np.asarray(covariances, dtype=float),
            d_max_=None if d_max is None else np.asarray(d_max, dtype=float),
            empty_components_=tuple(int(k) for k in empty_components),
        )
        model._precompute()
        return model

    @property
    def n_components(self) -> int:
        return int(self.priors_.shape[0])

    @property
    def d_in(self) -> int:
        return sum(self.group_dims[g] for g in self.spec.inputs)

    @property
    def d_out(self) -> int:
        return sum(self.group_dims[g] for g in self.spec.output_groups)

    @property
    def modalities(self) -> tuple[str, ...]:
        return tuple(self.spec.outputs)

    def modality_slices(self) -> dict[str, slice]:
        """Where each modality sits in the output vector."""
        out, start = {}, 0
        for m, groups in self.spec.outputs.items():
            n = sum(self.group_dims[g] for g in groups)
            out[m] = slice(start, start + n)
            start += n
        return out

    def _precompute(self) -> None:
        """Every table a step or a batch needs that does not depend on the input (the module
        docstring): :func:`_batch_tables` for :meth:`condition` and :meth:`distances`, then
        :func:`_step_tables` for :meth:`step`."""
        self._pre, s_ii_inv, reg = _batch_tables(self)
        self._fast = _step_tables(self, self._pre, s_ii_inv, reg)

    # Pickling (a model sent to a worker process): the step's work buffers are views into one
    # array, and pickle copies each view apart, so the unpickled step would write the input
    # into copies and condition every tick on a zero input. They are rebuilt instead.
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_pre"], state["_fast"] = {}, ()
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._precompute()

    # ----------------------------------------------------------------------------- inference
    def step(self, x_in: np.ndarray, x_out: np.ndarray) -> GMRStep:
        """Condition on one measured input vector and score the measured outputs.

        Args:
            x_in: Measured inputs ``xi_I``, shape (d_in,), groups concatenated in spec order.
            x_out: Measured outputs ``xi_O``, shape (d_out,), modalities in spec order.

        Returns:
            The per-modality Mahalanobis distances (eq. 3) and ``k = argmax_k h_k(x)``. A
            distance is NaN (or inf) when float64 arithmetic broke down on this input, e.g. a
            feature of 1e200 whose square overflows; it is never silently 0.
        """
        k, q, x0, y0, rows, do, blocks, phi, xx, xc_col, xc = self._fast
        np.subtract(x_in, x0, out=xc)  # xc is a view into phi
        np.multiply(xc_col, xc, out=xx)  # so is xx: phi = [vec(xc xc^T), xc, 1]
        y = q @ phi
        lr = y[:k]
        kstar = int(lr.argmax())
        h = np.exp(lr - lr[kstar])  # log-sum-exp: the largest term is exp(0) = 1
        r = h @ y[k:].reshape(k, rows)
        r = (r / r[-1]).tolist()  # [E m, E(S + m m^T) block entries, 1]
        xo = x_out.tolist()
        d_m = []
        for start, n, off in blocks:
            mu = r[start : start + n]
            e = [xo[start + i] - y0[start + i] - mu[i] for i in range(n)]
            d2 = _quad_form(r[do + off : do + off + n * (n + 1) // 2], mu, e)
            # d2 >= 0 for a positive-definite covariance; NaN (a numerical breakdown, e.g. an
            # overflowed input) stays NaN so that the expert refuses it.
            d_m.append(math.sqrt(d2) if d2 >= 0.0 else math.nan)
        return GMRStep(d_m=d_m, k=kstar)

    def condition(self, x_in: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batch GMR: conditional means, covariances and input responsibilities.

        Args:
            x_in: Inputs, shape (N, d_in).

        Returns:
            ``(mean (N, d_out), cov (N, d_out, d_out), resp (N, K))``.
        """
        p = self._pre
        k, di, do = p["K"], p["di"], p["do"]
        x_in = np.atleast_2d(np.asarray(x_in, dtype=float))
        y = x_in @ p["G"].T + p["g0"]
        z = y[:, : k * di].reshape(-1, k, di)
        m = y[:, k * di :].reshape(-1, k, do)
        lr = p["log_w"] - 0.5 * np.einsum("nki,nki->nk", z, z)
        lr -= lr.max(axis=1, keepdims=True)
        h = np.exp(lr)
        h /= h.sum(axis=1, keepdims=True)
        mean = np.einsum("nk,nkj->nj", h, m)
        dev = m - mean[:, None, :]
        cov = np.einsum("nk,kij->nij", h, p["cond_cov"]) + np.einsum("nk,nki,nkj->nij", h, dev, dev)
        return mean, cov, h

    def distances(self, x_in: np.ndarray, x_out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Batch version of :meth:`step`.

        Args:
            x_in: Inputs, shape (N, d_in).
            x_out: Outputs, shape (N, d_out).

        Returns:
            ``(d_m (N, n_modalities), k (N,))``.
        """
        d_all, k_all = [], []
        for s in range(0, len(x_in), 4096):  # chunks bound the (N, K, d) temporaries
            mean, cov, h = self.condition(x_in[s : s + 4096])
            e = np.asarray(x_out[s : s + 4096], dtype=float) - mean
            sol = np.linalg.solve(cov * self._pre["mask"], e[..., None])[..., 0]
            d2 = np.add.reduceat(e * sol, self._pre["starts"], axis=1)
            d_all.append(np.sqrt(np.maximum(d2, 0.0)))
            k_all.append(h.argmax(axis=1))
        return np.concatenate(d_all), np.concatenate(k_all)

    def calibrate(self, x_in: np.ndarray, x_out: np.ndarray) -> GMRModel:
        """Set ``d_max_`` from training samples (largest distance per assigned component)."""
        d_m, k_of = self.distances(x_in, x_out)
        n_k, n_mod = self.n_components, d_m.shape[1]
        d_max = np.full((n_k, n_mod), np.nan)
        for k in range(n_k):
            sel = k_of == k
            if sel.any():
                d_max[k] = d_m[sel].max(axis=0)
        empty = tuple(int(k) for k in np.flatnonzero(np.isnan(d_max[:, 0])))
        d_max[list(empty)] = d_m.max(axis=0)
        self.d_max_data_ = d_max
        self.d_max_ = np.maximum(d_max, max(_D_MAX_FLOOR, self.spec.min_threshold))
        self.empty_components_ = empty
        return self

    def threshold_report(self) -> dict:
        """How the paper's rule and the floor set this model's thresholds (after calibrate).

        ``modalities``, per modality: the training maxima ``D_max^k`` (min, median, max over
        components) and how many of the K thresholds ``spec.min_threshold`` raised above
        them; beside it the floor and K. With N training
        executions that differ by a smooth offset, a training sample's distance under the
        covariance fitted to those same executions cannot exceed about ``sqrt(N - 1)``
        (Samuelson's inequality; 1.7 for N = 4), which is why few, consistent executions need
        the floor.
        """
        if self.d_max_data_ is None:
            raise ValueError("threshold_report needs a model calibrated in this process")
        floor = self.spec.min_threshold
        modalities = {}
        for j, name in enumerate(self.modalities):
            data = self.d_max_data_[:, j]
            modalities[name] = {
                "training_max": [float(np.min(data)), float(np.median(data)), float(np.max(data))],
                "set_by_floor": int(np.sum(data < floor)),
            }
        return {
            "min_threshold": float(floor),
            "components": self.n_components,
            "modalities": modalities,
        }


# ------------------------------------------------------------------------ precomputation
def _batch_tables(model: GMRModel) -> tuple[dict, np.ndarray, np.ndarray]:
    """The batch tables of ``model`` (``GMRModel._pre``), the input precisions ``S_II^-1``
    (K, di, di) and the regression matrices ``A_k`` (K, do, di).

    Raises:
        ValueError: The GMM parameters' shapes do not match the spec's group dimensions.
    """
    k, d = model.means_.shape
    di, do = model.d_in, model.d_out
    if d != di + do or model.covariances_.shape != (k, d, d) or model.priors_.shape != (k,):
        raise ValueError(
            f"GMM parameter shapes do not match the spec: means {model.means_.shape}, "
            f"covariances {model.covariances_.shape}, priors {model.priors_.shape}; expected "
            f"K x {di + do} with {di} inputs and {do} outputs"
        )
    mu_i, mu_o = model.means_[:, :di], model.means_[:, di:]
    s_ii = model.covariances_[:, :di, :di]
    s_oi = model.covariances_[:, di:, :di]
    s_oo = model.covariances_[:, di:, di:]
    chol = np.linalg.cholesky(s_ii)  # (K, di, di), lower
    eye = np.broadcast_to(np.eye(di), (k, di, di))
    l_inv = np.linalg.solve(chol, eye)  # whitening: z = L^-1 (x - mu)
    # A_k = S_OI S_II^-1 = (S_II^-1 S_IO)^T, via the Cholesky factor.
    s_ii_inv = np.swapaxes(l_inv, 1, 2) @ l_inv
    reg = s_oi @ s_ii_inv  # (K, do, di)
    cond_cov = s_oo - reg @ np.swapaxes(s_oi, 1, 2)
    cond_cov = 0.5 * (cond_cov + np.swapaxes(cond_cov, 1, 2))
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    with np.errstate(divide="ignore"):
        log_prior = np.log(model.priors_)
    log_w = log_prior - 0.5 * (log_det + di * np.log(2.0 * np.pi))
    # One stacked affine map gives both the whitened inputs and the component means.
    white = l_inv.reshape(k * di, di)
    white_off = -np.einsum("kij,kj->ki", l_inv, mu_i).reshape(k * di)
    regm = reg.reshape(k * do, di)
    reg_off = (mu_o - np.einsum("kij,kj->ki", reg, mu_i)).reshape(k * do)
    slices = model.modality_slices()
    mask = np.zeros((do, do))
    for s in slices.values():
        mask[s, s] = 1.0
    pre = {
        "G": np.ascontiguousarray(np.vstack([white, regm])),
        "g0": np.concatenate([white_off, reg_off]),
        "log_w": log_w,
        "cond_cov": cond_cov,
        "mask": mask,  # block-diagonal: one solve yields every modality's distance
        "starts": np.array([s.start for s in slices.values()]),
        "K": k,
        "di": di,
        "do": do,
    }
    return pre, s_ii_inv, reg


def _step_tables(model: GMRModel, pre: dict, prec: np.ndarray, reg: np.ndarray) -> tuple:
    """Fold a whole GMR step into one matrix ``Q`` acting on ``phi = [vec(x x^T), x, 1]``;
    adds ``Q``, ``x0``, ``y0``, ``blocks`` and ``rows_per_k`` to ``pre`` and returns the step's
    tuple (``GMRModel._fast``).

    With ``x`` centred on the mixture's mean input, every quantity GMR needs per component
    is linear in ``phi``: the log input density ``log w_k - 0.5 (x - mu_k)^T P_k (x - mu_k)``,
    the component mean ``m_k = A_k x + b_k`` and the raw second moment ``S_k + m_k m_k^T``
    (only the entries inside each modality's block, upper triangle). So a step is one
    matrix-vector product, a softmax and one weighted sum; the per-modality covariance is
    then ``E[S + m m^T] - mu mu^T``. Centring inputs and outputs on the mixture mean keeps
    that subtraction well conditioned.
    """
    k, di, do = pre["K"], pre["di"], pre["do"]
    cond_cov, log_w, slices = pre["cond_cov"], pre["log_w"], model.modality_slices()
    xbar = model.priors_ @ model.means_
    x0, y0 = xbar[:di], xbar[di:]
    mu_i = model.means_[:, :di] - x0
    b = model.means_[:, di:] - y0 - np.einsum("kij,kj->ki", reg, mu_i)  # m_k = A_k x + b_k
    pairs = [
        (i, j) for s in slices.values() for i in range(s.start, s.stop) for j in range(i, s.stop)
    ]
    n_phi = di * di + di + 1
    rows_per_k = 1 + do + len(pairs)
    q = np.zeros((k, rows_per_k, n_phi))
    pm = np.einsum("kij,kj->ki", prec, mu_i)
    q[:, 0, : di * di] = -0.5 * prec.reshape(k, di * di)
    q[:, 0, di * di : di * di + di] = pm
    q[:, 0, -1] = log_w - 0.5 * np.einsum("ki,ki->k", mu_i, pm)
    q[:, 1 : 1 + do, di * di : di * di + di] = reg
    q[:, 1 : 1 + do, -1] = b
    for r, (i, j) in enumerate(pairs):
        ai, aj = reg[:, i, :], reg[:, j, :]
        q[:, 1 + do + r, : di * di] = np.einsum("ka,kb->kab", ai, aj).reshape(k, di * di)
        q[:, 1 + do + r, di * di : di * di + di] = ai * b[:, j, None] + aj * b[:, i, None]
        q[:, 1 + do + r, -1] = b[:, i] * b[:, j] + cond_cov[:, i, j]
    # Row layout of Q @ phi: K log-densities first, then per component [m_k, moments, 1].
    q_lr = q[:, 0, :]
    q_rest = np.concatenate([q[:, 1:, :], np.zeros((k, 1, n_phi))], axis=1)
    q_rest[:, -1, -1] = 1.0  # the softmax normaliser comes out of the same weighted sum
    pre["Q"] = np.ascontiguousarray(np.vstack([q_lr, q_rest.reshape(k * (rows_per_k), n_phi)]))
    pre["x0"], pre["y0"] = x0, y0
    # Per modality: (offset of its mean in the output vector, size, offset of its moments).
    blocks, off = [], 0
    for s in slices.values():
        n = s.stop - s.start
        blocks.append((s.start, n, off))
        off += n * (n + 1) // 2
    pre["blocks"] = blocks
    pre["rows_per_k"] = rows_per_k
    # Work buffer for phi (so step() allocates little); step() is therefore not re-entrant
    # across threads for one model, which a monitor loop never needs.
    phi = np.zeros(n_phi)
    phi[-1] = 1.0
    xx = phi[: di * di].reshape(di, di)
    xc = phi[di * di : di * di + di]
    xc_col = xc.reshape(di, 1)
    return (k, pre["Q"], x0, y0.tolist(), rows_per_k, do, blocks, phi, xx, xc_col, xc)


# --------------------------------------------------------------------------------- fitting
def stack_episodes(
    episodes: Sequence[Mapping[str, np.ndarray]], groups: Sequence[str]
) -> tuple[np.ndarray, dict[str, int]]:
    """Concatenate the named groups of every episode into one (N, d) sample matrix.

    Args:
        episodes: Each a mapping group -> (T, d) array (a (T,) array is read as (T, 1)).
        groups: Groups to take, in column order.

    Returns:
        ``(X (N, d), dims)`` with the dimension of every group.

    Raises:
        ValueError: On a missing group, inconsistent lengths or dimensions, or non-finite data.
    """
    if not episodes:
        raise ValueError("no demonstration episodes given")
    dims: dict[str, int] = {}
    rows = []
    for n, ep in enumerate(episodes):
        cols, length = [], None
        for g in groups:
            if g not in ep:
                raise ValueError(f"episode {n}: feature group {g!r} missing; it has {sorted(ep)}")
            a = np.asarray(ep[g], dtype=float)
            a = a[:, None] if a.ndim == 1 else a
            if a.ndim != 2:
                raise ValueError(f"episode {n}: group {g!r} must be (T, d), got {a.shape}")
            if length is not None and a.shape[0] != length:
                raise ValueError(
                    f"episode {n}: group {g!r} has {a.shape[0]} ticks, others have {length}"
                )
            length = a.shape[0]
            if dims.setdefault(g, a.shape[1]) != a.shape[1]:
                raise ValueError(
                    f"episode {n}: group {g!r} has dimension {a.shape[1]}, "
                    f"earlier episodes have {dims[g]}"
                )
            if not np.isfinite(a).all():
                raise ValueError(f"episode {n}: group {g!r} contains NaN or inf")
            cols.append(a)
        rows.append(np.hstack(cols))
    return np.vstack(rows), dims


def fit_gmr(episodes: Sequence[Mapping[str, np.ndarray]], spec: GMRSpec, seed: int = 0) -> GMRModel:
    """Fit a skill's GMM (eq. 2) on demonstrations and calibrate its thresholds.

    scikit-learn ``GaussianMixture`` with full covariances, k-means initialisation and
    ``random_state=seed``; then ``D_max^k`` from the same training samples.

    Args:
        episodes: Demonstrations of one skill, each a mapping group -> (T, d) array.
        spec: Feature split and K.
        seed: Seed of the k-means initialisation.

    Returns:
        The fitted, calibrated :class:`GMRModel`.
    """
    from sklearn.mixture import GaussianMixture  # imported here: sklearn import is slow

    data, dims = stack_episodes(episodes, spec.inputs + spec.output_groups)
    if data.shape[0] < spec.n_components:
        raise ValueError(
            f"{data.shape[0]} training samples cannot fit {spec.n_components} components"
        )
    gm = GaussianMixture(
        n_components=spec.n_components,
        covariance_type="full",
        reg_covar=spec.reg_covar,
        init_params="kmeans",
        max_iter=spec.max_iter,
        random_state=seed,
    ).fit(data)
    covariances = gm.covariances_.copy()
    if spec.noise:
        unknown = sorted(set(spec.noise) - set(dims))
        if unknown:
            raise ValueError(f"GMRSpec.noise names groups {unknown} that are not features")
        floor = np.concatenate(
            [
                np.full(dims[g], spec.noise.get(g, 0.0) ** 2)
                for g in spec.inputs + spec.output_groups
            ]
        )
        covariances += np.diag(floor)[None]
    model = GMRModel.from_gmm(spec, dims, gm.weights_, gm.means_, covariances)
    di = model.d_in
    return model.calibrate(data[:, :di], data[:, di:])
